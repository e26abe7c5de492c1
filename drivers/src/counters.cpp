#include "pceslam/drivers/counters.hpp"

namespace pceslam::drivers {

std::string_view to_string(DropReason r) noexcept {
  switch (r) {
    case DropReason::bad_size: return "bad_size";
    case DropReason::bad_flag: return "bad_flag";
    case DropReason::bad_azimuth: return "bad_azimuth";
    case DropReason::bad_timestamp: return "bad_timestamp";
    case DropReason::unknown_port: return "unknown_port";
    case DropReason::not_udp: return "not_udp";
    case DropReason::truncated_record: return "truncated_record";
    case DropReason::duplicate: return "duplicate";
    case DropReason::late: return "late";
    case DropReason::model_unresolved: return "model_unresolved";
    case DropReason::queue_full: return "queue_full";
    case DropReason::zero_range: return "zero_range";
    case DropReason::below_min_range: return "below_min_range";
    case DropReason::above_max_range: return "above_max_range";
    case DropReason::partial_sweep: return "partial_sweep";
    case DropReason::nmea_empty: return "nmea_empty";
    case DropReason::nmea_bad_checksum: return "nmea_bad_checksum";
    case DropReason::nmea_malformed: return "nmea_malformed";
    case DropReason::nmea_other: return "nmea_other";
    case DropReason::count_: break;
  }
  return "unknown";
}

}  // namespace pceslam::drivers
