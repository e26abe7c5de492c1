// The vehicle's pose message: the sensor's pose through the mount, its velocity in the vehicle
// frame, and its covariance moved to the vehicle's origin (hand-computed values).
#include <catch2/catch.hpp>

#include <cmath>

#include <Eigen/Geometry>

#include "pceslam/daemon/pose_message.hpp"

namespace pl = pceslam::pipeline;
namespace tr = pceslam::transport;
using pceslam::daemon::pose_covariance;
using pceslam::daemon::pose_message;
using pceslam::daemon::transform_sample;

namespace {

/// The sensor 1.5 m ahead of the vehicle's origin and 2 m above it, not turned: T_sensor_vehicle.
pl::Pose sensor_from_vehicle() {
  pl::Pose T_vehicle_sensor = pl::Pose::Identity();
  T_vehicle_sensor.translation() = Eigen::Vector3d(1.5, 0.0, 2.0);
  return T_vehicle_sensor.inverse();
}

/// A dead-reckoned sweep: the prediction's 2 m (and 2 m / 20 m = 0.1 rad) its covariance.
pl::SweepResult dead_reckoned() {
  pl::SweepResult r;
  r.index = 7;
  r.stamp_ns = 1'780'000'000'100'000'000;
  r.registered = false;
  r.track = pl::Track::lost;
  r.prediction_sigma_m = 2.0;
  r.pose.translation() = Eigen::Vector3d(10.0, 5.0, 2.0);
  // 1 m forward and 0.1 rad to the left about the sensor over the sweep.
  r.motion.linear() = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  r.motion.translation() = Eigen::Vector3d(1.0, 0.0, 0.0);
  return r;
}

double at(const std::array<double, 36>& c, int i, int j) { return c[static_cast<std::size_t>(i * 6 + j)]; }

}  // namespace

TEST_CASE("the pose message carries the vehicle: position, velocity and flags through the mount", "[daemon][pose]") {
  const pl::SweepResult r = dead_reckoned();
  const tr::PoseSample p = pose_message(r, sensor_from_vehicle(), 0.1);
  CHECK(p.sweep == 7);
  CHECK(p.stamp_ns == r.stamp_ns);
  // The vehicle 1.5 m behind and 2 m below the sensor.
  CHECK(p.position[0] == Approx(8.5));
  CHECK(p.position[1] == Approx(5.0));
  CHECK(p.position[2] == Approx(0.0).margin(1e-12));
  CHECK(p.orientation[3] == Approx(1.0));
  // Turning 0.1 rad about the sensor swings the vehicle behind it to the right: its origin moves
  // by (1 + 1.5 (1 - cos 0.1), -1.5 sin 0.1, 0) in its own frame, over 0.1 s.
  CHECK(p.linear_velocity[0] == Approx(10.0 * (1.0 + 1.5 * (1.0 - std::cos(0.1)))));
  CHECK(p.linear_velocity[1] == Approx(-15.0 * std::sin(0.1)));
  CHECK(p.linear_velocity[2] == Approx(0.0).margin(1e-12));
  CHECK(p.angular_velocity[2] == Approx(1.0));
  CHECK((p.flags & tr::pose_flags::lost) != 0);
  CHECK((p.flags & tr::pose_flags::converged) == 0);
  CHECK((p.flags & tr::pose_flags::gps) == 0);  // the back end's, not the sweep's
  // With the sensor at the vehicle's origin, the message is the sensor's own pose.
  const tr::PoseSample same = pose_message(r, pl::Pose::Identity(), 0.1);
  CHECK(same.position[0] == Approx(10.0));
  CHECK(same.linear_velocity[0] == Approx(10.0));
  CHECK(same.linear_velocity[1] == Approx(0.0).margin(1e-12));
}

