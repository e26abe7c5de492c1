#pragma once
// Plain Cyclone DDS entities for the tests that look beneath the transport: the discovery data
// ROS 2 nodes see, samples as serialised on the wire, malformed samples no pceslam writer sends.
#include <dds/dds.h>

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "pceslam/transport/dds.hpp"

namespace pceslam::test::transport {

/// A Cyclone domain on cfg's wire domain and interface (with an in-process id of its own) and
/// one participant in it; deleted with it. Throws std::runtime_error when Cyclone refuses.
class RawDomain {
 public:
  explicit RawDomain(const pceslam::transport::DdsConfig& cfg);
  ~RawDomain();
  RawDomain(const RawDomain&) = delete;
  RawDomain& operator=(const RawDomain&) = delete;

  /// A reader (or writer) of `desc` on topic `name` in cfg's partition, topic and entity with `qos`.
  dds_entity_t reader(const char* name, const dds_topic_descriptor_t& desc, const dds_qos_t* qos);
  dds_entity_t writer(const char* name, const dds_topic_descriptor_t& desc, const dds_qos_t* qos);
  /// Topic name -> type name of the writers in cfg's partition, from DCPSPublication (what a
  /// ROS 2 node on rmw_cyclonedds learns of them), once `count` topics are known or `patience` passed.
  std::map<std::string, std::string> writer_types(std::size_t count, std::chrono::seconds patience);

 private:
  dds_entity_t topic(const char* name, const dds_topic_descriptor_t& desc, const dds_qos_t* qos);
  std::string partition_;
  dds_entity_t domain_ = 0;
  dds_entity_t participant_ = 0;
};

/// The next sample `reader` receives within `timeout` as Cyclone serialised it: the 4-byte
/// encapsulation header, then the CDR body. Empty if none arrived.
std::vector<std::uint8_t> take_serialized(dds_entity_t reader, std::chrono::milliseconds timeout);
/// Waits until `writer` has matched at least one reader; false after `patience`.
bool wait_for_reader(dds_entity_t writer, std::chrono::seconds patience);

struct QosDeleter {
  void operator()(dds_qos_t* q) const noexcept { dds_delete_qos(q); }
};
using RawQos = std::unique_ptr<dds_qos_t, QosDeleter>;
/// QoS of pceslam/map_tile (RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1) or rt/pceslam/map (RELIABLE,
/// VOLATILE, KEEP_LAST 1), written out here rather than taken from transport/src, as another
/// program would.
RawQos map_tile_qos();
RawQos map_cloud_qos();

}  // namespace pceslam::test::transport
