#include "pceslam/sim/terrain.hpp"

#include <algorithm>
#include <array>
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

std::int64_t Terrain::cell_of(double x, double y) noexcept {
  const auto i = static_cast<std::int64_t>(std::floor(x / kCell)), j = static_cast<std::int64_t>(std::floor(y / kCell));
  return (i << 32) ^ (j & 0xffffffff);
}

void Terrain::index(std::int32_t id, const Eigen::Vector2d& lo, const Eigen::Vector2d& hi) {
  for (double x = std::floor(lo.x() / kCell) * kCell; x <= hi.x(); x += kCell) {
    for (double y = std::floor(lo.y() / kCell) * kCell; y <= hi.y(); y += kCell) cells_[cell_of(x + 0.5 * kCell, y + 0.5 * kCell)].push_back(id);
  }
}

void Terrain::add(const Hump& h) {
  Hump k = h;
  k.along.normalize();
  const double reach = std::hypot(0.5 * k.length, k.half_width);
  index(static_cast<std::int32_t>(humps_.size()), k.centre.array() - reach, k.centre.array() + reach);
  humps_.push_back(k);
}

bool Terrain::hump_within(double x0, double y0, double x1, double y1) const {
  if (humps_.empty()) return false;
  for (const Hump& h : humps_) {
    // The hump's rectangle and the query's overlap unless an axis of either separates them.
    const Eigen::Vector2d across(-h.along.y(), h.along.x());
    const std::array<Eigen::Vector2d, 4> q{Eigen::Vector2d(x0, y0), {x1, y0}, {x1, y1}, {x0, y1}};
    std::array<Eigen::Vector2d, 4> r;
    for (int k = 0; k < 4; ++k) {
      const double su = (k == 1 || k == 2) ? 0.5 : -0.5, sw = k >= 2 ? 1.0 : -1.0;
      r[static_cast<std::size_t>(k)] = h.centre + su * h.length * h.along + sw * h.half_width * across;
    }
    const auto separated = [](const std::array<Eigen::Vector2d, 4>& a, const std::array<Eigen::Vector2d, 4>& b, const Eigen::Vector2d& axis) {
      double amin = 1e300, amax = -1e300, bmin = 1e300, bmax = -1e300;
      for (const auto& p : a) amin = std::min(amin, axis.dot(p)), amax = std::max(amax, axis.dot(p));
      for (const auto& p : b) bmin = std::min(bmin, axis.dot(p)), bmax = std::max(bmax, axis.dot(p));
      return amax <= bmin || bmax <= amin;
    };
    if (!separated(q, r, Eigen::Vector2d::UnitX()) && !separated(q, r, Eigen::Vector2d::UnitY()) && !separated(q, r, h.along) &&
        !separated(q, r, across))
      return true;
  }
  return false;
}

/// f(height, gradient) of each hump at (x, y) that is not zero there.
template <class F>
void Terrain::humps_at(double x, double y, F&& f) const {
  if (cells_.empty()) return;
  const auto it = cells_.find(cell_of(x, y));
  if (it == cells_.end()) return;
  const Eigen::Vector2d q(x, y);
  for (const std::int32_t id : it->second) {
    const Hump& h = humps_[static_cast<std::size_t>(id)];
    const Eigen::Vector2d d = q - h.centre;
    const double u = h.along.dot(d), w = h.along.x() * d.y() - h.along.y() * d.x();
    if (std::abs(u) >= 0.5 * h.length || std::abs(w) > h.half_width) continue;
    const double k = std::numbers::pi / h.length, c = std::cos(k * u);
    f(h.height * c * c, Eigen::Vector2d(-h.height * k * std::sin(2.0 * k * u) * h.along));
  }
}

double Terrain::height(double x, double y) const noexcept {
  double h = 0.0;
  for (const auto& w : waves_) h += w.amplitude * std::sin(w.kx * x + w.ky * y + w.phase);
  humps_at(x, y, [&](double dh, const Eigen::Vector2d&) { h += dh; });
  return h;
}

Eigen::Vector2d Terrain::gradient(double x, double y) const noexcept {
  Eigen::Vector2d g = Eigen::Vector2d::Zero();
  for (const auto& w : waves_) {
    const double c = w.amplitude * std::cos(w.kx * x + w.ky * y + w.phase);
    g.x() += c * w.kx;
    g.y() += c * w.ky;
  }
  humps_at(x, y, [&](double, const Eigen::Vector2d& dg) { g += dg; });
  return g;
}

}  // namespace pceslam::sim
