#pragma once
/// NMEA 0183 RMC and GGA sentences (../shared/SENSORS.md section 6). Any talker (GP, GN, ...).
#include <cstdint>
#include <optional>
#include <string_view>
#include <variant>

#include "pceslam/drivers/result.hpp"

namespace pceslam::drivers {

/// GGA fix quality (field 6).
enum class FixQuality : std::uint8_t {
  invalid = 0, gps = 1, dgps = 2, pps = 3, rtk_fixed = 4, rtk_float = 5, dead_reckoning = 6, manual = 7, simulation = 8,
};

/// Recommended minimum data (RMC).
struct RmcSentence {
  std::optional<std::int64_t> utc_ns;    ///< date + time of the fix, ns since the Unix epoch; needs both fields
  std::optional<std::int64_t> time_of_day_ns;  ///< time of day alone, ns since midnight UTC
  bool valid = false;                    ///< status 'A'
  std::optional<double> latitude_deg;    ///< + north
  std::optional<double> longitude_deg;   ///< + east
  std::optional<double> speed_mps;       ///< over ground (from knots)
  std::optional<double> course_deg;      ///< true
  std::optional<double> magnetic_variation_deg;  ///< + east
  char mode = 0;                         ///< NMEA 2.3 mode indicator, 0 when absent
};

/// Global positioning fix data (GGA).
struct GgaSentence {
  std::optional<std::int64_t> time_of_day_ns;  ///< ns since midnight UTC
  std::optional<double> latitude_deg;
  std::optional<double> longitude_deg;
  FixQuality quality = FixQuality::invalid;
  std::optional<int> satellites;
  std::optional<double> hdop;
  std::optional<double> altitude_msl_m;       ///< above mean sea level
  std::optional<double> geoid_separation_m;   ///< ellipsoid minus MSL
  [[nodiscard]] std::optional<double> ellipsoid_height_m() const {
    if (!altitude_msl_m) return std::nullopt;
    return *altitude_msl_m + geoid_separation_m.value_or(0.0);
  }
};

using NmeaSentence = std::variant<RmcSentence, GgaSentence>;

/// Parses one sentence, `$` to `*HH` with optional CR LF and NUL padding after it.
/// Errors: nmea_empty, nmea_malformed, nmea_bad_checksum, nmea_other (well formed, not RMC/GGA).
[[nodiscard]] Result<NmeaSentence> parse_nmea(std::string_view text) noexcept;

}  // namespace pceslam::drivers
