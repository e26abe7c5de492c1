#pragma once
/// Standstill: whether a registration shows the sensor moved from a reference pose at all.
///
/// A vehicle waiting at a light with traffic passing is where a scan-matcher drifts: each sweep's
/// registration has millimetres of error of its own (4 mm along the street from 250 pairs at
/// 3 cm on the static VeloView capture), and the moving cars pull it. Standing still is the
/// hypothesis "the pose is the reference pose"; ICP's points measure how far their pose is from
/// it in their own units: the squared Mahalanobis distance by the points' information, scaled to
/// the residuals they left. Below the chi-square bound of 6 degrees of freedom the data do not
/// show a motion, and the pose stays the reference (a zero-velocity update). The reference is
/// kept for as long as the sensor stands, so that a slow creep adds up until it shows.
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/sweep_to_map.hpp"

namespace pceslam::pipeline {

/// A registration seen as a test of standing still at `reference`.
struct StandstillTest {
  /// The squared Mahalanobis distance of ICP's pose from `reference`: the points' information
  /// (IcpResult::information, unit weights) over the variance of their residuals (from the mean
  /// absolute residual, as for a normal distribution: sigma = mean |r| sqrt(pi / 2)).
  double d2 = 0.0;
  /// The standard deviations of the pose along its worst-measured direction: translation (m)
  /// and rotation (deg). Motion in a direction the points hardly measure does not show in d2.
  double worst_sigma_m = 0.0, worst_sigma_deg = 0.0;
};
[[nodiscard]] StandstillTest standstill_test(const Pose& reference, const IcpResult& icp);

}  // namespace pceslam::pipeline
