#pragma once
/// The map in RAM: world points, voxel-filtered (one point per voxel of `voxel_m`), held in the
/// tiles of a fixed grid so that the parts far from the vehicle can leave memory as whole tiles
/// and come back from disk.
#include <cstdint>
#include <memory>
#include <optional>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/tiles.hpp"

namespace pceslam::pipeline {

struct MapSnapshot;

/// Where tiles go when they change or leave RAM, and where they come back from. Called from
/// the local map's thread; changed() must not block for long (queue the work).
class TileBackend {
 public:
  virtual ~TileBackend() = default;
  /// True when a tile for `key` is stored (cheap: called for each tile entering the RAM radius).
  [[nodiscard]] virtual bool has(TileKey key) = 0;
  /// The stored tile at its latest version; nullopt when it cannot be read (the backend reports why).
  [[nodiscard]] virtual std::optional<Tile> fetch(TileKey key) = 0;
  /// Tiles that changed since they were last handed over, as immutable copies; `evicted` tells
  /// which of them have left RAM (the backend then holds the only copy until it is stored).
  virtual void changed(std::vector<std::shared_ptr<const Tile>> tiles, std::vector<TileKey> evicted) = 0;
};

class TiledMap {
 public:
  /// `tile_m`: the grid's edge; `voxel_m`: the voxel filter's edge.
  explicit TiledMap(double voxel_m, double tile_m = 50.0);

  /// Adds world points whose voxel is still empty, with their intensity (0 when `intensity` is
  /// shorter), as points of sweep `sweep` (Tile::sweep); returns how many were added (appended
  /// to `added` when given). Each tile that gained points goes up one version.
  std::size_t insert(const std::vector<Eigen::Vector3f>& points, const std::vector<std::uint8_t>& intensity = {},
                     std::vector<Eigen::Vector3f>* added = nullptr, std::uint32_t sweep = kNoSweep);
  /// Adds a stored tile's points (those whose voxel is free; appended to `added`); the tile's
  /// version becomes the larger of the two, plus one if the tile held points already.
  std::size_t merge(const Tile& tile, std::vector<Eigen::Vector3f>* added = nullptr);

  /// Removes every tile farther than `radius` (horizontally) from `centre` and returns them
  /// with whether each changed since it was last handed over.
  struct Evicted {
    std::shared_ptr<const Tile> tile;
    bool changed = false;
  };
  std::vector<Evicted> evict(const Eigen::Vector3d& centre, double radius);
  /// Copies of the tiles changed since the last call; they count as handed over.
  [[nodiscard]] std::vector<std::shared_ptr<const Tile>> take_changed();
  /// The tile in RAM for `key`, or nullptr.
  [[nodiscard]] const Tile* find(TileKey key) const;
  [[nodiscard]] std::vector<TileKey> keys() const;

  /// Points within `radius` of `centre`.
  [[nodiscard]] std::vector<Eigen::Vector3f> within(const Eigen::Vector3d& centre, double radius) const;
  /// A local-map snapshot of the points within `radius` (its base tree; no recent points).
  [[nodiscard]] std::shared_ptr<MapSnapshot> snapshot(const Eigen::Vector3d& centre, double radius) const;
  /// Every point in RAM (a copy), tile by tile.
  [[nodiscard]] std::vector<Eigen::Vector3f> points() const;
  [[nodiscard]] std::size_t size() const noexcept { return points_; }
  [[nodiscard]] std::size_t tiles() const noexcept { return tiles_.size(); }
  [[nodiscard]] double tile_m() const noexcept { return tile_m_; }
  [[nodiscard]] double voxel_m() const noexcept { return voxel_; }

 private:
  struct Cell {
    Tile tile;
    std::uint64_t handed = 0;  ///< the version last handed over (take_changed, evict)
  };
  Cell& cell(TileKey key);
  double voxel_;
  double tile_m_;
  std::unordered_map<TileKey, Cell, TileKeyHash> tiles_;
  VoxelKeySet occupied_;
  std::size_t points_ = 0;
};

}  // namespace pceslam::pipeline
