// The simulator's parts with known answers: configuration, paths and speed profiles, terrain,
// ray casting and closest points, randomness.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <stdexcept>
#include <string>

#include "config_errors.hpp"
#include "pceslam/sim/config.hpp"
#include "pceslam/sim/path.hpp"
#include "pceslam/sim/random.hpp"
#include "pceslam/sim/scenario.hpp"
#include "pceslam/sim/terrain.hpp"
#include "pceslam/sim/world.hpp"
#include "support/support.hpp"

namespace sim = pceslam::sim;
using pceslam::test::load_error;
using pceslam::test::set_error;
using Eigen::Vector2d;
using Eigen::Vector3d;

TEST_CASE("every scenario's defaults are valid and round-trip through YAML", "[sim][config]") {
  const auto dir = pceslam::test::scratch_dir("sim-config");
  for (const auto& name : sim::scenario_names()) {
    auto c = sim::scenario_defaults(name);
    REQUIRE(c);
    CHECK(sim::validate(*c).empty());
    c->seed = 77;
    c->world_seed = 78;
    c->gps.outages = "5-7.5,20-30";
    const auto path = dir / (name + ".yaml");
    std::ofstream(path) << sim::to_yaml(*c);
    const auto back = sim::load_yaml(path);
    CHECK(sim::to_yaml(back) == sim::to_yaml(*c));
  }
  CHECK_FALSE(sim::scenario_defaults("moon"));
}

TEST_CASE("parameters are checked by type, range and choice", "[sim][config]") {
  sim::SimConfig c;
  CHECK(set_error(c, "sensor.rpm", "900").empty());
  CHECK(c.sensor.rpm == 900.0);
  CHECK(set_error(c, "sensor.rpm", "1300").find("1300 is out of range") != std::string::npos);
  CHECK(set_error(c, "sensor.rpm", "fast").find("not a number") != std::string::npos);
  CHECK(set_error(c, "sensor.rpms", "600").find("unknown key 'sensor.rpms'") != std::string::npos);
  CHECK(set_error(c, "sensor.return_mode", "first").find("strongest|last|dual") != std::string::npos);
  CHECK(set_error(c, "gps.enabled", "maybe").find("boolean") != std::string::npos);
  CHECK(set_error(c, "world.traffic", "2.5").find("not a whole number") != std::string::npos);
  CHECK(c.sensor.rpm == 900.0);  // failed sets change nothing
  c.gps.rate_hz = 3;
  CHECK_FALSE(sim::validate(c).empty());
  c.gps.rate_hz = 1;
  c.start_time = "2026-02-30T00:00:00Z";
  CHECK_FALSE(sim::validate(c).empty());
}

namespace {

/// The problems validate() finds, one per line, to search.
std::string problems(const sim::SimConfig& c) {
  std::string out;
  for (const auto& e : sim::validate(c)) out += e + "\n";
  return out;
}

}  // namespace

TEST_CASE("start times are limited to what NMEA's two-digit years can say", "[sim][config]") {
  sim::SimConfig c;
  for (const char* ok : {"1980-01-01T00:00:00Z", "2079-12-31T23:00:00Z"}) {
    c.start_time = ok;
    INFO(ok);
    CHECK(sim::validate(c).empty());
  }
  for (const char* bad : {"1979-12-31T23:59:59Z", "2080-01-01T00:00:00Z", "2150-06-01T10:00:00Z"}) {
    c.start_time = bad;
    INFO(bad);
    CHECK(problems(c).find("start_time: '" + std::string(bad) + "': the drive must lie in the years 1980 to 2079") !=
          std::string::npos);
  }
  // A drive that starts in 2079 but runs into 2080.
  c.start_time = "2079-12-31T23:59:00Z";
  c.duration_s = 120;
  CHECK(problems(c).find("1980 to 2079") != std::string::npos);
}

