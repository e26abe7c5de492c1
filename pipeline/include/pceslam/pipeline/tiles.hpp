#pragma once
/// The map's tiles: square cells of a fixed world grid (x east, y north, edge `tile_m`), each
/// holding its voxel-filtered map points (world frame, with intensity) and a version that grows
/// with every change; and their quantised form (1 cm relative to the tile's corner) for DDS.
#include <compare>
#include <cstdint>
#include <functional>
#include <vector>

#include <Eigen/Core>

namespace pceslam::pipeline {

/// A tile's place on the grid: tile (x, y) covers [x * tile_m, (x + 1) * tile_m) east and the
/// same north; negative keys are the tiles west and south of the origin.
struct TileKey {
  std::int32_t x = 0;
  std::int32_t y = 0;
  auto operator<=>(const TileKey&) const = default;
};

struct TileKeyHash {
  std::size_t operator()(const TileKey& k) const noexcept {
    return std::hash<std::uint64_t>{}((static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.x)) << 32) |
                                      static_cast<std::uint32_t>(k.y));
  }
};

/// The tile holding world point (x, y); `tile_m` > 0.
[[nodiscard]] TileKey tile_of(double x_m, double y_m, double tile_m) noexcept;
/// The tile's south-west corner in world metres.
[[nodiscard]] Eigen::Vector2d tile_corner(TileKey key, double tile_m) noexcept;
/// Horizontal distance from (x, y) to the nearest point of the tile (0 inside it).
[[nodiscard]] double tile_distance(TileKey key, double tile_m, double x_m, double y_m) noexcept;
/// The keys of every tile within `radius_m` (horizontally) of (x, y).
[[nodiscard]] std::vector<TileKey> tiles_within(double x_m, double y_m, double radius_m, double tile_m);

/// A map point's sweep when not known (a tile written before points carried it).
inline constexpr std::uint32_t kNoSweep = 0xFFFFFFFFU;

struct Tile {
  TileKey key;
  std::uint64_t version = 0;               ///< 1 for a new tile, +1 for every update that added points
  std::vector<Eigen::Vector3f> points;     ///< world frame, metres; all inside the tile
  std::vector<std::uint8_t> intensity;     ///< one per point (the sensor's calibrated reflectivity)
  /// One per point: the map's number of the sweep that added it (SweepResult::map_sweep), so
  /// that the map can be moved sweep by sweep to where the back end puts each sweep
  /// (store::TileStore::correct); kNoSweep when not known.
  std::vector<std::uint32_t> sweep;

  [[nodiscard]] std::size_t size() const noexcept { return points.size(); }
};

/// One centimetre: the resolution of tiles on DDS.
inline constexpr double kTileQuantum_m = 0.01;

/// A tile's points as integers of kTileQuantum_m from (corner x, corner y, z_base): three per
/// point, x and y in [0, tile_m / quantum], z from the tile's lowest point. Tiles up to 655 m.
/// The DDS sample carries these integers; a subscriber rebuilds the points as dequantise() does:
/// x = (round(key.x * tile_m / quantum) + xyz[3i]) * quantum, y likewise, z = (z_base + xyz[3i+2]) * quantum.
struct QuantisedTile {
  TileKey key;
  std::uint64_t version = 0;
  double tile_m = 0.0;
  std::int32_t z_base = 0;                 ///< in quanta: the tile's lowest point, rounded down
  std::vector<std::uint16_t> xyz;          ///< 3 per point
  std::vector<std::uint8_t> intensity;     ///< one per point
  std::size_t clamped = 0;                 ///< points whose height span exceeded 655 m (set to the extreme)

  [[nodiscard]] std::size_t size() const noexcept { return intensity.size(); }
};

/// Rounds each coordinate to the nearest quantum (a point on the tile's far edge is kept in it).
[[nodiscard]] QuantisedTile quantise(const Tile& tile, double tile_m);
/// Each point back at its quantum's value; throws std::invalid_argument when sizes disagree.
[[nodiscard]] Tile dequantise(const QuantisedTile& q);

}  // namespace pceslam::pipeline
