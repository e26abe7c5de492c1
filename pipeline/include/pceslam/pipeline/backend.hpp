#pragma once
/// The back end (issues 19 and 20): keyframes of the odometry, the GPS fixes and loop closures
/// (loop_closure.hpp) in a pose graph (pose_graph.hpp), solved over a sliding window after each
/// fix, and from a closure's older end after each closure, on a thread of its own, so that the
/// odometry's pose is never delayed by it. The odometry's poses stay what they are;
/// the back end gives the correction that takes them to the fused estimate, in the map frame and
/// (once the fixes place the map) on the Earth.
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "pceslam/drivers/sweep.hpp"
#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/geo.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/loop_closure.hpp"
#include "pceslam/pipeline/odometry.hpp"

namespace pceslam::pipeline {

/// Why a fix was not used.
enum class FixRejection : std::uint8_t {
  low_quality,  ///< HDOP over GpsFusionConfig::max_hdop or fewer satellites than min_satellites
  frozen,       ///< at the last fix's position while the odometry moved (a receiver stuck)
  gated,        ///< disagrees with the graph's estimate beyond the chi-square gate
  unpaired,     ///< no odometry at its time (before the first sweep, across a gap of over a second)
  stale,        ///< older than a fix already taken (out of order)
};
inline constexpr std::size_t kFixRejections = 5;
static_assert(static_cast<std::size_t>(FixRejection::stale) + 1 == kFixRejections);
[[nodiscard]] const char* to_string(FixRejection r);

/// What the fused pose rests on.
enum class Basis : std::uint8_t {
  odometry,  ///< not on the Earth yet (no fix, too few, too short a baseline) or fusion off
  gps,       ///< a fix was used within the last GpsFusionConfig::outage_s
  outage,    ///< on the Earth, but no fix used lately: the odometry carries it
};
[[nodiscard]] const char* to_string(Basis b);

/// Where the map frame is on the Earth: T_enu_map in the east-north-up frame at `origin`.
struct Placement {
  Geodetic origin;
  Pose T_enu_map = Pose::Identity();
  /// The same as a GeoFrame (the map's origin on the Earth and its x axis's heading).
  [[nodiscard]] GeoFrame geo_frame() const;
};

/// The latest correction: the fused pose is T_fused_odometry * the odometry's pose.
struct Correction {
  Pose T_fused_odometry = Pose::Identity();
  std::optional<Placement> placement;
  Basis basis = Basis::odometry;
  double sigma_m = 0.0;  ///< horizontal position sigma per axis of the fused pose (approximate), when placed
  /// The map frame (the odometry's, which the map's tiles are in) placed on the Earth as a
  /// whole: the rigid 2-D fit of the keyframes' odometry poses to where the graph puts them.
  /// Refitted every 30 fixes used; `map_georeference_fixes` says after how many.
  std::optional<GeoFrame> map_georeference;
  std::size_t map_georeference_fixes = 0;
  std::size_t loop_closures = 0;  ///< in the graph so far (those against the stored map too): the correction rests on them too
};

/// The back end's estimate as it stands, for keeping with the map while the run goes on: each
/// keyframe's time and correction (T_fused_odometry, as final_pose() uses them), the placement,
/// and what it rests on. Published by the graph's thread after each closure and every
/// kTableEvery keyframes (Backend::keyframe_corrections).
struct KeyframeCorrections {
  std::vector<std::int64_t> stamp_ns;
  std::vector<Pose> T_fused_odometry;
  std::optional<Placement> placement;
  std::size_t fixes = 0;
  std::size_t loop_closures = 0;
  std::size_t map_closures = 0;  ///< against the keyframes stored with a continued map (BackendStats::map_closures)
  /// The graph's solves so far (the final one counted too): a table with the same count as an
  /// earlier one holds its corrections, and for the keyframes added since, the last of them.
  std::size_t solves = 0;
  std::uint64_t revision = 0;  ///< counts up with each table published
  /// The correction at `stamp_ns`: between two keyframes interpolated, before the first the
  /// first's, after the last the last's; the identity for an empty table.
  [[nodiscard]] Pose at(std::int64_t stamp_ns) const;
  static constexpr std::size_t kTableEvery = 10;
};

struct BackendStats {
  std::size_t keyframes = 0;
  std::size_t fixes = 0;            ///< fixes received (an epoch's RMC and GGA count once)
  std::size_t used = 0;
  std::array<std::size_t, kFixRejections> rejected{};
  std::size_t rejoined = 0;         ///< runs of gated fixes taken after all (the odometry drifted)
  std::size_t solves = 0;
  std::vector<double> solve_ms;     ///< each window solve's time
  double final_solve_ms = 0.0;
  /// The odometry's systematic tilt per distance as the graph estimated it (PoseGraph::
  /// tilt_rate(): across and along the travel, deg per 100 m).
  Eigen::Vector2d tilt_rate_deg_per_100m = Eigen::Vector2d::Zero();
  /// The final solve's test of the rate (PoseGraph::tilt_rate_chi2; -1: not tested), and the
  /// window solves that kept it.
  double tilt_rate_chi2 = -1.0;
  std::size_t tilt_rate_kept_solves = 0;
  /// Loop closure (loop_closure.hpp): candidates verified, closures put in the graph, candidates
  /// rejected (by LoopRejection), and each closure's solve time.
  std::size_t loop_candidates = 0;
  std::size_t loop_closures = 0;
  std::array<std::size_t, kLoopRejections> loop_rejected{};
  std::vector<double> loop_ms;  ///< each candidate's verification time (after finish())
  /// Closures against the keyframes stored with the map (PoseGraph::Tie; candidates and
  /// rejections counted with the others), and how many stored keyframes there are.
  std::size_t map_closures = 0;
  std::size_t loop_stored = 0;
  std::size_t loop_stored_left_out = 0;  ///< the oldest, beyond their share of BackendConfig::loop_memory_mb
  std::size_t loop_keyframes = 0;   ///< keyframes kept for loops
  std::size_t loop_bytes = 0;       ///< the RAM their points take
  std::size_t loop_forgotten = 0;   ///< keyframes whose points were let go (BackendConfig::loop_memory_mb)
};

class Backend {
 public:
  /// `threaded`: the graph works on a thread of its own (live); else inside add_*() calls, in
  /// the same order, so that a replay gives the same result on any machine (the thread's
  /// results are the same too, but the real-time correction arrives later).
  /// `stored`: the keyframes stored with a continued map (store::TileStore::keyframes, in the
  /// map frame, this run's odometry's): with loop closure on, this run closes loops against them too.
  Backend(const PipelineConfig& config, bool threaded, std::vector<KeptKeyframe> stored = {});
  ~Backend();
  Backend(const Backend&) = delete;
  Backend& operator=(const Backend&) = delete;