TEST_CASE("route length, corner radius and traffic are checked against each scenario's layout", "[sim][config]") {
  // The shortest route each layout takes, and the next metre down.
  for (const auto& [name, shortest] : {std::pair{"urban-loop", 450.0}, std::pair{"demo", 270.0}, std::pair{"parking", 256.0},
                                       std::pair{"tunnel", 660.0}, std::pair{"repeated-streets", 1360.0}, std::pair{"city", 2070.0},
                                       std::pair{"highway", 1000.0}}) {
    INFO(name);
    auto c = *sim::scenario_defaults(name);
    c.route.length_m = shortest;
    CHECK(sim::validate(c).empty());
    CHECK(sim::scenario_problems(c).empty());
    c.route.length_m = shortest - 1;
    CHECK(problems(c).find("route.length_m: " + std::string(name) + " needs at least") != std::string::npos);
    CHECK_THROWS_AS(sim::build_scenario(c), std::invalid_argument);  // and the builder refuses it too
  }
  auto tunnel = *sim::scenario_defaults("tunnel");
  tunnel.world.tunnel_length_m = 900;  // longer than the 1000 m route allows
  CHECK(problems(tunnel).find("route.length_m: tunnel needs at least 1060 m for a 900 m tunnel") != std::string::npos);
  // Corners: 12 m in the streets (the lane is 5.5 m from the kerb), 10 m in the car park's aisles.
  for (const auto& [name, widest] : {std::pair{"urban-loop", 12.0}, std::pair{"demo", 12.0}, std::pair{"tunnel", 12.0},
                                     std::pair{"repeated-streets", 12.0}, std::pair{"parking", 10.0}, std::pair{"city", 12.0},
                                     std::pair{"highway", 3000.0}}) {
    INFO(name);
    auto c = *sim::scenario_defaults(name);
    c.route.corner_radius_m = widest;
    CHECK(sim::validate(c).empty());
    c.route.corner_radius_m = widest + 0.5;
    CHECK(problems(c).find("route.corner_radius_m: at most") != std::string::npos);
  }
  // Traffic: 15 m between vehicles on one loop.
  auto parking = *sim::scenario_defaults("parking");
  parking.world.traffic = 200;
  CHECK(problems(parking).find("world.traffic: 200 vehicles do not fit") != std::string::npos);
  parking.world.traffic = 18;
  CHECK(sim::validate(parking).empty());
}

TEST_CASE("YAML errors name the file and the line", "[sim][config]") {
  const auto dir = pceslam::test::scratch_dir("sim-config-bad");
  const auto f = dir / "bad.yaml";
  std::ofstream(f) << "scenario: demo\nsensor:\n  rpm: 600\n  colour: red\n";
  auto r = load_error(f);
  CHECK(r.find("bad.yaml:4") != std::string::npos);
  CHECK(r.find("sensor.colour") != std::string::npos);
  std::ofstream(f) << "scenario: demo\nsensor: [1, 2\n";
  r = load_error(f);
  CHECK(r.find("bad.yaml:") != std::string::npos);
  std::ofstream(f) << "scenario: atlantis\n";
  CHECK(load_error(f).find("bad.yaml:1:11: scenario: 'atlantis' is not one of urban-loop|") != std::string::npos);
  CHECK(load_error(dir / "missing.yaml").find("cannot read the file") != std::string::npos);
}

TEST_CASE("UTC times and outage lists parse exactly", "[sim][config]") {
  CHECK(sim::parse_utc("1970-01-01T00:00:00Z") == 0);
  CHECK(sim::parse_utc("2026-06-01T10:00:00Z") == 1'780'308'000'000'000'000LL);
  CHECK(sim::parse_utc("2026-06-01T10:00:00.25Z") == 1'780'308'000'250'000'000LL);
  CHECK_FALSE(sim::parse_utc("2026-06-01 10:00:00"));
  CHECK_FALSE(sim::parse_utc("2026-06-01T10:00:00"));
  const auto iv = sim::parse_intervals("1-2.5,10-20");
  REQUIRE(iv);
  REQUIRE(iv->size() == 2);
  CHECK((*iv)[1].second == 20.0);
  CHECK(sim::parse_intervals("")->empty());
  CHECK_FALSE(sim::parse_intervals("5-3"));
  CHECK_FALSE(sim::parse_intervals("5"));
}

