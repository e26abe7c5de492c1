#pragma once
/// Sweep-to-map registration (PCE-SLAM step 4, after LOAM's mapping): point-to-plane (and
/// point-to-line) ICP of the sweep's deskewed features against the local map, with the
/// continuous-time deskew re-applied as the estimate moves.
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/local_map.hpp"

namespace pceslam::pipeline {

struct IcpResult {
  Pose pose = Pose::Identity();   ///< T_world_end
  std::size_t iterations = 0;
  std::size_t correspondences = 0;
  double mean_error = 0.0;        ///< mean absolute residual of the used pairs (m)
  int degenerate = 0;             ///< directions kept from the prediction
  Vector6d eigenvalues = Vector6d::Zero();
  /// The last normal matrix J^T W J (rotation about the sensor, then translation; world axes):
  /// the pose's covariance is about sigma^2 times its inverse.
  Matrix6d information = Matrix6d::Zero();
  /// With deskew: the sweep's motion (T_start_end) estimated with the pose, that the points are
  /// deskewed with; else the identity.
  Pose motion = Pose::Identity();
  bool converged = false;
  std::size_t associations = 0;   ///< how many times the map neighbourhoods were searched
  std::size_t searched_points = 0;  ///< map searches made, over all associations (the main cost)
};

/// The share of `points` registered that ICP paired with the map (0 without points).
[[nodiscard]] inline double paired_share(const IcpResult& icp, std::size_t points) noexcept {
  return points > 0 ? static_cast<double>(icp.correspondences) / static_cast<double>(points) : 0.0;
}

/// Continuous-time deskew inside ICP: the points were measured at sweep fractions `times`, and
/// are put in the end frame with the sweep's motion, estimated with the pose from two priors: it
/// starts at `start` (T_world at the sweep's start: the last pose, MappingConfig's
/// continuity_sigma), and it is the motion from `start` to the prediction (constant velocity)
/// within motion_sigma (what acceleration can change over the sweep).
struct IcpDeskew {
  const std::vector<float>& times;
  Pose start;
  /// The points already deskewed with the motion from `start` to the prediction (optional):
  /// the first association uses them instead of deskewing again.
  const std::vector<Eigen::Vector3f>* at_prediction = nullptr;
  /// The constant-velocity motion (T_start_end); nullptr: the motion from `start` to the prediction.
  const Pose* velocity = nullptr;
  double motion_sigma_m = 0.03;
  double motion_sigma_deg = 0.2;
  /// How far the sweep's start may be from `start` (0: MappingConfig's continuity_sigma).
  double start_sigma_m = 0.0;
  double start_sigma_deg = 0.0;
};

/// Sweep-to-map point-to-plane ICP: `points` (in the sweep's end frame, or as measured with
/// `deskew`) against the local map, from `prediction` (T_world_end). Each point's map plane or
/// line is searched at one estimate and reused while the estimate moves less than
/// MappingConfig::reassociate_m / reassociate_deg from it; convergence is confirmed on fresh ones.
/// `prediction_sigma_m`: how wrong the prediction may be (m); pairs are searched up to three
/// times as far and the robust kernel is at least this wide.
[[nodiscard]] IcpResult register_to_map(const std::vector<Eigen::Vector3f>& points, const MapSnapshot& map,
                                        const Pose& prediction, const MappingConfig& config,
                                        const IcpDeskew* deskew = nullptr, double prediction_sigma_m = 0.0);

}  // namespace pceslam::pipeline
