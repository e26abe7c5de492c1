#include "pceslam/daemon/pose_message.hpp"

#include <algorithm>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

namespace pceslam::daemon {

namespace tr = pceslam::transport;

std::array<double, 36> pose_covariance(const pipeline::SweepResult& r, const Eigen::Vector3d& lever) {
  std::array<double, 36> out{};
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
  if (r.registered && r.icp.correspondences > 0) {
    const auto& icp = r.icp;
    const double sigma = std::max(0.01, 1.25 * icp.mean_error);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(icp.information);
    Eigen::Matrix<double, 6, 1> inv = Eigen::Matrix<double, 6, 1>::Zero();
    for (int i = 0; i < 6; ++i) inv(i) = es.eigenvalues()(i) > 1e-9 ? 1.0 / es.eigenvalues()(i) : 1e6;
    const Eigen::Matrix<double, 6, 6> c = sigma * sigma * es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose();
    // Reorder: ours (r, t) -> ROS (t, r).
    for (int i = 0; i < 6; ++i) {
      for (int j = 0; j < 6; ++j) cov((i + 3) % 6, (j + 3) % 6) = c(i, j);
    }
  } else if (r.track != pipeline::Track::starting) {
    // Dead reckoning: the prediction's uncertainty (its rotation part as the displacement at 20 m).
    const double s = std::max(0.01, r.prediction_sigma_m);
    const double a = s / 20.0;
    cov.diagonal() << s * s, s * s, s * s, a * a, a * a, a * a;
  }
  // d_t_vehicle = d_t_sensor + d_theta x lever = d_t_sensor - [lever]x d_theta.
  Eigen::Matrix<double, 6, 6> J = Eigen::Matrix<double, 6, 6>::Identity();
  J.block<3, 3>(0, 3) << 0, lever.z(), -lever.y(), -lever.z(), 0, lever.x(), lever.y(), -lever.x(), 0;
  cov = J * cov * J.transpose();
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) out[static_cast<std::size_t>(i * 6 + j)] = cov(i, j);
  }
  return out;
}

tr::PoseSample pose_message(const pipeline::SweepResult& r, const pipeline::Pose& T_sensor_vehicle, double interval_s) {
  tr::PoseSample p;
  p.stamp_ns = r.stamp_ns;
  p.sweep = r.index;
  const pipeline::Pose T_odom_vehicle = r.pose * T_sensor_vehicle;
  const Eigen::Vector3d t = T_odom_vehicle.translation();
  const Eigen::Quaterniond q(T_odom_vehicle.linear());
  p.position = {t.x(), t.y(), t.z()};
  p.orientation = {q.x(), q.y(), q.z(), q.w()};
  p.covariance = pose_covariance(r, t - r.pose.translation());
  const double dt = std::max(1e-3, interval_s);
  // The vehicle's motion over the sweep, in its own frame at the sweep's start.
  const pipeline::Pose motion = T_sensor_vehicle.inverse() * r.motion * T_sensor_vehicle;
  const Eigen::Vector3d v = motion.translation() / dt;
  const Eigen::AngleAxisd aa(motion.linear());
  const Eigen::Vector3d w = aa.axis() * aa.angle() / dt;
  p.linear_velocity = {v.x(), v.y(), v.z()};
  p.angular_velocity = {w.x(), w.y(), w.z()};
  p.flags = (r.converged() ? tr::pose_flags::converged : 0U) | (r.registered && r.icp.degenerate > 0 ? tr::pose_flags::degenerate : 0U) |
            (r.track == pipeline::Track::lost ? tr::pose_flags::lost : 0U) |
            (r.track == pipeline::Track::relocalised ? tr::pose_flags::relocalised : 0U) |
            (r.track == pipeline::Track::restarted ? tr::pose_flags::restarted : 0U) | (r.still ? tr::pose_flags::still : 0U);
  return p;
}

tr::TransformSample transform_sample(std::int64_t stamp_ns, const std::string& parent, const std::string& child, const pipeline::Pose& T_parent_child) {
  tr::TransformSample out;
  out.stamp_ns = stamp_ns;
  out.frame_id = parent;
  out.child_frame_id = child;
  const Eigen::Quaterniond q(T_parent_child.linear());
  out.translation = {T_parent_child.translation().x(), T_parent_child.translation().y(), T_parent_child.translation().z()};
  out.rotation = {q.x(), q.y(), q.z(), q.w()};
  return out;
}

tr::FixSample fix_sample(std::int64_t stamp_ns, const pipeline::Placement& placement, const pipeline::Pose& T_map_vehicle, double sigma_m) {
  const Eigen::Vector3d enu = placement.T_enu_map * T_map_vehicle.translation();
  const pipeline::Geodetic at =
      pipeline::to_geodetic(pipeline::GeoFrame{placement.origin.lat_deg, placement.origin.lon_deg, placement.origin.alt_m, 0.0, 0.0, std::nullopt}, enu);
  tr::FixSample f;
  f.stamp_ns = stamp_ns;
  f.latitude_deg = at.lat_deg;
  f.longitude_deg = at.lon_deg;
  f.altitude_m = at.alt_m;
  const double s2 = sigma_m * sigma_m;
  f.covariance = {s2, 0, 0, 0, s2, 0, 0, 0, 4 * s2};
  f.covariance_type = 1;
  f.status = 0;  // FIX: the map is on the Earth (through the odometry during an outage)
  f.service = 1;
  return f;
}

}  // namespace pceslam::daemon