TEST_CASE("a path's arcs make a smooth route of the right length", "[sim][path]") {
  // A 100 m square with 10 m turns: 4 x (100 - 20) + 2 pi 10.
  const sim::Path p({{0, 0}, {100, 0}, {100, 100}, {0, 100}}, true, 10.0);
  CHECK(p.length() == Approx(320.0 + 2 * std::numbers::pi * 10.0).epsilon(1e-9));
  CHECK(p.at(0).position.isApprox(Vector2d(50, 0)));
  CHECK(p.at(p.length()).position.isApprox(Vector2d(50, 0), 1e-9));
  double worst_step = 0, worst_turn = 0;
  for (double s = 0; s < p.length(); s += 0.1) {
    const auto a = p.at(s), b = p.at(s + 0.1);
    worst_step = std::max(worst_step, std::abs((b.position - a.position).norm() - 0.1));
    worst_turn = std::max(worst_turn, std::abs(std::remainder(b.heading - a.heading, 2 * std::numbers::pi)));
  }
  CHECK(worst_step < 1e-4);      // no jumps
  CHECK(worst_turn < 0.1 / 10 + 1e-9);  // heading changes at most ds / r
  // Halfway through the first turn: on the arc around (90, 10).
  const auto mid = p.at(40 + std::numbers::pi * 10 / 4);
  CHECK((mid.position - Vector2d(90, 10)).norm() == Approx(10.0));
  CHECK(mid.curvature == Approx(0.1));
  // Offsetting to the right of a counter-clockwise square moves it outwards.
  const auto lane = sim::Path::offset_right({{0, 0}, {100, 0}, {100, 100}, {0, 100}}, true, 2.0);
  CHECK(lane[0].isApprox(Vector2d(-2, -2)));
  CHECK(lane[2].isApprox(Vector2d(102, 102)));
}

TEST_CASE("the speed profile obeys the limits and the stops", "[sim][path]") {
  const sim::Path p({{0, 0}, {300, 0}, {300, 200}}, false, 15.0);
  sim::DriveLimits lim{12.0, 2.0, 1.5, 2.0};
  const sim::Trajectory t(p, lim, {{150.0, 4.0}});
  REQUIRE(t.duration() > 0);
  CHECK(t.travel(0).second == 0.0);
  CHECK(t.travel(t.duration() + 5).first == Approx(p.length()));
  double prev_s = 0, prev_v = 0, standing = 0;
  const double dt = 0.01;
  for (double tt = dt; tt <= t.duration(); tt += dt) {
    const auto [s, v] = t.travel(tt);
    CHECK(s >= prev_s - 1e-9);
    CHECK(v <= lim.max_speed + 1e-6);
    const double k = std::abs(p.at(s).curvature);
    CHECK(v * v * k <= lim.lateral_accel * 1.02 + 1e-9);
    CHECK((v - prev_v) / dt <= lim.accel * 1.05);
    CHECK((prev_v - v) / dt <= lim.decel * 1.05);
    if (std::abs(s - 150.0) < 0.5 && v == 0.0) standing += dt;
    prev_s = s;
    prev_v = v;
  }
  CHECK(standing == Approx(4.0).margin(0.05));
  // A sensor that stands still.
  const sim::Trajectory still(p, {0.0, 2, 1, 1}, {});
  CHECK(still.duration() == 0.0);
  CHECK(still.state(100).position.isApprox(p.at(0).position));
}

