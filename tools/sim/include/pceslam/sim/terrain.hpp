#pragma once
/// The ground: gentle slopes plus small road bumps, a smooth height field z = h(x, y).
#include <array>
#include <cstdint>

#include <Eigen/Core>

namespace pceslam::sim {

class Terrain {
 public:
  Terrain() = default;
  /// `slope_m` amplitude of waves 150-400 m long, `bump_m` of waves 6-15 m long.
  Terrain(std::uint64_t seed, double slope_m, double bump_m);
  [[nodiscard]] double height(double x, double y) const noexcept;
  /// dh/dx, dh/dy.
  [[nodiscard]] Eigen::Vector2d gradient(double x, double y) const noexcept;

 private:
  struct Wave {
    double amplitude = 0, kx = 0, ky = 0, phase = 0;
  };
  std::array<Wave, 6> waves_{};
};

}  // namespace pceslam::sim