TEST_CASE("the pose covariance is moved from the sensor to the vehicle's origin", "[daemon][pose]") {
  const pl::SweepResult r = dead_reckoned();
  // At the sensor: 4 m^2 per axis, 0.01 rad^2 per angle, nothing correlated.
  const auto s = pose_covariance(r, Eigen::Vector3d::Zero());
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) CHECK(at(s, i, j) == Approx(i != j ? 0.0 : i < 3 ? 4.0 : 0.01).margin(1e-12));
  }
  // The vehicle 1.5 m behind and 2 m below: d_theta x (-1.5, 0, -2) adds 0.01 x (4, 2.25 + 4, 2.25).
  const auto v = pose_covariance(r, Eigen::Vector3d(-1.5, 0.0, -2.0));
  CHECK(at(v, 0, 0) == Approx(4.04));
  CHECK(at(v, 1, 1) == Approx(4.0625));
  CHECK(at(v, 2, 2) == Approx(4.0225));
  CHECK(at(v, 4, 4) == Approx(0.01));  // the rotation's own is the same
  // x follows pitch by -2 m, y roll by +2 m and yaw by -1.5 m, z pitch by +1.5 m.
  CHECK(at(v, 0, 4) == Approx(-0.02));
  CHECK(at(v, 1, 3) == Approx(0.02));
  CHECK(at(v, 1, 5) == Approx(-0.015));
  CHECK(at(v, 2, 4) == Approx(0.015));
  CHECK(at(v, 4, 0) == Approx(at(v, 0, 4)));
  // The first sweep defines the frame: no uncertainty.
  pl::SweepResult first;
  first.track = pl::Track::starting;
  const auto z = pose_covariance(first, Eigen::Vector3d(-1.5, 0.0, -2.0));
  for (double e : z) CHECK(e == 0.0);
}

TEST_CASE("a transform for rt/tf: parent, child, translation and quaternion x y z w", "[daemon][pose]") {
  pl::Pose T = pl::Pose::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(1, 2, 3);
  const tr::TransformSample t = transform_sample(42, "map", "odom", T);
  CHECK(t.stamp_ns == 42);
  CHECK(t.frame_id == "map");
  CHECK(t.child_frame_id == "odom");
  CHECK(t.translation == std::array<double, 3>{1, 2, 3});
  CHECK(t.rotation[2] == Approx(std::sqrt(0.5)));
  CHECK(t.rotation[3] == Approx(std::sqrt(0.5)));
  CHECK(t.rotation[0] == Approx(0.0).margin(1e-12));
}

TEST_CASE("the fused fix: the vehicle's position on the Earth by the back end's placement, its sigma as covariance", "[daemon][pose]") {
  pl::Placement placement;
  placement.origin = {48.1, 11.5, 500.0};
  // The map's x axis to the north: map (x, y) is ENU (-y, x), 2 m up.
  placement.T_enu_map.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  placement.T_enu_map.translation() = Eigen::Vector3d(0.0, 0.0, 2.0);
  pl::Pose T_map_vehicle = pl::Pose::Identity();
  T_map_vehicle.translation() = Eigen::Vector3d(100.0, 50.0, 1.0);
  const tr::FixSample f = pceslam::daemon::fix_sample(123, placement, T_map_vehicle, 0.5);
  CHECK(f.stamp_ns == 123);
  // Back in the ENU frame at the origin: 50 m west, 100 m north, 3 m up.
  const Eigen::Vector3d enu =
      pl::to_map(pl::GeoFrame{48.1, 11.5, 500.0, 0.0, 0.0, std::nullopt}, {f.latitude_deg, f.longitude_deg, f.altitude_m});
  CHECK(enu.x() == Approx(-50.0).margin(1e-6));
  CHECK(enu.y() == Approx(100.0).margin(1e-6));
  CHECK(enu.z() == Approx(3.0).margin(1e-6));
  CHECK(f.covariance[0] == Approx(0.25));
  CHECK(f.covariance[4] == Approx(0.25));
  CHECK(f.covariance[8] == Approx(1.0));
  CHECK(f.covariance[1] == 0.0);
  CHECK(f.covariance_type == 1);
  CHECK(f.status == 0);
}
