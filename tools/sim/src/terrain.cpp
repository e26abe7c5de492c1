#include "pceslam/sim/terrain.hpp"

#include <cmath>
#include <numbers>

#include "pceslam/sim/random.hpp"

namespace pceslam::sim {

Terrain::Terrain(std::uint64_t seed, double slope_m, double bump_m) {
  Rng rng = Rng::child(seed, 0x7e77a1);
  for (std::size_t i = 0; i < waves_.size(); ++i) {
    const bool slope = i < 3;
    const double wavelength = slope ? rng.uniform(150.0, 400.0) : rng.uniform(6.0, 15.0);
    const double dir = rng.uniform(0.0, 2.0 * std::numbers::pi);
    const double k = 2.0 * std::numbers::pi / wavelength;
    // Three waves of each kind, their amplitudes summing to the configured one.
    waves_[i] = {(slope ? slope_m : bump_m) / 3.0, k * std::cos(dir), k * std::sin(dir), rng.uniform(0.0, 6.3)};
  }
}

double Terrain::height(double x, double y) const noexcept {
  double h = 0.0;
  for (const auto& w : waves_) h += w.amplitude * std::sin(w.kx * x + w.ky * y + w.phase);
  return h;
}

Eigen::Vector2d Terrain::gradient(double x, double y) const noexcept {
  Eigen::Vector2d g = Eigen::Vector2d::Zero();
  for (const auto& w : waves_) {
    const double c = w.amplitude * std::cos(w.kx * x + w.ky * y + w.phase);
    g.x() += c * w.kx;
    g.y() += c * w.ky;
  }
  return g;
}

}  // namespace pceslam::sim
