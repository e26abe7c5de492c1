// Placing a map on the Earth: the conversions, and the fit of GPS fixes to a trajectory.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "pceslam/pipeline/geo.hpp"

namespace pl = pceslam::pipeline;
using Eigen::Vector3d;

namespace {

constexpr double kDeg = M_PI / 180.0;

pl::GeoFrame munich() {
  pl::GeoFrame g;
  g.lat_deg = 48.137154;
  g.lon_deg = 11.576124;
  g.alt_m = 520.0;
  g.heading_deg = 37.0;
  return g;
}

/// A drive in the map frame at 10 m/s: 200 m along x, a quarter circle of 50 m radius, 150 m
/// along y. Position and direction of travel at time t (s).
void drive(double t, Vector3d& p, double& travel) {
  const double s = 10.0 * t;
  if (s < 200.0) {
    p = {s, 0.0, 0.1 * s / 200.0};
    travel = 0.0;
  } else if (s < 200.0 + 25.0 * M_PI) {
    const double a = (s - 200.0) / 50.0;
    p = {200.0 + 50.0 * std::sin(a), 50.0 - 50.0 * std::cos(a), 0.1};
    travel = a;
  } else {
    p = {250.0, 50.0 + (s - 200.0 - 25.0 * M_PI), 0.1};
    travel = M_PI / 2;
  }
}

}  // namespace

TEST_CASE("geo: map frame to WGS-84 and back", "[geo]") {
  const pl::GeoFrame g = munich();
  const pl::Geodetic o = pl::to_geodetic(g, Vector3d::Zero());
  CHECK(o.lat_deg == Approx(g.lat_deg).margin(1e-12));
  CHECK(o.lon_deg == Approx(g.lon_deg).margin(1e-12));
  CHECK(o.alt_m == Approx(g.alt_m).margin(1e-6));
  // The map's x axis is 37 degrees north of east: 1 km along it is 602 m east and 799 m north.
  const pl::Geodetic a = pl::to_geodetic(g, Vector3d(1000.0, 0.0, 0.0));
  const double north_m = (a.lat_deg - g.lat_deg) * kDeg * 6'366'000.0;
  CHECK(north_m == Approx(1000.0 * std::sin(37.0 * kDeg)).margin(3.0));
  for (const Vector3d& p : {Vector3d(1000.0, -2000.0, 5.0), Vector3d(-30.0, 40.0, -2.0), Vector3d(5e4, 5e4, 100.0)}) {
    CHECK((pl::to_map(g, pl::to_geodetic(g, p)) - p).norm() < 1e-6);
  }
}

TEST_CASE("geo: the fit finds where the map is from noisy fixes along the drive", "[geo]") {
  const pl::GeoFrame truth = munich();
  const double mount_deg = 5.0;  // the sensor's x axis 5 degrees left of the direction of travel
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 1.5), up_noise(0.0, 3.0);
  pl::GeoFit fit;
  const std::int64_t t0 = 1'780'000'000'000'000'000;
  std::size_t fixes = 0;
  for (int k = 0; k <= 450; ++k) {  // 45 s of sweeps at 10 Hz
    const double t = 0.1 * k;
    Vector3d p;
    double travel = 0;
    drive(t, p, travel);
    pl::Pose T = pl::Pose::Identity();
    T.translation() = p;
    T.linear() = Eigen::AngleAxisd(travel + mount_deg * kDeg, Vector3d::UnitZ()).toRotationMatrix();
    // The fix for t - 0.05 s arrives with this sweep, before its pose (as position packets do).
    if (k % 10 == 5) {
      Vector3d q;
      double tr = 0;
      drive(t - 0.05, q, tr);
      const double course_deg = 90.0 - (tr / kDeg + truth.heading_deg);  // clockwise from north
      pl::Geodetic f = pl::to_geodetic(truth, q + Vector3d(noise(rng), noise(rng), up_noise(rng)));
      if (k == 205) f = pl::to_geodetic(truth, q + Vector3d(40.0, -25.0, 0.0));  // one bad fix (multipath)
      // Repeated as the sensor's position packets repeat it: counted once.
      for (int again = 0; again < 3; ++again) fit.add_fix(t0 + static_cast<std::int64_t>((t - 0.05) * 1e9), f, true, 10.0, course_deg);
      ++fixes;
    }
    fit.add_pose(t0 + static_cast<std::int64_t>(t * 1e9), T);
  }
  CHECK(fixes == 45);
  CHECK(fit.pairs() == 45);
  CHECK(fit.span_m() > 300.0);
  CHECK_FALSE(fit.solve(50, 50.0));   // not that many fixes
  CHECK_FALSE(fit.solve(20, 1000.0)); // nor that long a baseline
  CHECK_FALSE(fit.solve(20, 50.0, 5.0, 1.0));  // nor a residual that small
  const auto g = fit.solve();
  REQUIRE(g);
  // The solved origin, seen in the true map frame, is where the map's origin is.
  const Vector3d origin_in_truth = pl::to_map(truth, {g->lat_deg, g->lon_deg, g->alt_m});
  INFO("origin off by " << origin_in_truth.transpose() << ", heading " << g->heading_deg << ", sigma " << g->sigma_m);
  CHECK(origin_in_truth.head<2>().norm() < 0.8);
  CHECK(std::abs(origin_in_truth.z()) < 1.5);
  CHECK(std::abs(g->heading_deg - truth.heading_deg) < 0.3);
  CHECK(g->sigma_m == Approx(1.5 * std::sqrt(2.0)).epsilon(0.35));  // the bad fix is left out
  REQUIRE(g->course_to_sensor_yaw_deg);
  CHECK(*g->course_to_sensor_yaw_deg == Approx(mount_deg).margin(0.5));
}

TEST_CASE("geo: fixes outside the trajectory, across a gap, or not numbers are not paired", "[geo]") {
  pl::GeoFit fit;
  const pl::Geodetic here{48.0, 11.0, 500.0};
  const std::int64_t s = 1'000'000'000;
  fit.add_fix(0, here, true);                 // before the first pose: never paired
  fit.add_pose(1 * s, pl::Pose::Identity());
  fit.add_fix(s + s / 2, here, true);         // between poses 1 and 2 s
  fit.add_fix(s + s / 3, {NAN, 11.0, 0.0}, true);
  fit.add_fix(s + s / 4, {91.0, 11.0, 0.0}, true);
  CHECK(fit.pairs() == 0);                    // waits for the pose after it
  fit.add_pose(2 * s, pl::Pose::Identity());
  CHECK(fit.pairs() == 1);
  fit.add_fix(3 * s, here, true);             // across a 3 s gap between poses
  fit.add_pose(5 * s, pl::Pose::Identity());
  CHECK(fit.pairs() == 1);
  fit.add_pose(4 * s, pl::Pose::Identity());  // out of order: ignored
  CHECK(fit.pairs() == 1);
  CHECK_FALSE(fit.solve(1, 0.0));             // fewer than 3 pairs never solve
}
