#include "raw_dds.hpp"

#include <dds/ddsi/ddsi_serdata.h>

#include <stdexcept>
#include <thread>

namespace pceslam::test::transport {
namespace {

dds_entity_t check(dds_entity_t rc, const char* what) {
  if (rc < 0) throw std::runtime_error(std::string("raw DDS: ") + what + ": " + dds_strretcode(rc));
  return rc;
}

/// True when the endpoint's QoS names exactly `partition`.
bool in_partition(const dds_qos_t* qos, const std::string& partition) {
  uint32_t parts = 0;
  char** names = nullptr;
  const bool match = dds_qget_partition(qos, &parts, &names) && parts == 1 && partition == names[0];
  for (uint32_t k = 0; k < parts; ++k) dds_free(names[k]);
  dds_free(names);
  return match;
}

}  // namespace

RawDomain::RawDomain(const pceslam::transport::DdsConfig& cfg) : partition_(cfg.partition) {
  // Ids from 3000: clear of the transport's own (the wire id, then 1000..1999).
  const std::string xml = pceslam::transport::cyclone_xml(cfg);
  dds_domainid_t id = 3000;
  domain_ = dds_create_domain(id, xml.c_str());
  while (domain_ == DDS_RETCODE_PRECONDITION_NOT_MET && id < 3100) domain_ = dds_create_domain(++id, xml.c_str());
  check(domain_, "cannot create domain");
  participant_ = dds_create_participant(id, nullptr, nullptr);
  if (participant_ < 0) dds_delete(domain_);
  check(participant_, "cannot create participant");
}

RawDomain::~RawDomain() { dds_delete(domain_); }

dds_entity_t RawDomain::topic(const char* name, const dds_topic_descriptor_t& desc, const dds_qos_t* qos) {
  return check(dds_create_topic(participant_, &desc, name, qos, nullptr), "cannot create topic");
}

dds_entity_t RawDomain::reader(const char* name, const dds_topic_descriptor_t& desc, const dds_qos_t* qos) {
  dds_qos_t* part = dds_create_qos();
  dds_qset_partition1(part, partition_.c_str());
  const dds_entity_t sub = dds_create_subscriber(participant_, part, nullptr);
  dds_delete_qos(part);
  return check(dds_create_reader(check(sub, "cannot create subscriber"), topic(name, desc, qos), qos, nullptr),
               "cannot create reader");
}

dds_entity_t RawDomain::writer(const char* name, const dds_topic_descriptor_t& desc, const dds_qos_t* qos) {
  dds_qos_t* part = dds_create_qos();
  dds_qset_partition1(part, partition_.c_str());
  const dds_entity_t pub = dds_create_publisher(participant_, part, nullptr);
  dds_delete_qos(part);
  return check(dds_create_writer(check(pub, "cannot create publisher"), topic(name, desc, qos), qos, nullptr),
               "cannot create writer");
}

std::map<std::string, std::string> RawDomain::writer_types(std::size_t count, std::chrono::seconds patience) {
  const dds_entity_t reader =
      check(dds_create_reader(participant_, DDS_BUILTIN_TOPIC_DCPSPUBLICATION, nullptr, nullptr), "DCPSPublication");
  std::map<std::string, std::string> types;
  const auto deadline = std::chrono::steady_clock::now() + patience;
  while (types.size() < count && std::chrono::steady_clock::now() < deadline) {
    void* samples[8] = {};
    dds_sample_info_t infos[8];
    const dds_return_t n = check(dds_take(reader, samples, infos, 8, 8), "cannot take DCPSPublication");
    for (int i = 0; i < n; ++i) {
      const auto* ep = static_cast<const dds_builtintopic_endpoint_t*>(samples[i]);
      if (infos[i].valid_data && ep->qos != nullptr && in_partition(ep->qos, partition_))
        types[ep->topic_name] = ep->type_name;
    }
    if (n > 0) dds_return_loan(reader, samples, n);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  dds_delete(reader);
  return types;
}

std::vector<std::uint8_t> take_serialized(dds_entity_t reader, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  do {
    ddsi_serdata* data = nullptr;
    dds_sample_info_t info{};
    const dds_return_t n = check(dds_takecdr(reader, &data, 1, &info, DDS_ANY_STATE), "cannot take CDR");
    if (n > 0) {
      std::vector<std::uint8_t> bytes;
      if (info.valid_data) {
        bytes.resize(ddsi_serdata_size(data));
        ddsi_serdata_to_ser(data, 0, bytes.size(), bytes.data());
      }
      ddsi_serdata_unref(data);
      if (!bytes.empty()) return bytes;
      continue;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  } while (std::chrono::steady_clock::now() < deadline);
  return {};
}

bool wait_for_reader(dds_entity_t writer, std::chrono::seconds patience) {
  const auto deadline = std::chrono::steady_clock::now() + patience;
  dds_publication_matched_status_t status{};
  while (check(dds_get_publication_matched_status(writer, &status), "matched status") == 0 &&
         status.current_count == 0) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

namespace {
RawQos reliable_keep_last_1(dds_durability_kind_t durability) {
  RawQos q(dds_create_qos());
  dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_durability(q.get(), durability);
  dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, 1);
  return q;
}
}  // namespace

RawQos map_tile_qos() { return reliable_keep_last_1(DDS_DURABILITY_TRANSIENT_LOCAL); }
RawQos map_cloud_qos() { return reliable_keep_last_1(DDS_DURABILITY_VOLATILE); }

}  // namespace pceslam::test::transport
