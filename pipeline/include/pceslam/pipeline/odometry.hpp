#pragma once
/// The per-sweep pipeline (PCE-SLAM Fig. 1): features, sweep-to-sweep motion in ring batches run
/// as oneTBB tasks, deskew, sweep-to-map ICP against the asynchronously searched local map,
/// transform integration, map update.
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>

#include "pceslam/drivers/sweep.hpp"
#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/features.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/local_map.hpp"
#include "pceslam/pipeline/registration.hpp"
#include "pceslam/pipeline/relocalise.hpp"

namespace pceslam::pipeline {

/// Milliseconds per stage of one sweep.
struct StageTimes {
  double features = 0, sweep_to_sweep = 0, deskew = 0, map_wait = 0, sweep_to_map = 0, map_update = 0, total = 0;
  double map_build = 0;       ///< the map thread's work for this sweep's local map (not in total)
  double map_base_build = 0;  ///< the radius search and build of the base tree in use (not in total)
  double batch_max = 0, batch_sum = 0;  ///< the slowest batch and the sum of all (overlap = sum / max)
};

struct SweepResult {
  std::uint64_t index = 0;
  std::int64_t stamp_ns = 0;      ///< the sweep's end: the time `pose` refers to
  Pose pose = Pose::Identity();   ///< T_world_sensor at stamp_ns
  Pose motion = Pose::Identity(); ///< over this sweep (end frame in start frame), after ICP
  std::size_t edges = 0, planes = 0, map_points = 0;
  IcpResult icp;
  int s2s_degenerate = 0;
  Pose prediction_motion = Pose::Identity();  ///< the motion ICP started from (sweep-to-sweep, or constant velocity)
  bool registered = false;        ///< ICP ran against a map (false for the first sweep)
  std::size_t searched = 0;       ///< candidates tried by the initial pose search (first sweep only)
  StageTimes ms;
};

class Odometry {
 public:
  /// `rings` of the sensor (16 for a VLP-16, 64 for KITTI's HDL-64E); `tiles` (may be null)
  /// stores the tiles that leave RAM and gives back the stored ones (it must outlive this).
  Odometry(const PipelineConfig& config, std::size_t rings, TileBackend* tiles = nullptr);
  ~Odometry();
  Odometry(const Odometry&) = delete;
  Odometry& operator=(const Odometry&) = delete;

  /// Before the first sweep: starts at `T_world_sensor` in the stored map (its tiles around it
  /// are loaded), so that the first sweep registers against it; with `search`, the first sweep
  /// searches for itself around that pose (search_pose()). Without it the first sweep starts
  /// the map at the identity.
  void start_at(const Pose& T_world_sensor, const std::optional<PoseSearch>& search = std::nullopt);
  /// Called with the sweep's result as soon as its pose is known, before the map update (whose
  /// time, and the total, are not in it yet): what waits for the pose need not wait for that.
  using PoseSink = std::function<void(const SweepResult&)>;
  SweepResult process(const drivers::Sweep& sweep, const PoseSink& on_pose = {});
  /// Hands every changed tile to the backend (for shutdown; waits for the map thread).
  void flush_map() { map_->flush(); }
  /// A copy of the map's points (waits for the map thread).
  [[nodiscard]] std::vector<Eigen::Vector3f> map_points() const { return map_->points(); }
  [[nodiscard]] const PipelineConfig& config() const noexcept { return config_; }

 private:
  PipelineConfig config_;
  std::size_t rings_;
  std::unique_ptr<LocalMap> map_;
  std::optional<SweepModel> previous_;
  Pose pose_ = Pose::Identity();
  Pose velocity_ = Pose::Identity();  ///< last sweep's motion: the constant-velocity prediction
  std::uint64_t count_ = 0;
  bool seeded_ = false;
  std::optional<PoseSearch> search_;
  std::uint64_t registrations_ = 0;
  double prediction_dev2_ = 0.0;  ///< running mean square of the prediction's error (m^2)
};

}  // namespace pceslam::pipeline
