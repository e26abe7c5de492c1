#pragma once
/// The per-sweep pipeline (PCE-SLAM Fig. 1): features, sweep-to-sweep motion in ring batches run
/// as oneTBB tasks, deskew, sweep-to-map ICP against the asynchronously searched local map,
/// transform integration, map update.
#include <cstdint>
#include <functional>
#include <deque>
#include <memory>
#include <utility>
#include <optional>
#include <vector>

#include "pceslam/drivers/sweep.hpp"
#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/features.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/local_map.hpp"
#include "pceslam/pipeline/sweep_to_map.hpp"
#include "pceslam/pipeline/sweep_to_sweep.hpp"
#include "pceslam/pipeline/relocalise.hpp"
#include "pceslam/pipeline/standstill.hpp"
#include "pceslam/pipeline/tiles.hpp"

namespace pceslam::pipeline {

/// Milliseconds per stage of one sweep.
struct StageTimes {
  double features = 0, sweep_to_sweep = 0, deskew = 0, map_wait = 0, sweep_to_map = 0, map_update = 0, total = 0;
  double map_build = 0;       ///< the map thread's work for this sweep's local map (not in total)
  double map_base_build = 0;  ///< the radius search and build of the base tree in use (not in total)
  double batch_max = 0, batch_sum = 0;  ///< the slowest batch and the sum of all (overlap = sum / max)
};

/// How the track stands after a sweep.
enum class Track : std::uint8_t {
  starting,     ///< the first sweep: the map starts at its pose
  tracking,     ///< registered against the map from the prediction
  bridged,      ///< registered from a prediction over a gap in the data (its uncertainty widened)
  relocalised,  ///< found again by the pose search (after a long gap, or when ICP was not taken)
  lost,         ///< not registered: the pose is the prediction (dead reckoning); the map is not updated
  /// Lost for longer than the search can reach (its uncertainty beyond TrackingConfig::
  /// max_search_radius_m) while mapping: the map continues from the dead-reckoned pose, so the
  /// poses and the map after it are offset from those before by that pose's error.
  restarted,
};
inline constexpr std::size_t kTracks = 6;
static_assert(static_cast<std::size_t>(Track::restarted) + 1 == kTracks);
[[nodiscard]] const char* to_string(Track t);

/// Why ICP's result from the prediction was not taken (and the pose searched for).
enum class Refusal : std::uint8_t {
  none,      ///< taken, or nothing to register against
  pairs,     ///< fewer pairs than TrackingConfig::min_pairs, or no finite result
  residual,  ///< mean residual over TrackingConfig::max_error_ratio times the recent ones'
  paired,    ///< a share of points paired below TrackingConfig::min_paired_ratio of the recent share
  jump,      ///< farther from the prediction than the vehicle can have moved (max_jump_m, max_jump_deg)
};
inline constexpr std::size_t kRefusals = 5;
static_assert(static_cast<std::size_t>(Refusal::jump) + 1 == kRefusals);
[[nodiscard]] const char* to_string(Refusal r);

struct SweepResult {
  std::uint64_t index = 0;
  /// The sweep's number in the map, which its map points carry (Tile::sweep): index counted on
  /// from Odometry::number_sweeps_from (a map continued on another day goes on from its last).
  std::uint32_t map_sweep = kNoSweep;
  std::int64_t stamp_ns = 0;      ///< the sweep's end: the time `pose` refers to
  Pose pose = Pose::Identity();   ///< T_world_sensor at stamp_ns
  Pose motion = Pose::Identity(); ///< since the last sweep's end (end frame in that frame), after ICP
  std::size_t edges = 0, planes = 0, map_points = 0;
  std::size_t source_points = 0;  ///< the points registered (one per source voxel)
  IcpResult icp;
  int s2s_degenerate = 0;
  Pose prediction_motion = Pose::Identity();  ///< the motion ICP started from (sweep-to-sweep, or constant velocity)
  double prediction_sigma_m = 0.0;  ///< how wrong the prediction may be (translation, rotation as displacement at 20 m)
  double gap_s = 0.0;             ///< silence before this sweep: its start after the last sweep's end (lost packets, dropped sweeps)
  Track track = Track::starting;
  Refusal refused = Refusal::none;  ///< why the registration from the prediction was not taken
  bool registered = false;        ///< ICP's result was taken (tracking, bridged, relocalised)
  /// A registration taken, against the recent ones (1: as usual, and for the first of a map):
  /// its mean residual over theirs, and its share of points paired over theirs.
  double error_ratio = 1.0, paired_ratio = 1.0;
  std::size_t searched = 0;       ///< candidates tried by a pose search (at the start, or to find the track again)
  /// How far ICP's pose is from where the sensor came to rest (or from the last pose), in the
  /// points' own units (standstill_d2()); `still`: not far enough to show a motion, so the pose
  /// is that resting pose.
  double still_d2 = 0.0;
  bool still = false;
  StageTimes ms;
  /// The sweep's mapping features, deskewed, in its end frame (the points the map got): what
  /// the back end keeps of a keyframe for loop closure. Null for a lost sweep.
  std::shared_ptr<const std::vector<Eigen::Vector3f>> cloud;
  /// Registered, and ICP converged: the pose is what the map says.
  [[nodiscard]] bool converged() const noexcept { return registered && icp.converged; }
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
  /// Before the first sweep: the first sweep's number in the map (SweepResult::map_sweep); 0
  /// unless a stored map already has sweeps (store::MapInfo::sweeps).
  void number_sweeps_from(std::uint32_t first);
  /// Called with the sweep's result as soon as its pose is known, before the map update (whose
  /// time, and the total, are not in it yet): what waits for the pose need not wait for that.
  using PoseSink = std::function<void(const SweepResult&)>;
  SweepResult process(const drivers::Sweep& sweep, const PoseSink& on_pose = {});
  /// The input outruns the pipeline (live: sweeps are waiting or were dropped for the next one):
  /// no search that only checks a registration already taken (TrackingConfig::doubt_error_ratio),
  /// whose time would drop more sweeps and so make the next gap longer.
  void set_behind(bool behind) noexcept { behind_ = behind; }
  /// Hands every changed tile to the backend (for shutdown; waits for the map thread).
  void flush_map() { map_->flush(); }
  /// A copy of the map's points (waits for the map thread).
  [[nodiscard]] std::vector<Eigen::Vector3f> map_points() const { return map_->points(); }
  [[nodiscard]] const PipelineConfig& config() const noexcept { return config_; }