TEST_CASE("terrain gradient matches its heights, and a car on it tilts with the slope", "[sim][terrain]") {
  const sim::Terrain t(5, 1.5, 0.04);
  for (const auto& [x, y] : {std::pair{0.0, 0.0}, std::pair{123.4, -56.7}, std::pair{-300.0, 410.0}}) {
    const double h = 1e-4;
    const Vector2d g = t.gradient(x, y);
    CHECK(g.x() == Approx((t.height(x + h, y) - t.height(x - h, y)) / (2 * h)).margin(1e-6));
    CHECK(g.y() == Approx((t.height(x, y + h) - t.height(x, y - h)) / (2 * h)).margin(1e-6));
    CHECK(std::abs(t.height(x, y)) <= 1.5 + 0.04 + 1e-9);
  }
  // On flat ground the car is level and its origin is `height` above the ground.
  const sim::Terrain flat(5, 0.0, 0.0);
  const sim::Pose level = sim::pose_on_terrain({{3, 4}, 0.5, 0}, flat, 1.9);
  CHECK(level.p.isApprox(Vector3d(3, 4, 1.9)));
  CHECK(level.q.angularDistance(Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Vector3d::UnitZ()))) < 1e-12);
  // Uphill ahead: the nose points up, so the body's x axis has a positive z component.
  const sim::Terrain hills(5, 1.5, 0.0);  // slopes only: the wheels see the local gradient
  const sim::Pose up = sim::pose_on_terrain({{0, 0}, 0.0, 0}, hills, 1.9);
  const double slope_x = hills.gradient(0, 0).x();
  CHECK((up.q * Vector3d::UnitX()).z() == Approx(std::sin(std::atan(slope_x))).margin(2e-3));
  // Rising to the left (heading across the slope): the left side is up, so the body's y axis has
  // a positive z component; the nose stays level. Steep hills make a wrong sign plain.
  const sim::Terrain steep(5, 12.0, 0.0);
  const Vector2d g = steep.gradient(0, 0);
  REQUIRE(g.norm() > 0.05);
  const double across = std::atan2(g.y(), g.x()) - std::numbers::pi / 2;  // up-slope on the left
  for (const double side : {1.0, -1.0}) {
    const double heading = side > 0 ? across : across + std::numbers::pi;  // turned round: up-slope on the right
    const sim::Pose tilted = sim::pose_on_terrain({{0, 0}, heading, 0}, steep, 1.9);
    INFO("slope " << g.norm() << " side " << side);
    CHECK((tilted.q * Vector3d::UnitY()).z() == Approx(side * std::sin(std::atan(g.norm()))).margin(2e-3));
    CHECK((tilted.q * Vector3d::UnitX()).z() == Approx(0.0).margin(2e-3));
  }
}

TEST_CASE("rays hit boxes, movers and the ground where geometry says", "[sim][world]") {
  sim::MeshBuilder mesh;
  mesh.add_box({20, 0}, 0.0, 2.0, 4.0, 0.0, 3.0, sim::Material::facade);  // faces at x = 19 and 21
  const sim::Terrain flat(1, 0.0, 0.0);
  mesh.add_terrain(flat, {-50, -50}, {50, 50}, 2.0, [](double, double) { return sim::Material::asphalt; });
  sim::Mover m;
  m.path = sim::Path({{-30, 10}, {30, 10}, {30, 40}, {-30, 40}}, true, 5.0);  // starts at (0, 10), heading +x
  m.speed = 10.0;
  m.length = 4.0;
  m.width = 2.0;
  m.height = 1.5;
  const sim::World w(std::move(mesh), {m}, flat, {-50, -50}, {50, 50});

  auto h = w.cast({0, 0, 1}, {1, 0, 0}, 100);
  REQUIRE(h);
  CHECK(h->distance == Approx(19.0).epsilon(1e-6));
  CHECK(h->normal.isApprox(Vector3d(-1, 0, 0), 1e-6));
  CHECK(h->material == sim::Material::facade);
  // Down at 45 degrees from 2 m: the ground at 2 sqrt(2).
  h = w.cast({0, 0, 2}, Vector3d(1, 0, -1).normalized(), 100);
  REQUIRE(h);
  CHECK(h->distance == Approx(2 * std::sqrt(2.0)).epsilon(1e-6));
  CHECK(h->material == sim::Material::asphalt);
  CHECK_FALSE(w.cast({0, 0, 1}, {0, 0, 1}, 100));           // sky
  CHECK_FALSE(w.cast({0, 0, 1}, {1, 0, 0}, 10));            // beyond the limit
  // The mover at t = 1 s: centre (10, 10), 4 m long, 2 m wide: its side facing -y at y = 9.
  std::vector<sim::MoverBox> boxes;
  w.movers_at(1.0, {10, 0, 1}, 50, boxes);
  REQUIRE(boxes.size() == 1);
  h = w.cast({10, 0, 1}, {0, 1, 0}, 100, boxes);
  REQUIRE(h);
  CHECK(h->distance == Approx(9.0).epsilon(1e-9));
  CHECK(h->material == sim::Material::car);
  CHECK(h->normal.isApprox(Vector3d(0, -1, 0)));
  w.movers_at(1.0, {-45, -45, 1}, 10, boxes);
  CHECK(boxes.empty());
  // Closest static surface: 1.5 m in front of the box face, 1 m above flat ground.
  CHECK(w.distance_to_surface({17.5, 0, 1.0}) == Approx(1.0).epsilon(1e-6));
  CHECK(w.distance_to_surface({17.5, 0, 2.5}) == Approx(1.5).epsilon(1e-6));
}

