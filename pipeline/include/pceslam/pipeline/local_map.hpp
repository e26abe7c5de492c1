#pragma once
/// The local map: a voxel map in the world frame holding each voxel's point moments (so every
/// voxel keeps its centroid and the plane or line its points span), and the snapshot of the voxels
/// within the local radius in a KD-tree, built asynchronously on its own thread.
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/geometry.hpp"

namespace pceslam::pipeline {

/// What a map point's neighbourhood looks like.
enum class VoxelShape : std::uint8_t { unknown, plane, line };

/// The local map for one registration: the map points near the vehicle in a KD-tree.
struct MapSnapshot {
  KdTree tree;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double build_ms = 0.0;  ///< radius search + tree build
  /// The plane or line fitted around a map point, computed the first time a registration needs it
  /// (MappingConfig::cached_fits); one registration at a time fills it.
  struct Fit {
    std::uint8_t shape = 0;  ///< VoxelShape
    Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
    Eigen::Vector3f dir = Eigen::Vector3f::UnitZ();
  };
  mutable std::vector<Fit> fits;
  mutable std::vector<std::uint8_t> fitted;
};

/// Voxel statistics of a point set (moments per voxel): the shape of the points in a voxel.
class VoxelMap {
 public:
  explicit VoxelMap(double voxel_m);
  void insert(const std::vector<Eigen::Vector3f>& points);
  /// The shape of the voxel holding `p` and its normal (plane) or direction (line).
  [[nodiscard]] std::pair<VoxelShape, Eigen::Vector3f> shape_at(const Eigen::Vector3f& p) const;

 private:
  struct Moments {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    std::uint32_t count = 0;
  };
  struct KeyHash {
    std::size_t operator()(const std::array<std::int32_t, 3>& k) const noexcept {
      return (static_cast<std::size_t>(static_cast<std::uint32_t>(k[0])) * 73856093U) ^
             (static_cast<std::size_t>(static_cast<std::uint32_t>(k[1])) * 19349663U) ^
             (static_cast<std::size_t>(static_cast<std::uint32_t>(k[2])) * 83492791U);
    }
  };
  [[nodiscard]] std::array<std::int32_t, 3> key(const Eigen::Vector3d& p) const;
  static std::pair<VoxelShape, Eigen::Vector3d> classify(const Moments& m);
  double voxel_;
  std::unordered_map<std::array<std::int32_t, 3>, Moments, KeyHash> voxels_;
};

/// The map: world points, voxel-filtered (one point per voxel of `voxel_m`), cropped to the
/// vehicle's surroundings.
class PointMap {
 public:
  explicit PointMap(double voxel_m);
  /// Adds world points whose voxel is still empty; returns how many were added.
  std::size_t insert(const std::vector<Eigen::Vector3f>& points);
  /// Drops points farther than `radius` from `centre`.
  std::size_t crop(const Eigen::Vector3d& centre, double radius);
  /// Points within `radius` of `centre` in a KD-tree.
  [[nodiscard]] std::shared_ptr<MapSnapshot> snapshot(const Eigen::Vector3d& centre, double radius) const;
  [[nodiscard]] std::size_t size() const noexcept { return points_.size(); }
  [[nodiscard]] const std::vector<Eigen::Vector3f>& points() const noexcept { return points_; }

 private:
  struct KeyHash {
    std::size_t operator()(std::uint64_t k) const noexcept { return static_cast<std::size_t>(k * 0x9E3779B97F4A7C15ULL >> 7); }
  };
  [[nodiscard]] std::uint64_t key(const Eigen::Vector3f& p) const;
  double voxel_;
  std::vector<Eigen::Vector3f> points_;
  std::unordered_map<std::uint64_t, std::uint32_t, KeyHash> occupied_;
};

/// The asynchronous local-map search: request() hands the worker a centre; take() returns the
/// snapshot, waiting only if the worker is not done yet. One requester.
class MapSearch {
 public:
  MapSearch(const PointMap& map, double radius, bool async);
  ~MapSearch();
  MapSearch(const MapSearch&) = delete;
  MapSearch& operator=(const MapSearch&) = delete;
  void request(const Eigen::Vector3d& centre);
  /// The snapshot of the last request (nullptr if none); `waited_ms` how long this call blocked.
  std::shared_ptr<MapSnapshot> take(double* waited_ms = nullptr);

 private:
  void run(std::stop_token stop);
  const PointMap& map_;
  double radius_;
  bool async_;
  std::mutex mutex_;
  std::condition_variable_any cv_;
  std::optional<Eigen::Vector3d> pending_;
  std::shared_ptr<MapSnapshot> result_;
  bool busy_ = false;
  std::jthread worker_;
};

}  // namespace pceslam::pipeline
