#pragma once
/// Velodyne models: laser tables and firing timing (../shared/SENSORS.md sections 1-3).
#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

namespace pceslam::drivers {

/// Sensor geometry families this driver decodes. Puck LITE has the VLP-16 geometry.
enum class SensorModel : std::uint8_t { vlp16, vlp16_hires, hdl32e };

/// Byte 1205 of a data packet (VLP-16 manual Table 9-2).
enum class ProductId : std::uint8_t {
  hdl32e = 0x21,
  vlp16 = 0x22,
  vlp32ab = 0x23,
  puck_hires = 0x24,
  vlp32c = 0x28,
  velarray = 0x31,
  vls128 = 0xA1,
};

/// Byte 1204 of a data packet.
enum class ReturnMode : std::uint8_t { strongest = 0x37, last = 0x38, dual = 0x39 };

[[nodiscard]] std::string_view to_string(SensorModel m) noexcept;
[[nodiscard]] std::string_view to_string(ReturnMode m) noexcept;
/// Parses "vlp16", "vlp16-hires" (or "puck-hires"), "hdl32e"; nullopt otherwise.
[[nodiscard]] std::optional<SensorModel> parse_sensor_model(std::string_view s) noexcept;
/// The model a product byte names, if it is one this driver decodes.
[[nodiscard]] std::optional<SensorModel> model_from_product(std::uint8_t product) noexcept;

inline constexpr std::size_t kMaxLasers = 32;

/// Static description of one model: per-laser angles, offsets, rings and firing timing.
struct LaserTable {
  SensorModel model{};
  std::size_t lasers = 0;                          ///< lasers per firing (16 or 32)
  std::array<double, kMaxLasers> elevation_deg{};  ///< by laser ID (firing order)
  std::array<double, kMaxLasers> vertical_offset_m{};  ///< added to z (VLP-16 manual Table 9-1)
  std::array<std::uint16_t, kMaxLasers> ring{};    ///< 0 = lowest beam, by laser ID
  double laser_spacing_us = 0.0;                   ///< time between two lasers of one firing
  double firing_period_us = 0.0;                   ///< one firing sequence of all lasers
  std::size_t sequences_per_block = 0;             ///< 2 for VLP-16 (32 channels = 2 x 16), 1 for HDL-32E
  /// Nominal time between two data packets: 12 blocks (6 in dual mode).
  [[nodiscard]] double packet_period_us(ReturnMode mode) const noexcept;
};

/// The built-in table of a model.
[[nodiscard]] const LaserTable& laser_table(SensorModel model) noexcept;

}  // namespace pceslam::drivers
