// Scan Context: a place seen again from another heading is the same grid turned by whole
// sectors; other places are far; the index finds the revisit among many keyframes.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Geometry>

#include "pceslam/pipeline/place_descriptor.hpp"

namespace pl = pceslam::pipeline;

namespace {

/// A street corner of `seed`: flat ground, and 12 buildings (walls of random size, height and
/// place within 60 m), sampled as a 16-beam sensor 2 m up would see them roughly (points every
/// 0.3 m on the walls, the ground in rings).
std::vector<Eigen::Vector3f> place(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Vector3f> out;
  for (double r = 3.0; r < 40.0; r *= 1.25) {
    for (double a = 0.0; a < 2 * M_PI; a += 0.01) out.emplace_back(static_cast<float>(r * std::cos(a)), static_cast<float>(r * std::sin(a)), -2.0F);
  }
  for (int b = 0; b < 12; ++b) {
    const double range = 8.0 + 50.0 * u(rng), azimuth = 2 * M_PI * u(rng), length = 5.0 + 20.0 * u(rng), height = 3.0 + 15.0 * u(rng);
    const double along = azimuth + M_PI / 2 + 0.5 * (u(rng) - 0.5);
    const Eigen::Vector2d c(range * std::cos(azimuth), range * std::sin(azimuth)), d(std::cos(along), std::sin(along));
    for (double s = -length / 2; s <= length / 2; s += 0.3) {
      for (double z = 0.0; z <= height; z += 0.3) {
        const Eigen::Vector2d p = c + s * d;
        out.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(z - 2.0));
      }
    }
  }
  return out;
}

/// The points as seen by a sensor at (x, y), turned by `yaw_rad` (the place's frame: z up).
std::vector<Eigen::Vector3f> seen_from(const std::vector<Eigen::Vector3f>& world, double x, double y, double yaw_rad) {
  Eigen::Isometry3f T_world_sensor = Eigen::Isometry3f::Identity();
  T_world_sensor.linear() = Eigen::AngleAxisf(static_cast<float>(yaw_rad), Eigen::Vector3f::UnitZ()).toRotationMatrix();
  T_world_sensor.translation() = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), 0.0F);
  const Eigen::Isometry3f T_sensor_world = T_world_sensor.inverse();
  std::vector<Eigen::Vector3f> out;
  out.reserve(world.size());
  for (const auto& p : world) out.push_back(T_sensor_world * p);
  return out;
}

}  // namespace

TEST_CASE("scan context: the same place from another heading matches at the turn between them", "[place]") {
  const pl::ScanContextConfig cfg;
  const auto world = place(3);
  const pl::ScanContext a(seen_from(world, 0, 0, 0), cfg);
  REQUIRE(a.grid().rows() == 20);
  REQUIRE(a.grid().cols() == 60);
  // Ground at 0 (the sensor 2 m up), the walls up to their height.
  CHECK(a.grid().maxCoeff() > 3.0F);
  CHECK(a.ring_key().maxCoeff() <= a.grid().maxCoeff());
  // Turned by 36 degrees (six sectors) and a little: the same grid, six sectors on.
  float turned_key = 0.0F;  // the farthest ring key of the turned views from a's
  for (const double yaw_deg : {36.0, 37.5, -90.0, 150.0}) {
    const pl::ScanContext b(seen_from(world, 0, 0, yaw_deg * M_PI / 180.0), cfg);
    const pl::ScanContextMatch m = pl::compare(a, b);
    INFO("yaw " << yaw_deg << ": distance " << m.distance << ", shift " << m.shift << ", yaw found " << pl::match_yaw_rad(m, 60) * 180.0 / M_PI);
    CHECK(m.distance < 0.1);
    CHECK(pl::match_yaw_rad(m, 60) * 180.0 / M_PI == Approx(yaw_deg).margin(4.0));
    turned_key = std::max(turned_key, (a.ring_key() - b.ring_key()).norm());
  }
  // A metre aside and turned: close, though not the same grid.
  const pl::ScanContext near(seen_from(world, 1.0, 0.5, 0.5), cfg);
  const pl::ScanContextMatch mn = pl::compare(a, near);
  INFO("a metre aside: distance " << mn.distance);
  CHECK(mn.distance < 0.25);
  CHECK(pl::match_yaw_rad(mn, 60) == Approx(0.5).margin(0.1));
  // Another place: far, and its ring key farther than any turn's (which only re-bins the walls).
  for (unsigned other = 10; other < 15; ++other) {
    const pl::ScanContext o(place(other), cfg);
    const pl::ScanContextMatch mo = pl::compare(a, o);
    INFO("place " << other << ": distance " << mo.distance << ", ring key " << (a.ring_key() - o.ring_key()).norm() << " against the turns' "
                  << turned_key);
    CHECK(mo.distance > 2.0 * mn.distance);
    CHECK((a.ring_key() - o.ring_key()).norm() > 2.0F * turned_key);
  }
  // Nothing to compare: no match.
  const pl::ScanContext empty(std::vector<Eigen::Vector3f>{}, cfg);
  CHECK(pl::compare(a, empty).distance == 1.0);
}

TEST_CASE("scan context: the index finds the place seen again among many, and not among the last driven past", "[place]") {
  const pl::ScanContextConfig cfg;
  pl::PlaceIndex index(25);
  for (unsigned i = 0; i < 210; ++i) index.add(1000 + i, pl::ScanContext(place(100 + i), cfg));
  REQUIRE(index.size() == 210);
  // Keyframe 123's place from the other way round and half a metre aside.
  const pl::ScanContext again(seen_from(place(100 + 123), 0.5, 0.0, M_PI), cfg);
  const auto found = index.query(again, 30, 10, 0.3);
  REQUIRE(found);
  CHECK(found->id == 1000 + 123);
  CHECK(std::abs(pl::match_yaw_rad(found->match, 60)) == Approx(M_PI).margin(0.1));
  // The last 100 keyframes (110-209: 123 among them) are left out: nothing close enough.
  const auto excluded = index.query(again, 100, 10, 0.3);
  CHECK(!excluded);
  // Found as well among those added since the tree was last built (at 200: 200-209 are not in it).
  const auto recent = index.query(pl::ScanContext(seen_from(place(100 + 205), 0, 0, 1.0), cfg), 0, 10, 0.3);
  REQUIRE(recent);
  CHECK(recent->id == 1000 + 205);
  // An unseen place: no candidate under the threshold.
  CHECK(!index.query(pl::ScanContext(place(7777), cfg), 0, 10, 0.3));
  // The 130 oldest let go (a memory budget): 123 is no candidate any more, 205 still is, from
  // the tree built again over the 80 left.
  index.forget_oldest(130);
  CHECK(index.size() == 80);
  CHECK(!index.query(again, 0, 10, 0.3));
  const auto kept = index.query(pl::ScanContext(seen_from(place(100 + 205), 0, 0, 1.0), cfg), 0, 10, 0.3);
  REQUIRE(kept);
  CHECK(kept->id == 1000 + 205);
  index.forget_oldest(1000);
  CHECK(index.size() == 0);
  CHECK(!index.query(again, 0, 10, 0.3));
}
