#pragma once
/// Sweep-to-sweep motion (PCE-SLAM step 2, after LOAM's odometry): Levenberg-Marquardt on
/// point-to-line and point-to-plane distances of one batch of rings' features to the previous
/// sweep's features.
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/features.hpp"
#include "pceslam/pipeline/geometry.hpp"

namespace pceslam::pipeline {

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

}  // namespace pceslam::pipeline
