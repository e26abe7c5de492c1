#pragma once
/// The local map: the voxel-filtered map points in the world frame, the snapshot of those near the
/// vehicle in KD-trees, prepared on the map's own thread; and voxel statistics of a point set (the
/// plane or line of the points in a voxel).
#include <condition_variable>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/tiled_map.hpp"

namespace pceslam::pipeline {


/// What a map point's neighbourhood looks like.
enum class VoxelShape : std::uint8_t { unknown, plane, line };

/// The local map for one registration: the map points near the vehicle in two KD-trees, a base
/// tree rebuilt every few sweeps (MappingConfig::downsample_every) and a small tree of the
/// points added since; queries see both as one point set (indices: base first, then recent).
struct MapSnapshot {
  std::shared_ptr<const KdTree> base;
  KdTree recent;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double build_ms = 0.0;       ///< this snapshot's work on the map thread (insert, recent tree)
  double base_build_ms = 0.0;  ///< the radius search and build of the base tree in use
  std::uint64_t base_id = 0;   ///< which base tree (0: none)

  [[nodiscard]] std::size_t size() const noexcept { return (base ? base->size() : 0) + recent.size(); }
  [[nodiscard]] const Eigen::Vector3f& point(std::size_t i) const {
    const std::size_t nb = base ? base->size() : 0;
    return i < nb ? base->points()[i] : recent.points()[i - nb];
  }
  /// Up to k (at most 16) nearest over both trees closer than sqrt(max_sq_dist), nearest first.
  std::size_t knn(const Eigen::Vector3f& q, std::size_t k, std::size_t* indices, float* sq_dists,
                  float max_sq_dist = std::numeric_limits<float>::max()) const;
};

/// The local map's own thread (PCE-SLAM: the map search runs asynchronously). It owns the map:
/// update() hands it a sweep's registered world points and the next sweep's predicted position,
/// and returns at once; the thread inserts the points, crops the map every downsample_every
/// sweeps, and prepares the next snapshot: the latest base tree plus a tree of the points added
/// since it. A new base tree (the points within the local radius) is built every
/// downsample_every sweeps on a second thread, so no sweep waits for it; until it is ready the
/// previous base and a longer recent list serve. take() waits only if the thread is not done.
/// The map is tiled (TiledMap): tiles beyond MappingConfig::ram_radius_m leave RAM for the
/// backend, stored tiles within it come back from it, and every downsample_every sweeps the
/// tiles that changed are handed to it.
class LocalMap {
 public:
  /// `backend` (may be null: tiles that leave RAM are dropped) must outlive the map.
  explicit LocalMap(const MappingConfig& config, TileBackend* backend = nullptr);
  ~LocalMap();
  LocalMap(const LocalMap&) = delete;
  LocalMap& operator=(const LocalMap&) = delete;
  /// A sweep's registered world points (with their intensity; may be empty), the sweep's number
  /// in the map (Tile::sweep) and where the next sweep is expected. With
  /// MappingConfig::update_map false the points are not added.
  void update(std::vector<Eigen::Vector3f> world, const Eigen::Vector3d& next_centre, std::vector<std::uint8_t> intensity = {},
              std::uint32_t sweep = kNoSweep);
  /// Before the first update: loads the stored tiles around `centre` and prepares the snapshot
  /// for the first registration (localising in a saved map, or continuing it).
  void seed(const Eigen::Vector3d& centre);
  /// Hands every changed tile to the backend now (waits for the thread); for shutdown.
  void flush();
  /// The snapshot for the next registration (nullptr before the first update); `waited_ms` how
  /// long this call blocked.
  std::shared_ptr<MapSnapshot> take(double* waited_ms = nullptr);
  /// A copy of the whole map in RAM (waits for the thread).
  [[nodiscard]] std::vector<Eigen::Vector3f> points();
  /// A copy of one tile in RAM, nullopt when it is not there (waits for the thread).
  [[nodiscard]] std::optional<Tile> tile(TileKey key);
  /// The keys of the tiles in RAM (waits for the thread).
  [[nodiscard]] std::vector<TileKey> tile_keys();

 private:
  struct Job {
    std::vector<Eigen::Vector3f> world;
    Eigen::Vector3d centre;
    std::vector<std::uint8_t> intensity;
    std::uint32_t sweep = kNoSweep;
  };
  struct Base {
    std::shared_ptr<const KdTree> tree;
    std::uint64_t id = 0;
    std::uint64_t cutoff = 0;  ///< recent points from this sequence number on are not in it
    double build_ms = 0.0;
  };
  void run(std::stop_token stop);
  void build_bases(std::stop_token stop);
  void process(Job job);  ///< the map thread's work for one update
  void exchange_tiles(const Eigen::Vector3d& centre);  ///< evict, hand over, load (map thread)
  void start_base(const Eigen::Vector3d& centre);      ///< the next base tree's points, to the builder
  void load_stored(const Eigen::Vector3d& centre);     ///< the backend's tiles within the RAM radius not in RAM yet
  /// Keeps only the job's points that go into tiles within the RAM radius, loading a stored tile
  /// they fall into first: a tile is never begun afresh while the backend holds it (the fresh
  /// one, with a lower version and only the new points, would leave RAM and replace it).
  void admit(Job& job);
  MappingConfig config_;
  TileBackend* backend_ = nullptr;
  TiledMap map_;
  std::vector<Eigen::Vector3f> recent_;  ///< points added, in order; recent_[0] has sequence number recent_first_
  std::uint64_t recent_first_ = 0;
  std::uint64_t updates_ = 0;
  Base base_;
  bool base_pending_ = false;
  std::uint64_t base_started_ = 0;
  double base_search_ms_ = 0.0;
  Base base_inline_;  ///< without the threads: the base built in process()
  std::uint64_t next_base_id_ = 1;

  std::mutex mutex_;
  std::condition_variable_any cv_;
  std::optional<Job> job_;
  bool busy_ = false;
  bool snapshot_ready_ = false;  ///< the snapshot of the update in progress is out (its crop may still run)
  std::shared_ptr<MapSnapshot> result_;
  // The base builder: one request at a time.
  std::optional<std::pair<std::vector<Eigen::Vector3f>, std::uint64_t>> base_job_;
  std::optional<Base> base_done_;
  std::jthread worker_, builder_;
};

}  // namespace pceslam::pipeline