 private:
  struct Prediction;
  struct Deskewed;
  struct Source;
  // The steps of process(), in order.
  FeatureSet extract(const drivers::Sweep& sweep, SweepResult& res) const;
  Prediction predict(const drivers::Sweep& sweep, const FeatureSet& f, SweepResult& res);
  Deskewed deskew_features(const FeatureSet& f, const Prediction& pred) const;
  Source source_filter(const Deskewed& d) const;
  void register_sweep(const Source& src, const std::shared_ptr<MapSnapshot>& snap, const Prediction& pred, SweepResult& res);
  void update(Deskewed d, SweepResult& res);
  std::pair<Vector6d, double> recent_motion() const;
  void hold_still(const Prediction& pred, double interval_s, SweepResult& res);
  // Helpers of register_sweep.
  Refusal refusal(const IcpResult& icp, const Prediction& pred, std::size_t points) const;
  PoseSearchResult search_around(const Source& src, const MapSnapshot& snap, const Prediction& pred) const;

  PipelineConfig config_;
  std::size_t rings_;
  std::unique_ptr<LocalMap> map_;
  std::optional<Pose> rest_pose_;  ///< where the sensor came to rest, while it stands (standstill)
  std::optional<SweepModel> previous_;   ///< the last sweep's features, for sweep-to-sweep
  Pose pose_ = Pose::Identity();         ///< T_world_sensor at the last sweep's end (last_end_ns_)
  Pose velocity_ = Pose::Identity();     ///< the last motion, over velocity_ns_: the constant-velocity prediction
  std::int64_t last_end_ns_ = 0, velocity_ns_ = 0;
  /// The motions (twists) of the last sweeps registered one after the other, within
  /// tracking.velocity_window_s, with their intervals: the velocity a long gap is bridged with.
  std::deque<std::pair<Vector6d, std::int64_t>> recent_motions_;
  std::int64_t good_end_ns_ = 0;         ///< the end of the last sweep whose registration was taken
  std::int64_t last_search_ns_ = 0;      ///< the last sweep that searched for the track
  std::uint64_t count_ = 0;
  std::uint32_t first_sweep_ = 0;  ///< number_sweeps_from()
  bool seeded_ = false;
  std::optional<PoseSearch> search_;     ///< the start's search (start_at)
  std::uint64_t registrations_ = 0;
  std::uint64_t segment_registrations_ = 0;  ///< since the map started or restarted: the gates' running means cover these
  double prediction_dev2_ = 0.0;         ///< running mean square of the prediction's error per sweep (m^2)
  double error_mean_ = 0.0;              ///< running mean of the taken registrations' mean residual (m)
  double paired_mean_ = 0.0;             ///< ... and of the share of their points paired
  bool lost_ = false;
  bool behind_ = false;  ///< set_behind()
};

}  // namespace pceslam::pipeline
