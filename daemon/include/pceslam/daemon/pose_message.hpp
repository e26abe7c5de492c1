#pragma once
/// What the daemon publishes of a sweep's pose: the vehicle's pose message (pceslam/pose and
/// rt/pceslam/odometry) and rt/tf's transforms. The frames are ROS REP 105's: the odometry's
/// frame (odom) -> the vehicle (base_link) -> the sensor, by the mount.

#include <array>
#include <cstdint>
#include <string>

#include <Eigen/Core>

#include "pceslam/pipeline/backend.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/odometry.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::daemon {

/// The pose covariance of the vehicle, ROS order (x y z, then rotation about the fixed axes, the
/// odometry's axes), from ICP's normal matrix: sigma^2 H^-1 with sigma the residual's standard
/// deviation (1.25 x the mean absolute residual for a normal distribution, at least 1 cm); a
/// pose not registered is the prediction, as uncertain as it; the first sweep (which defines the
/// map frame) zero. H's rotation is about the sensor: `lever` (the vehicle's position less the
/// sensor's, odometry axes) moves it to the vehicle's origin, where a rotation d_theta moves the
/// vehicle by d_theta x lever.
[[nodiscard]] std::array<double, 36> pose_covariance(const pipeline::SweepResult& r, const Eigen::Vector3d& lever);

/// The vehicle's pose message for sweep `r`: T_odom_vehicle = r.pose * T_sensor_vehicle, its
/// covariance (pose_covariance), its velocity over `interval_s` (the time the sweep's motion
/// spans) in the vehicle frame (ROS's twist convention: the child frame), and the flags the
/// sweep alone decides (not pose_flags::gps, which is the back end's).
[[nodiscard]] transport::PoseSample pose_message(const pipeline::SweepResult& r, const pipeline::Pose& T_sensor_vehicle, double interval_s);

/// The vehicle's fused position on rt/pceslam/fix (NavSatFix): `T_map_vehicle`'s origin on the
/// Earth by the back end's `placement`, with `sigma_m` (the back end's approximate horizontal
/// sigma per axis) as its covariance, the height's sigma twice it as the fixes' (APPROXIMATED).
[[nodiscard]] transport::FixSample fix_sample(std::int64_t stamp_ns, const pipeline::Placement& placement,
                                              const pipeline::Pose& T_map_vehicle, double sigma_m);

/// `T_parent_child` as one rt/tf transform.
[[nodiscard]] transport::TransformSample transform_sample(std::int64_t stamp_ns, const std::string& parent, const std::string& child,
                                                          const pipeline::Pose& T_parent_child);

}  // namespace pceslam::daemon
