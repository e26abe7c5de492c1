#include "pceslam/drivers/position_packet.hpp"

#include <algorithm>

#include "pceslam/drivers/data_packet.hpp"

namespace pceslam::drivers {

std::string_view to_string(PpsStatus s) noexcept {
  switch (s) {
    case PpsStatus::absent: return "absent";
    case PpsStatus::synchronizing: return "synchronizing";
    case PpsStatus::locked: return "locked";
    case PpsStatus::error: return "error";
  }
  return "error";
}

Result<PositionPacket> parse_position_packet(Bytes p) noexcept {
  if (p.size() != kPositionPacketSize) return DropReason::bad_size;
  PositionPacket pos;
  pos.stamp_us = read_u32_le(p, kPositionStampOffset);
  if (pos.stamp_us >= kMicrosPerHour) return DropReason::bad_timestamp;
  const std::uint8_t pps = p[kPpsOffset];
  pos.pps = pps <= 3 ? static_cast<PpsStatus>(pps) : PpsStatus::error;
  const auto nmea = p.subspan(kNmeaOffset, kNmeaMaxLength);
  const auto end = std::find(nmea.begin(), nmea.end(), std::uint8_t{0});
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): bytes viewed as characters, not a struct
  pos.nmea = std::string_view(reinterpret_cast<const char*>(nmea.data()), static_cast<std::size_t>(end - nmea.begin()));
  return pos;
}

}  // namespace pceslam::drivers
