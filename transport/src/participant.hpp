#pragma once
// The DDS plumbing shared by Publisher and Subscriber: a domain of our own, its participant,
// QoS per topic, errors as exceptions. Internal to transport/; the only place with DDS types.
#include <dds/dds.h>
#include <dds/ddsc/dds_loan_api.h>

#include <memory>
#include <string>

#include "pceslam/transport/dds.hpp"

namespace pceslam::transport::detail {

/// Returns rc; throws std::runtime_error "pceslam transport: <what>: <Cyclone's reason>" when negative.
dds_entity_t check(dds_entity_t rc, const std::string& what);

/// Owns a dds_qos_t.
struct QosDeleter {
  void operator()(dds_qos_t* q) const noexcept { dds_delete_qos(q); }
};
using Qos = std::unique_ptr<dds_qos_t, QosDeleter>;

/// Topic name and QoS of each of our topics (one place, so writer and reader always agree).
const char* topic_name(Topic topic);
Qos topic_qos(Topic topic);

/// A Cyclone domain configured from a DdsConfig, and one participant in it; deletes both.
class Participant {
 public:
  /// Shared memory is configured only when cfg (or its config_file) asks for it, RouDi is
  /// reachable and there is no partition (see shm_possible); else warning() says why not.
  /// `network_only`: shared memory off whatever cfg says (for the map topics, see MapPublisher).
  explicit Participant(const DdsConfig& cfg, bool network_only = false);
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  [[nodiscard]] dds_entity_t handle() const noexcept { return participant_; }
  /// A publisher or subscriber in the configured partition (none: the default partition).
  [[nodiscard]] dds_entity_t create_publisher() const;
  [[nodiscard]] dds_entity_t create_subscriber() const;
  /// The topic `which` of type `desc` and a writer for it under `publisher`, both with topic_qos.
  [[nodiscard]] dds_entity_t create_writer(dds_entity_t publisher, Topic which,
                                           const dds_topic_descriptor_t& desc) const;
  /// True when iceoryx is configured for this domain (RouDi was reachable).
  [[nodiscard]] bool shm_configured() const noexcept { return shm_configured_; }
  [[nodiscard]] const std::string& warning() const noexcept { return warning_; }
  /// Appends a sentence to warning().
  void warn(const std::string& sentence);

 private:
  [[nodiscard]] Qos partition_qos() const;
  /// Whether shared memory can be used with cfg (RouDi reachable, no partition); else warns.
  bool shm_possible(const DdsConfig& cfg);

  std::string partition_;
  dds_entity_t domain_ = 0;
  dds_entity_t participant_ = 0;
  bool shm_configured_ = false;
  std::string warning_;
};

}  // namespace pceslam::transport::detail
