#pragma once
/// Loop closure (issue 20): what the back end keeps of its keyframes to find a place it has
/// driven before, and the check of a candidate, as in SC-LeGO-LOAM and LIO-SAM but verified
/// against a map, not a single sweep. Every BackendConfig::loop_every_m of travel a keyframe
/// keeps its points (voxel-filtered, in its sensor frame) and a Scan Context. Its candidates:
/// the nearest older keyframe within the graph's uncertainty between the two (the travel
/// between them along the graph, through earlier closures, or both ends' GPS sigma), and the
/// best descriptor match anywhere (place_descriptor.hpp), which finds a place the drift has
/// carried beyond that. A candidate is verified by the project's own ICP: the keyframe's points
/// against the map of the keyframes around the candidate, searched around the guess
/// (search_pose). It is a closure only with enough of its points paired, a low residual, and a
/// transform within the graph's uncertainty of where the graph has it. The back end puts it in
/// the pose graph (PoseGraph::Loop).
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <utility>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/place_descriptor.hpp"

namespace pceslam::pipeline {

class PoseGraph;

/// A point at 1 cm in its keyframe's sensor frame (the features reach 100 m; int16 holds
/// +-327 m): half a float point's RAM, and below the map's 0.5 m voxels.
using PackedPoint = Eigen::Matrix<std::int16_t, 3, 1>;

/// A keyframe kept for loops as the map stores it, so that a map continued on a later day
/// closes loops against its earlier runs: the map's number of its sweep (or of the last
/// numbered before it), its time, its pose and its points (voxel-filtered, in its sensor frame).
/// Backend::kept_keyframes gives them with the odometry's pose; store::TileStore::keyframes
/// reads them back in the map frame as the map then stands (the corrections applied to that
/// sweep since, as to its points).
struct KeptKeyframe {
  std::uint32_t sweep = 0xFFFFFFFFU;
  std::int64_t stamp_ns = 0;
  Pose pose = Pose::Identity();  ///< T_frame_sensor
  std::vector<PackedPoint> points;
};

/// Why a candidate was not taken.
enum class LoopRejection : std::uint8_t {
  fit,           ///< ICP found no fit: too few of the points paired, or their residual too high
  inconsistent,  ///< the fit is farther from the graph's estimate than the graph's uncertainty allows
};
inline constexpr std::size_t kLoopRejections = 2;
static_assert(static_cast<std::size_t>(LoopRejection::inconsistent) + 1 == kLoopRejections);
[[nodiscard]] const char* to_string(LoopRejection r);

struct LoopCandidate {
  std::size_t keyframe = 0;     ///< the older keyframe (the graph's index)
  Pose guess = Pose::Identity();  ///< T_old_new to search around
  double radius_m = 0.0;        ///< positions within this of the guess are tried
  double yaw_range_deg = 0.0;   ///< and headings within this of its
  double sigma_m = 0.0;         ///< the graph's uncertainty between the two (one sigma)
  double sigma_yaw_deg = 0.0;
  bool from_descriptor = false;  ///< proposed by the place descriptor (else by the graph's positions)
  double descriptor_distance = 1.0;
  bool stored = false;  ///< `keyframe` is a stored keyframe's number (LoopDetector::add_stored), not the graph's
};

struct LoopClosure {
  std::size_t from = 0, to = 0;  ///< the older keyframe and the newer (the graph's indices)
  Pose T_from_to = Pose::Identity();
  Matrix6d information = Matrix6d::Identity();  ///< as a PoseGraph::Edge's
  double overlap = 0.0;          ///< the share of the keyframe's points paired with the map
  double residual_m = 0.0;       ///< their mean residual
  double offset_m = 0.0;         ///< how far the closure moves the newer keyframe from where the graph had it
  /// `from` is a stored keyframe's number (LoopDetector::add_stored), fixed at `T_map_from`: the
  /// closure ties the graph to the stored map (PoseGraph::Tie).
  bool stored = false;
  Pose T_map_from = Pose::Identity();
};

class LoopDetector {
 public:
  LoopDetector(const BackendConfig& backend, const MappingConfig& mapping, const ScanContextConfig& descriptor = {});

  /// Keeps keyframe `id` (ids ascending) for loops: `points` in its sensor frame (voxel-filtered
  /// here), `up` the vertical in that frame, `travelled_m` the odometry's travel to it from the
  /// start, `sigma_m` the back end's horizontal sigma of it on the Earth (infinite: not placed
  /// or no GPS).
  void add(std::size_t id, std::int64_t stamp_ns, double travelled_m, double sigma_m, const std::vector<Eigen::Vector3f>& points,
           const Eigen::Vector3d& up);
  /// A closure found between keyframes `from` and `to`: the graph's uncertainty between
  /// keyframes near both ends is then that of the travel to them from the closure.
  void closed(std::size_t from, std::size_t to);
  [[nodiscard]] std::size_t size() const noexcept { return keyframes_.size(); }
  /// The RAM the kept points and descriptors take, and how many keyframes let them go for
  /// BackendConfig::loop_memory_mb (the oldest first).
  [[nodiscard]] std::size_t bytes() const noexcept { return bytes_; }
  [[nodiscard]] std::size_t forgotten() const noexcept { return forgotten_; }