TEST_CASE("glass is a mirror: the pane head-on, a ghost at the reflected path's length, or nothing", "[sim][world][glass]") {
  sim::MeshBuilder mesh;
  mesh.add_box({20, 10}, 0.0, 2.0, 40.0, 0.0, 3.0, sim::Material::glass);   // a pane at x = 19, y from -10 to 30
  mesh.add_box({9.5, 32}, 0.0, 1.0, 40.0, 0.0, 3.0, sim::Material::facade); // a wall facing +x at x = 10, y 12 to 52
  const sim::Terrain flat(1, 0.0, 0.0);
  mesh.add_terrain(flat, {-60, -60}, {60, 60}, 2.0, [](double, double) { return sim::Material::asphalt; });
  const sim::World w(std::move(mesh), {}, flat, {-60, -60}, {60, 60});
  double gain = 0;
  Vector3d along;
  // Head-on: the pane itself.
  const Vector3d o(0, 0, 1), ahead(1, 0, 0);
  auto pane = w.cast(o, ahead, 100);
  REQUIRE(pane);
  CHECK(pane->material == sim::Material::glass);
  auto got = w.through_mirror(*pane, o, ahead, 100, {}, gain, along);
  REQUIRE(got);
  CHECK(got->distance == Approx(19.0).epsilon(1e-6));
  CHECK(gain == 1.0);
  // At 45 degrees: the pane at (19, 19), 26.87 m; mirrored towards -x, the wall at x = 10 after
  // another 12.73 m; the reflectance of glass there (Schlick, n = 1.5) 0.04 + 0.96 (1 - cos 45)^5.
  const Vector3d slant = Vector3d(1, 1, 0).normalized();
  pane = w.cast(o, slant, 100);
  REQUIRE(pane);
  CHECK(pane->material == sim::Material::glass);
  got = w.through_mirror(*pane, o, slant, 100, {}, gain, along);
  REQUIRE(got);
  CHECK(got->material == sim::Material::facade);
  CHECK(got->distance == Approx(19.0 * std::sqrt(2.0) + 9.0 * std::sqrt(2.0)).epsilon(1e-5));
  CHECK(along.isApprox(Vector3d(-1, 1, 0).normalized(), 1e-9));
  CHECK(gain == Approx(0.04 + 0.96 * std::pow(1.0 - std::sqrt(0.5), 5.0)));
  // The same beyond the range left: nothing.
  CHECK_FALSE(w.through_mirror(*pane, o, slant, 35.0, {}, gain, along));
  // Mirrored into the open (the wall begins at y = 12: a beam at 20 degrees passes under it).
  const Vector3d shallow(std::cos(20.0 * M_PI / 180.0), std::sin(20.0 * M_PI / 180.0), 0.0);
  pane = w.cast(o, shallow, 100);
  REQUIRE(pane);
  CHECK(pane->material == sim::Material::glass);
  CHECK_FALSE(w.through_mirror(*pane, o, shallow, 100, {}, gain, along));
}

TEST_CASE("randomness is a pure function of its keys", "[sim][random]") {
  CHECK(sim::hash_keys(1, 2, 3, 4) == sim::hash_keys(1, 2, 3, 4));
  CHECK(sim::hash_keys(1, 2, 3, 4) != sim::hash_keys(1, 2, 3, 5));
  CHECK(sim::hash_keys(1, 2, 3, 4) != sim::hash_keys(2, 2, 3, 4));
  sim::Rng a(9), b(9);
  for (int i = 0; i < 10; ++i) CHECK(a.next() == b.next());
  double sum = 0, sq = 0;
  constexpr int n = 200000;
  sim::Rng r(3);
  for (int i = 0; i < n; ++i) {
    const double x = r.normal();
    sum += x;
    sq += x * x;
  }
  CHECK(sum / n == Approx(0.0).margin(0.01));
  CHECK(sq / n == Approx(1.0).margin(0.01));
}
