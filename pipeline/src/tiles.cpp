#include "pceslam/pipeline/tiles.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

namespace pceslam::pipeline {

TileKey tile_of(double x_m, double y_m, double tile_m) noexcept {
  auto cell = [&](double v) {
    const double c = std::floor(v / tile_m);
    constexpr double kLimit = std::numeric_limits<std::int32_t>::max();
    return static_cast<std::int32_t>(std::clamp(std::isfinite(c) ? c : 0.0, -kLimit, kLimit));
  };
  return {cell(x_m), cell(y_m)};
}

Eigen::Vector2d tile_corner(TileKey key, double tile_m) noexcept {
  return {static_cast<double>(key.x) * tile_m, static_cast<double>(key.y) * tile_m};
}

double tile_distance(TileKey key, double tile_m, double x_m, double y_m) noexcept {
  const Eigen::Vector2d lo = tile_corner(key, tile_m);
  const double dx = std::max({lo.x() - x_m, 0.0, x_m - (lo.x() + tile_m)});
  const double dy = std::max({lo.y() - y_m, 0.0, y_m - (lo.y() + tile_m)});
  return std::hypot(dx, dy);
}

std::vector<TileKey> tiles_within(double x_m, double y_m, double radius_m, double tile_m) {
  const TileKey lo = tile_of(x_m - radius_m, y_m - radius_m, tile_m);
  const TileKey hi = tile_of(x_m + radius_m, y_m + radius_m, tile_m);
  std::vector<TileKey> out;
  for (std::int64_t x = lo.x; x <= hi.x; ++x) {
    for (std::int64_t y = lo.y; y <= hi.y; ++y) {
      const TileKey k{static_cast<std::int32_t>(x), static_cast<std::int32_t>(y)};
      if (tile_distance(k, tile_m, x_m, y_m) <= radius_m) out.push_back(k);
    }
  }
  return out;
}

namespace {
/// The tile's corner in whole quanta: both directions use it, so that a tile's integers are
/// differences of rounded coordinates and quantising a dequantised tile gives them back exactly.
std::pair<double, double> corner_quanta(TileKey key, double tile_m) {
  const Eigen::Vector2d c = tile_corner(key, tile_m) / kTileQuantum_m;
  return {std::round(c.x()), std::round(c.y())};
}
}  // namespace

QuantisedTile quantise(const Tile& tile, double tile_m) {
  QuantisedTile q;
  q.key = tile.key;
  q.version = tile.version;
  q.tile_m = tile_m;
  const double inv = 1.0 / kTileQuantum_m;
  const auto [cx, cy] = corner_quanta(tile.key, tile_m);
  double z_min = 0.0;
  if (!tile.points.empty()) {
    z_min = std::numeric_limits<double>::infinity();
    for (const auto& p : tile.points) z_min = std::min(z_min, std::round(static_cast<double>(p.z()) * inv));
  }
  q.z_base = static_cast<std::int32_t>(std::clamp(z_min, -2e9, 2e9));
  constexpr double kMax = std::numeric_limits<std::uint16_t>::max();
  auto code = [&](double v, double base, bool& clamped) {
    const double r = std::round(v * inv) - base;
    if (r < 0.0 || r > kMax) clamped = true;
    return static_cast<std::uint16_t>(std::clamp(r, 0.0, kMax));
  };
  q.xyz.reserve(3 * tile.points.size());
  for (const auto& p : tile.points) {
    bool clamped = false;
    const Eigen::Vector3d d = p.cast<double>();
    q.xyz.push_back(code(d.x(), cx, clamped));
    q.xyz.push_back(code(d.y(), cy, clamped));
    q.xyz.push_back(code(d.z(), q.z_base, clamped));
    if (clamped) ++q.clamped;
  }
  q.intensity = tile.intensity;
  q.intensity.resize(tile.points.size(), 0);
  return q;
}

Tile dequantise(const QuantisedTile& q) {
  if (q.xyz.size() != 3 * q.intensity.size()) {
    throw std::invalid_argument("tile (" + std::to_string(q.key.x) + ", " + std::to_string(q.key.y) + "): " +
                                std::to_string(q.xyz.size()) + " coordinates for " + std::to_string(q.intensity.size()) +
                                " points");
  }
  Tile t;
  t.key = q.key;
  t.version = q.version;
  const auto [cx, cy] = corner_quanta(q.key, q.tile_m);
  t.points.reserve(q.intensity.size());
  for (std::size_t i = 0; i < q.intensity.size(); ++i) {
    t.points.emplace_back(static_cast<float>((cx + q.xyz[3 * i]) * kTileQuantum_m),
                          static_cast<float>((cy + q.xyz[3 * i + 1]) * kTileQuantum_m),
                          static_cast<float>((q.z_base + static_cast<double>(q.xyz[3 * i + 2])) * kTileQuantum_m));
  }
  t.intensity = q.intensity;
  return t;
}

}  // namespace pceslam::pipeline
