#pragma once
/// The decoded LiDAR point, shared by every sweep source.
#include <cstdint>

namespace pceslam::drivers {

/// Which return of a laser firing a point is (bit flags; a point can be both).
enum class ReturnFlag : std::uint8_t {
  strongest = 1,         ///< the strongest return
  last = 2,              ///< the last return
  second_strongest = 4,  ///< dual mode: the strongest was also the last
};

[[nodiscard]] constexpr std::uint8_t operator|(ReturnFlag a, ReturnFlag b) noexcept {
  return static_cast<std::uint8_t>(static_cast<std::uint8_t>(a) | static_cast<std::uint8_t>(b));
}

/// One return in the sensor frame (x forward, y left, z up; REP 103). 24 bytes.
struct Point {
  float x = 0.0F;               ///< metres
  float y = 0.0F;               ///< metres
  float z = 0.0F;               ///< metres
  std::uint8_t intensity = 0;   ///< calibrated reflectivity 0..255 (KITTI reflectance x 255)
  std::uint8_t return_type = 0; ///< ReturnFlag bits
  std::uint16_t ring = 0;       ///< 0 = lowest beam
  std::int64_t stamp_ns = 0;    ///< time of this firing, ns since the Unix epoch (UTC)
};
static_assert(sizeof(Point) == 24);

}  // namespace pceslam::drivers