  /// A keyframe of an earlier run, stored with the map (KeptKeyframe, in the map frame, which
  /// is this run's: a continued map's odometry starts in it), `up_in_map` the vertical there. It
  /// stays where it is: a closure against it ties the graph to the stored map. The stored ones
  /// take at most half of BackendConfig::loop_memory_mb (the run's own keyframes the rest): false,
  /// and not kept, beyond it.
  bool add_stored(KeptKeyframe keyframe, const Eigen::Vector3d& up_in_map);
  [[nodiscard]] std::size_t stored() const noexcept { return stored_.size(); }
  [[nodiscard]] std::int64_t stored_stamp(std::size_t i) const { return stored_[i].keyframe.stamp_ns; }
  /// Whether a stored keyframe is within `radius_m` of `p` (the map frame).
  [[nodiscard]] bool near_stored(const Eigen::Vector3d& p, double radius_m) const;
  /// The last keyframe added's points as kept (for KeptKeyframe).
  [[nodiscard]] const std::vector<PackedPoint>& last_points() const { return keyframes_.back().points; }

  /// The candidates for the last keyframe added (at most two: by position, by descriptor).
  [[nodiscard]] std::vector<LoopCandidate> candidates(const PoseGraph& graph) const;
  /// The same among the stored keyframes: `since_tie_m` is the odometry's travel since the graph
  /// was last tied to the stored map (a continued map's start is in it), the uncertainty's
  /// reach.
  [[nodiscard]] std::vector<LoopCandidate> stored_candidates(const PoseGraph& graph, double since_tie_m) const;
  /// Verifies a candidate of the last keyframe added against the map around it.
  [[nodiscard]] std::variant<LoopClosure, LoopRejection> verify(const LoopCandidate& candidate, const PoseGraph& graph) const;

  [[nodiscard]] static std::vector<PackedPoint> pack(const std::vector<Eigen::Vector3f>& points);
  [[nodiscard]] static std::vector<Eigen::Vector3f> unpack(const std::vector<PackedPoint>& points);

 private:
  using Packed = PackedPoint;

  struct Keyframe {
    std::size_t id = 0;
    std::int64_t stamp_ns = 0;
    double travelled_m = 0.0;
    double sigma_m = 0.0;
    std::vector<Packed> points;  ///< empty once let go (loop_memory_mb)
    Eigen::Matrix3d level = Eigen::Matrix3d::Identity();  ///< R_level_sensor: the vertical to z
  };
  /// The entry of keyframe `id` (which was added).
  [[nodiscard]] const Keyframe& entry(std::size_t id) const;
  /// The graph's uncertainty between two kept keyframes: position (m) and heading (deg), one
  /// sigma; without `through_closures` over the direct travel alone (an upper bound).
  [[nodiscard]] std::pair<double, double> sigma(const Keyframe& a, const Keyframe& b, bool through_closures = true) const;
  /// How many of the last added are too recent to be candidates of the last one.
  [[nodiscard]] std::size_t recent() const;
  /// The Scan Context of `points` (a keyframe's, in its sensor frame) levelled by `up` (the
  /// vertical in that frame); `level` is set to that levelling, R_level_sensor.
  [[nodiscard]] ScanContext levelled_descriptor(const std::vector<Packed>& points, const Eigen::Vector3d& up, Eigen::Matrix3d& level) const;
  /// The drift's reach over `travelled_m` of odometry: position (m) and heading (deg), one sigma.
  [[nodiscard]] std::pair<double, double> drift_sigma(double travelled_m) const;
  /// The candidate's check: the last keyframe's points against `map` (in the candidate's
  /// frame, which the graph has at T_map_c), searched around c.guess.
  [[nodiscard]] std::variant<LoopClosure, LoopRejection> fit(const LoopCandidate& c, const Pose& T_map_c, std::vector<Eigen::Vector3f> map,
                                                             const PoseGraph& graph) const;
  /// A stored keyframe: its pose in the map frame, its points, its levelling.
  struct Stored {
    KeptKeyframe keyframe;
    Eigen::Matrix3d level = Eigen::Matrix3d::Identity();
  };

  BackendConfig config_;
  MappingConfig mapping_;
  ScanContextConfig descriptor_;
  std::vector<Keyframe> keyframes_;
  PlaceIndex index_;
  ScanContext last_descriptor_;  ///< the last added keyframe's
  std::vector<std::pair<std::size_t, std::size_t>> closures_;  ///< (from, to) entry positions, the last ones
  std::size_t bytes_ = 0;
  std::size_t forgotten_ = 0;  ///< keyframes_[0, forgotten_) have let their points go
  std::vector<Stored> stored_;
  std::size_t stored_bytes_ = 0;
  PlaceIndex stored_index_;  ///< the stored keyframes' descriptors, by their number
};

}  // namespace pceslam::pipeline
