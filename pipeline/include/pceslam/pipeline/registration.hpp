#pragma once
/// The two solvers: sweep-to-sweep motion (Levenberg-Marquardt on point-to-line and point-to-plane
/// distances to the previous sweep's features) and sweep-to-map point-to-plane ICP.
#include <array>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/features.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/local_map.hpp"

namespace pceslam::pipeline {

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

/// The previous sweep's mapping features, in its end frame (= this sweep's start frame).
struct SweepModel {
  KdTree edges, planes;
};
[[nodiscard]] SweepModel make_sweep_model(const std::vector<Eigen::Vector3f>& edges, const std::vector<Eigen::Vector3f>& planes);

/// A motion over one sweep: the sweep's end frame in its start frame.
struct MotionEstimate {
  Pose motion = Pose::Identity();
  Matrix6d information = Matrix6d::Zero();  ///< J^T W J at the solution (rotation, translation)
  std::size_t correspondences = 0;
  std::size_t iterations = 0;
  double rms = 0.0;
  int degenerate = 0;                       ///< directions kept from the initial guess
};

/// One batch of rings: `edges` and `planes` (sensor frame, their own times) against `model`.
[[nodiscard]] MotionEstimate estimate_sweep_motion(const std::vector<FeaturePoint>& edges,
                                                   const std::vector<FeaturePoint>& planes, const SweepModel& model,
                                                   const Pose& initial, const SweepToSweepConfig& config);

/// The point `p` measured at sweep fraction `s`, in the sweep's end frame, for the sweep motion `m`.
[[nodiscard]] inline Eigen::Vector3d to_end_frame(const Pose& m_inverse, const Pose& m, double s, const Eigen::Vector3d& p) {
  return m_inverse * (scale_motion(m, s) * p);
}

struct IcpResult {
  Pose pose = Pose::Identity();   ///< T_world_end
  std::size_t iterations = 0;
  std::size_t correspondences = 0;
  double mean_error = 0.0;        ///< mean absolute residual of the used pairs (m)
  int degenerate = 0;             ///< directions kept from the prediction
  Eigen::Matrix<double, 6, 1> eigenvalues = Eigen::Matrix<double, 6, 1>::Zero();
  /// The last normal matrix J^T W J (rotation about the sensor, then translation; world axes):
  /// the pose's covariance is about sigma^2 times its inverse.
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
  bool converged = false;
  std::size_t associations = 0;   ///< how many times the map neighbourhoods were searched
  std::size_t searched_points = 0;  ///< map searches made, over all associations (the main cost)
};

/// Continuous-time deskew inside ICP: the points were measured at sweep fractions `times`, and
/// at every association they are put in the end frame with the motion from `start` (T_world at
/// the sweep's start) to the current estimate.
struct IcpDeskew {
  const std::vector<float>& times;
  Pose start;
  /// The points already deskewed with the motion from `start` to the prediction (optional):
  /// the first association uses them instead of deskewing again.
  const std::vector<Eigen::Vector3f>* at_prediction = nullptr;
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
