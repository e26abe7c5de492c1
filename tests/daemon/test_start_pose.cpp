// Where the odometry starts in a stored map: the configured pose, a GPS fix's place carried along
// its course, and which fix of the first seconds is taken (hand-computed values).
#include <catch2/catch.hpp>

#include <cmath>

#include "pceslam/daemon/start_pose.hpp"

namespace pl = pceslam::pipeline;
namespace drv = pceslam::drivers;
using pceslam::daemon::MapConfig;
using pceslam::daemon::start_pose;
using pceslam::daemon::StartFixes;

namespace {

double yaw_deg(const pl::Pose& p) { return std::atan2(p.linear()(1, 0), p.linear()(0, 0)) * 180.0 / M_PI; }

/// A map placed at 48.1 N, 11.5 E, its x axis 30 degrees north of east.
pl::GeoFrame origin() { return pl::GeoFrame{48.1, 11.5, 500.0, 30.0, 0.5, std::nullopt}; }

/// A fix at map point (x, y), UTC `utc_ns`, stamped by the sensor at `stamp_ns`.
drv::GpsFix fix_at(double x, double y, std::int64_t stamp_ns, std::int64_t utc_ns) {
  const pl::Geodetic g = pl::to_geodetic(origin(), Eigen::Vector3d(x, y, 0.0));
  drv::GpsFix f;
  f.stamp_ns = stamp_ns;
  f.utc_ns = utc_ns;
  f.latitude_deg = g.lat_deg;
  f.longitude_deg = g.lon_deg;
  f.altitude_m = g.alt_m;
  return f;
}

/// Sensor times from an epoch-like base, as the driver gives them.
constexpr std::int64_t t0 = 1'780'000'000'000'000'000;

/// A sweep from `start_ns` to `end_ns` after t0.
drv::Sweep sweep(std::int64_t start_ns, std::int64_t end_ns) {
  drv::Sweep s;
  s.start_ns = t0 + start_ns;
  s.end_ns = t0 + end_ns;
  return s;
}

}  // namespace

TEST_CASE("the configured start pose, with and without its search", "[daemon][start]") {
  MapConfig m;
  m.initial_x_m = 3.0;
  m.initial_y_m = -4.0;
  m.initial_z_m = 1.5;
  m.initial_yaw_deg = 90.0;
  auto s = start_pose(m, origin(), std::nullopt, 0);
  CHECK(s.pose.translation().isApprox(Eigen::Vector3d(3.0, -4.0, 1.5)));
  CHECK(yaw_deg(s.pose) == Approx(90.0));
  CHECK(s.yaw_deg == 90.0);
  CHECK_FALSE(s.search.has_value());
  CHECK(s.from == "the configured pose");

  // The heading as given, for the log: 270 stays 270 (the pose's own is -90).
  m.initial_yaw_deg = 270.0;
  CHECK(start_pose(m, std::nullopt, std::nullopt, 0).yaw_deg == 270.0);
  m.initial_search_radius_m = 5.0;
  s = start_pose(m, std::nullopt, std::nullopt, 0);
  REQUIRE(s.search.has_value());
  CHECK(s.search->radius_m == 5.0);
  CHECK(s.search->yaw_range_deg == 0.0);
  CHECK_FALSE(s.search->height_from_ground);

  // A fix without a placed map is no start.
  s = start_pose(m, std::nullopt, fix_at(10.0, 20.0, 0, 0), 0);
  CHECK(s.pose.translation().isApprox(Eigen::Vector3d(3.0, -4.0, 1.5)));
}

TEST_CASE("a GPS fix starts at its place in the map, searched over 3 sigma of two fix errors", "[daemon][start]") {
  MapConfig m;
  m.initial_z_m = 2.0;
  m.initial_yaw_deg = 45.0;
  m.gps_sigma_m = 1.5;
  const auto s = start_pose(m, origin(), fix_at(10.0, 20.0, 0, 0), 0);
  CHECK(s.pose.translation().x() == Approx(10.0).margin(1e-6));
  CHECK(s.pose.translation().y() == Approx(20.0).margin(1e-6));
  CHECK(s.pose.translation().z() == 2.0);  // the height comes from the ground
  CHECK(yaw_deg(s.pose) == Approx(45.0));  // no course: the configured heading, all searched
  REQUIRE(s.search.has_value());
  CHECK(s.search->radius_m == Approx(3.0 * std::sqrt(2.0) * 1.5));
  CHECK(s.search->height_from_ground);
  CHECK(s.search->yaw_range_deg == 180.0);
  CHECK(s.from == "the GPS fix");
  // A poor receiver's sigma: the search is capped at 15 m.
  m.gps_sigma_m = 10.0;
  CHECK(start_pose(m, origin(), fix_at(10.0, 20.0, 0, 0), 0).search->radius_m == 15.0);
}