  /// The odometry's result for a sweep (cheap: queued for the graph).
  void add_sweep(const SweepResult& r);
  /// A fix from a position packet (cheap: queued).
  void add_fix(const drivers::GpsFix& fix);
  [[nodiscard]] Correction correction() const;

  /// Everything queued is worked off and the whole graph solved once more.
  void finish();
  /// The thread ends after the event at hand; what is queued is dropped, no final solve (a
  /// daemon stopping, whose last poses are out: the final solve of hours of keyframes would only
  /// delay its exit). stats() then reads as of that moment; final_pose() is not for after it.
  void stop();
  /// After finish(): the back end's final estimate of the pose the odometry had as `odometry`
  /// at `stamp_ns` (the keyframes' corrections interpolated in time).
  [[nodiscard]] Pose final_pose(std::int64_t stamp_ns, const Pose& odometry) const;
  /// After finish() or stop(): T_fused_odometry at `stamp_ns`, the correction that takes the
  /// odometry's pose (and the map points of that sweep) to the back end's estimate, interpolated
  /// between keyframes as final_pose(); after stop() as the last solve left the graph. The
  /// identity while no fix and no closure is in the graph.
  [[nodiscard]] Pose correction_at(std::int64_t stamp_ns) const { return final_pose(stamp_ns, Pose::Identity()); }
  /// The latest KeyframeCorrections (null before the first keyframe): safe from any thread
  /// while the graph works; after finish(), the final estimate's.
  [[nodiscard]] std::shared_ptr<const KeyframeCorrections> keyframe_corrections() const;
  /// From now on the keyframes kept for loops are handed out too (take_kept_keyframes), for
  /// storing with the map, except where a stored one (the constructor's) is within half of
  /// BackendConfig::loop_every_m. Until then they are not (nothing would take them).
  void hand_out_keyframes();
  /// The keyframes handed out since the last call (with the odometry's poses); safe from any thread.
  [[nodiscard]] std::vector<KeptKeyframe> take_kept_keyframes();
  /// Whether anything (a fix or a closure) moved the graph away from the odometry.
  [[nodiscard]] bool corrects() const;
  /// After finish(): the map's final placement on the Earth (none without usable fixes).
  [[nodiscard]] std::optional<Placement> placement() const;
  /// The map frame on the Earth as the graph has it (Correction::map_georeference); after
  /// finish() or stop(), fitted to the graph as it then is.
  [[nodiscard]] std::optional<GeoFrame> map_georeference() const;
  [[nodiscard]] BackendStats stats() const;
  /// A closure in the graph: its two keyframes' times, the measured T_from_to and how it fitted.
  struct Closure {
    std::int64_t from_ns = 0, to_ns = 0;
    Pose T_from_to = Pose::Identity();
    double overlap = 0.0, residual_m = 0.0, offset_m = 0.0;  ///< LoopClosure's
    bool to_map = false;  ///< against a keyframe stored with the map (from_ns is its time)
  };
  /// After finish() or stop(): the closures in the order they were found.
  [[nodiscard]] std::vector<Closure> closures() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// T_vehicle_sensor from the mount's keys (roll about x first, then pitch, then yaw).
[[nodiscard]] Pose mount_pose(const MountConfig& mount);

/// T_to_from: a pose in the ENU frame at `from` into the ENU frame at `to` (exact on the
/// ellipsoid: the two tangent planes are rotated against each other by the meridian's
/// convergence and the curvature between them).
[[nodiscard]] Pose enu_to_enu(const Geodetic& from, const Geodetic& to);

}  // namespace pceslam::pipeline
