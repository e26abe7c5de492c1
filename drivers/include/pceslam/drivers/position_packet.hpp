#pragma once
/// Position (GPS) packets: UDP 8308, 512-byte payload (../shared/SENSORS.md section 5).
#include <cstdint>
#include <string_view>

#include "pceslam/drivers/bytes.hpp"
#include "pceslam/drivers/result.hpp"

namespace pceslam::drivers {

inline constexpr std::size_t kPositionPacketSize = 512;
inline constexpr std::size_t kPositionStampOffset = 198;
inline constexpr std::size_t kPpsOffset = 202;
inline constexpr std::size_t kNmeaOffset = 206;
inline constexpr std::size_t kNmeaMaxLength = 128;

/// PPS status byte 202.
enum class PpsStatus : std::uint8_t { absent = 0, synchronizing = 1, locked = 2, error = 3 };
[[nodiscard]] std::string_view to_string(PpsStatus s) noexcept;

/// The fields every firmware puts at the same place. `nmea` views into the payload.
struct PositionPacket {
  std::uint32_t stamp_us = 0;          ///< microseconds past the top of the hour
  PpsStatus pps = PpsStatus::absent;
  std::string_view nmea;               ///< up to the first NUL, at most 128 bytes
};

/// Checks the size and the stamp; an unknown PPS byte reads as error.
[[nodiscard]] Result<PositionPacket> parse_position_packet(Bytes payload) noexcept;

}  // namespace pceslam::drivers