TEST_CASE("a fix while moving is carried along its course, which gives the heading once the map knows the mount", "[daemon][start]") {
  MapConfig m;
  drv::GpsFix f = fix_at(10.0, 20.0, 0, 1'000'000'000);
  f.speed_mps = 10.0;
  f.course_deg = 60.0;  // clockwise from north: 30 degrees north of east, the map's x axis
  // 0.5 s between the fix's UTC and the sweep's end: 5 m along x.
  auto s = start_pose(m, origin(), f, 1'500'000'000);
  CHECK(s.pose.translation().x() == Approx(15.0).margin(1e-6));
  CHECK(s.pose.translation().y() == Approx(20.0).margin(1e-6));
  CHECK(s.search->yaw_range_deg == 180.0);
  CHECK(s.from == "the GPS fix");
  // At most 2 s ahead.
  s = start_pose(m, origin(), f, 6'000'000'000);
  CHECK(s.pose.translation().x() == Approx(30.0).margin(1e-6));
  // The sensor 10 degrees left of the course: heading 10 degrees in the map, 30 searched.
  pl::GeoFrame o = origin();
  o.course_to_sensor_yaw_deg = 10.0;
  s = start_pose(m, o, f, 1'500'000'000);
  CHECK(yaw_deg(s.pose) == Approx(10.0));
  CHECK(s.search->yaw_range_deg == 30.0);
  CHECK(s.from == "the GPS fix and course");
  // Too slow for the course to be the direction of travel: not carried, no heading.
  f.speed_mps = 2.0;
  s = start_pose(m, o, f, 1'500'000'000);
  CHECK(s.pose.translation().x() == Approx(10.0).margin(1e-6));
  CHECK(s.from == "the GPS fix");
}

TEST_CASE("the start waits for a fix while moving, then takes any fix, then none", "[daemon][start]") {
  constexpr std::int64_t s_ = 1'000'000'000;
  StartFixes fixes(3.0);
  std::optional<drv::GpsFix> f;
  // No fix yet, 1 s into the wait.
  CHECK_FALSE(fixes.ready(sweep(0, s_ / 10), f));
  CHECK_FALSE(fixes.ready(sweep(s_, s_ + s_ / 10), f));
  // A fix standing still: not yet (a moving one gives the heading too).
  fixes.add(fix_at(1.0, 2.0, t0 + s_, t0 + s_));
  CHECK_FALSE(fixes.ready(sweep(s_ + s_ / 10, s_ + s_ / 5), f));
  CHECK_FALSE(f.has_value());
  // A fix newer than the sweep is not the sweep's; one moving at its time is taken.
  drv::GpsFix moving = fix_at(3.0, 4.0, t0 + 2 * s_, t0 + 2 * s_);
  moving.speed_mps = 5.0;
  moving.course_deg = 0.0;
  fixes.add(moving);
  CHECK_FALSE(fixes.ready(sweep(s_ + s_ / 2, s_ + 6 * s_ / 10), f));
  CHECK(fixes.ready(sweep(2 * s_, 2 * s_ + s_ / 10), f));
  REQUIRE(f.has_value());
  CHECK(f->stamp_ns == t0 + 2 * s_);
}

TEST_CASE("after map.gps_wait_s any fix of the last 2 s starts, and without one the configured pose", "[daemon][start]") {
  constexpr std::int64_t s_ = 1'000'000'000;
  StartFixes fixes(3.0);
  std::optional<drv::GpsFix> f;
  CHECK_FALSE(fixes.ready(sweep(0, s_ / 10), f));
  fixes.add(fix_at(1.0, 2.0, t0 + 2 * s_, t0 + 2 * s_));
  CHECK_FALSE(fixes.ready(sweep(2 * s_, 2 * s_ + s_ / 10), f));
  CHECK(fixes.ready(sweep(3 * s_, 3 * s_ + s_ / 10), f));  // waited 3.1 s: the still fix
  REQUIRE(f.has_value());
  CHECK(f->stamp_ns == t0 + 2 * s_);
  // A fix over 2 s older than the sweep is not taken: the start goes on without one.
  StartFixes old(3.0);
  std::optional<drv::GpsFix> none;
  old.add(fix_at(1.0, 2.0, t0 + 0, t0 + 0));
  CHECK_FALSE(old.ready(sweep(0, s_ / 10), none));
  CHECK(old.ready(sweep(4 * s_, 4 * s_ + s_ / 10), none));
  CHECK_FALSE(none.has_value());
}
