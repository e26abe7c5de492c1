#pragma once
/// Sweep-to-sweep motion (PCE-SLAM step 2, after LOAM's odometry): the sweep's features split in
/// ring batches, each batch's motion estimated against the previous sweep's features in its own
/// oneTBB task by Levenberg-Marquardt on point-to-line and point-to-plane distances, with the
/// constant-velocity prior a term of its cost; the batches fused by their information, so that
/// what no batch constrains stays at the prior.
#include <algorithm>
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

/// What a motion is believed to be before the features are looked at: the motion and its
/// information (twist order: rotation vector, then translation; 1/rad^2 and 1/m^2; zero: none).
struct MotionPrior {
  Pose motion = Pose::Identity();
  Matrix6d information = Matrix6d::Zero();
};

/// The constant-velocity prior for a motion `motion` (the last motion already scaled to the time
/// elapsed, `ratio` times the last one's interval): standard deviations config's prior_sigma_m
/// and prior_sigma_deg, grown by the square of the ratio after a gap (how far a bounded
/// acceleration takes a motion from constant velocity).
[[nodiscard]] MotionPrior constant_velocity_prior(const Pose& motion, double ratio, const SweepToSweepConfig& config);

/// A motion over one sweep: the sweep's end frame in its start frame.
struct MotionEstimate {
  Pose motion = Pose::Identity();
  /// Inverse covariance (twist order): the pairs' J^T W J over the residual variance at the
  /// solution, plus the prior's; the prior's alone when there were too few pairs.
  Matrix6d information = Matrix6d::Zero();
  std::size_t correspondences = 0;
  std::size_t iterations = 0;
  double rms = 0.0;  ///< robust-weighted residual RMS of the pairs (m)
};

/// One batch of rings: `edges` and `planes` (sensor frame, each at its time: the fraction of the
/// motion's interval, 0 at the previous sweep's end) against `model`, from the prior's motion.
[[nodiscard]] MotionEstimate estimate_sweep_motion(const std::vector<FeaturePoint>& edges,
                                                   const std::vector<FeaturePoint>& planes, const SweepModel& model,
                                                   const MotionPrior& prior, const SweepToSweepConfig& config);

/// The batch (of `batches`) that ring `ring` of `rings` belongs to: consecutive rings together.
[[nodiscard]] inline std::size_t ring_batch(std::size_t ring, std::size_t rings, std::size_t batches) {
  return std::min(batches - 1, ring * batches / std::max<std::size_t>(1, rings));
}

/// The fused sweep-to-sweep motion.
struct SweepToSweep {
  Pose motion = Pose::Identity();           ///< the sweep's end frame in the previous sweep's end frame
  Matrix6d information = Matrix6d::Zero();  ///< fused, the prior's included
  std::vector<MotionEstimate> batches;      ///< each batch's own estimate (its share of the prior included)
  std::vector<bool> batch_ok;               ///< the batch had enough pairs
  int degenerate = 0;                       ///< directions in which the pairs together know less than the prior
  double batch_max_ms = 0, batch_sum_ms = 0;
};

/// The sweep's `edges` and `planes` split into config.batches batches of rings (of `rings`), one
/// oneTBB task each against `previous`, each with 1/batches of the prior's information. The
/// fusion weighs each batch by its covariance plus the error its normal matrix does not show
/// (config's batch_sigma_*), and adds the prior.
[[nodiscard]] SweepToSweep estimate_sweep_to_sweep(const std::vector<FeaturePoint>& edges,
                                                   const std::vector<FeaturePoint>& planes, std::size_t rings,
                                                   const SweepModel& previous, const MotionPrior& prior,
                                                   const SweepToSweepConfig& config);

}  // namespace pceslam::pipeline
