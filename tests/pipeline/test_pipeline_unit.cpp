// The pipeline's stages on their own, with known answers.
#include <catch2/catch.hpp>

#include <algorithm>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <cmath>
#include <random>
#include <unordered_set>

#include "pceslam/pipeline/features.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/local_map.hpp"
#include "pceslam/eval/trajectory.hpp"
#include "pceslam/pipeline/odometry.hpp"
#include "pceslam/pipeline/relocalise.hpp"
#include "pceslam/pipeline/standstill.hpp"
#include "pceslam/pipeline/sweep_to_map.hpp"
#include "pceslam/pipeline/sweep_to_sweep.hpp"
#include "pceslam/sim/drive.hpp"
#include "support/support.hpp"

namespace pl = pceslam::pipeline;
using Eigen::Vector3d;
using Eigen::Vector3f;

namespace {

/// Points on the floor, two walls and a pole: every direction constrained.
std::vector<Vector3f> room(double step, std::mt19937& rng, double noise) {
  std::normal_distribution<double> n(0.0, noise);
  std::vector<Vector3f> pts;
  for (double a = -20; a <= 20; a += step) {
    for (double b = -20; b <= 20; b += step) {
      pts.emplace_back(static_cast<float>(a), static_cast<float>(b), static_cast<float>(n(rng)));          // floor z = 0
      if (b >= 0 && b <= 8) {
        pts.emplace_back(static_cast<float>(a), static_cast<float>(15 + n(rng)), static_cast<float>(b));   // wall y = 15
        pts.emplace_back(static_cast<float>(-12 + n(rng)), static_cast<float>(a), static_cast<float>(b));  // wall x = -12
      }
    }
  }
  for (double z = 0; z < 6; z += step / 4) pts.emplace_back(static_cast<float>(5 + n(rng)), static_cast<float>(3 + n(rng)), static_cast<float>(z));
  return pts;
}

/// The room's map (0.1 m voxels, 5 mm noise), drawn from `rng`, as ICP searches it.
std::shared_ptr<pl::MapSnapshot> room_map(std::mt19937& rng) {
  pl::TiledMap map(0.1);
  map.insert(room(0.1, rng, 0.005));
  return map.snapshot(Vector3d::Zero(), 100);
}

pl::Pose make_pose(double yaw_deg, const Vector3d& t) {
  pl::Pose p = pl::Pose::Identity();
  p.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Vector3d(0.2, 0.1, 1).normalized()).toRotationMatrix();
  p.translation() = t;
  return p;
}

/// A demo drive of `duration` seconds written and decoded: noise-free and without traffic, or as
/// the scenario has them (drawn from `seed`, in the world of `world_seed`, 0: seed's).
struct SimulatedDrive {
  std::unique_ptr<pceslam::sim::Drive> drive;
  pceslam::test::Decoded decoded;
};
SimulatedDrive simulate(const std::string& scratch, double duration, bool clean, std::uint64_t seed = 1, std::uint64_t world_seed = 0) {
  auto c = *pceslam::sim::scenario_defaults("demo");
  c.duration_s = duration;
  c.seed = seed;
  c.world_seed = world_seed;
  if (clean) {
    c.world.traffic = 0;
    c.sensor.range_noise_m = 0;
    c.sensor.dropout = 0;
  }
  SimulatedDrive out{std::make_unique<pceslam::sim::Drive>(c), {}};
  const auto dir = pceslam::test::scratch_dir(scratch);
  out.drive->write(dir);
  out.decoded = pceslam::test::decode_capture(dir / "drive.pcap", {});
  return out;
}

}  // namespace

TEST_CASE("ICP converges from a 1 m and 5 degree offset", "[pipeline][icp]") {
  std::mt19937 rng(1);
  const auto snap = room_map(rng);
  REQUIRE(snap->size() > 1000);
  // The sensor's points: the room seen from a pose `truth`, expressed in the sensor frame.
  const pl::Pose truth = make_pose(3, {0.4, -0.2, 1.5});
  const auto world = room(0.2, rng, 0.005);
  std::vector<Vector3f> local;
  for (const auto& p : world) local.push_back((truth.inverse() * p.cast<double>()).cast<float>());
  std::vector<float> times(local.size(), 1.0F);
  const pl::Pose start = make_pose(3 + 5, Vector3d(0.4 + 0.8, -0.2 - 0.6, 1.5));
  pl::MappingConfig cfg;
  const auto r = pl::register_to_map(local, *snap, start, cfg);
  INFO("iterations " << r.iterations << " pairs " << r.correspondences << " error " << r.mean_error);
  CHECK((r.pose.translation() - truth.translation()).norm() < 0.01);
  CHECK(Eigen::AngleAxisd(r.pose.linear().transpose() * truth.linear()).angle() < 0.002);
  CHECK(r.iterations <= cfg.max_iterations);
}

namespace {

/// A sweep of the room measured while the sensor moves by `motion` from `start`: each point at
/// its own sweep fraction (the azimuth it is seen at, as a spinning sensor measures, or at
/// random), in the sensor frame of that time.
struct MovingSweep {
  std::vector<Vector3f> measured;
  std::vector<float> times;
};
MovingSweep moving_sweep(std::mt19937& rng, const pl::Pose& start, const pl::Pose& motion, bool by_azimuth) {
  const Vector3d w = pl::log_so3(motion.linear());
  std::uniform_real_distribution<double> u(0.0, 1.0);
  MovingSweep out;
  for (const auto& p : room(0.25, rng, 0.005)) {
    const Vector3d in_start = start.inverse() * p.cast<double>();
    const double s = by_azimuth ? (std::atan2(in_start.y(), in_start.x()) + M_PI) / (2.0 * M_PI) : u(rng);
    pl::Pose at = pl::Pose::Identity();
    at.linear() = pl::exp_so3(s * w);
    at.translation() = s * motion.translation();
    const Vector3d q = (start * at).inverse() * p.cast<double>();
    if (q.norm() > 25.0) continue;
    out.measured.push_back(q.cast<float>());
    out.times.push_back(static_cast<float>(s));
  }
  return out;
}

}  // namespace

TEST_CASE("ICP with deskew estimates the sweep's motion: 3 degrees of turn the prediction missed, a static sensor after an error", "[pipeline][icp][deskew]") {
  std::mt19937 rng(3);
  const auto snap = room_map(rng);
  const auto angle_deg = [](const pl::Pose& a, const pl::Pose& b) { return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle() * 180 / M_PI; };
  const pl::MappingConfig cfg;

  SECTION("the sensor turns 3 degrees and moves 0.8 m; constant velocity drove straight") {
    const pl::Pose start = make_pose(-20, {0.3, -0.5, 1.5});
    pl::Pose motion = pl::Pose::Identity();
    motion.linear() = Eigen::AngleAxisd(3.0 * M_PI / 180, Vector3d::UnitZ()).toRotationMatrix();
    motion.translation() = Vector3d(0.8, 0.05, 0.0);
    const auto [measured, times] = moving_sweep(rng, start, motion, true);
    const std::size_t n = measured.size();
    const pl::Pose truth = start * motion;
    pl::Pose prediction = start;
    prediction.translation() = truth.translation();
    const pl::IcpDeskew deskew{times, start};
    const auto r = pl::register_to_map(measured, *snap, prediction, cfg, &deskew);
    INFO("points " << n << " iterations " << r.iterations << " associations " << r.associations << " error " << angle_deg(r.pose, truth)
                   << " deg, " << (r.pose.translation() - truth.translation()).norm() << " m; motion off by " << angle_deg(r.motion, motion)
                   << " deg");
    CHECK(r.converged);
    CHECK(angle_deg(r.pose, truth) < 0.05);
    // The start is held within mapping.continuity_sigma_m of the last pose (5 mm since
    // 2026-12-22, 2 mm before): in this room the start slides a little along with the motion
    // (measured: the end 3.4 mm off, the motion 17 mm; the motion's bound was 1 cm at 2 mm).
    CHECK((r.pose.translation() - truth.translation()).norm() < 0.005);
    // The motion the points were deskewed with: the turn, found from the points.
    CHECK(angle_deg(r.motion, motion) < 0.1);
    CHECK((r.motion.translation() - motion.translation()).norm() < 0.025);

    // Given the points already deskewed at the prediction (as Odometry does), ICP starts from
    // them and ends where it ends without: the same pose, bit for bit. Points deskewed with
    // another motion are taken as given, so the result moves.
    const pl::SweepMotion to_prediction(start.inverse() * prediction);
    std::vector<Vector3f> at_prediction(n), wrong(n);
    for (std::size_t i = 0; i < n; ++i) {
      at_prediction[i] = to_prediction.to_end(times[i], measured[i].cast<double>()).cast<float>();
      wrong[i] = measured[i];  // not deskewed at all
    }
    const pl::IcpDeskew given{times, start, &at_prediction};
    const auto g = pl::register_to_map(measured, *snap, prediction, cfg, &given);
    CHECK(g.pose.matrix() == r.pose.matrix());
    CHECK(g.searched_points == r.searched_points);
    const pl::IcpDeskew given_wrong{times, start, &wrong};
    CHECK(pl::register_to_map(measured, *snap, prediction, cfg, &given_wrong).pose.matrix() != r.pose.matrix());

    // From a prediction 5 mm off, the coarse stage settles next to it: its points keep their
    // neighbourhoods at the switch, and only the other three quarters are searched.
    pl::Pose close = truth;
    close.translation() += Vector3d(0.004, -0.003, 0.0);
    const pl::Pose close_motion = start.inverse() * close;
    const pl::IcpDeskew exact{times, start, nullptr, &close_motion};
    const auto c = pl::register_to_map(measured, *snap, close, cfg, &exact);
    INFO("from 5 mm: iterations " << c.iterations << " associations " << c.associations << " searched " << c.searched_points);
    CHECK(c.converged);
    CHECK(c.associations == 2);
    CHECK(c.searched_points == n);  // a quarter, then the other three quarters
    CHECK(angle_deg(c.pose, truth) < 0.01);
    CHECK((c.pose.translation() - truth.translation()).norm() < 0.004);  // 2.8 mm measured
  }

  SECTION("a static sensor whose last pose is 0.2 degrees and 5 mm off") {
    // Deskewing with the motion from that pose to the estimate (the motion tied to the last
    // pose) has its fixed point at the opposite error: a static sensor's noise alternated and
    // grew. With the sweep's start estimated, the points say it stands still.
    const pl::Pose truth = make_pose(10, {0.2, 0.1, 1.5});
    const auto [measured, times] = moving_sweep(rng, truth, pl::Pose::Identity(), true);
    const pl::Pose last = make_pose(10.2, {0.205, 0.1, 1.5});
    const pl::Pose still = pl::Pose::Identity();
    const pl::IcpDeskew deskew{times, last, nullptr, &still, 0.0075, 0.05};
    const auto r = pl::register_to_map(measured, *snap, last, cfg, &deskew);
    INFO("error " << angle_deg(r.pose, truth) << " deg, " << (r.pose.translation() - truth.translation()).norm() << " m; motion "
                  << Eigen::AngleAxisd(r.motion.linear()).angle() * 180 / M_PI << " deg, " << r.motion.translation().norm() << " m");
    CHECK(r.converged);
    CHECK(angle_deg(r.pose, truth) < 0.03);  // 0.022 deg measured (0.2 deg was the last pose's error)
    CHECK((r.pose.translation() - truth.translation()).norm() < 0.002);
  }
}

TEST_CASE("the pose search finds the sensor 3.6 m and 40 degrees from the guess", "[pipeline][icp][search]") {
  std::mt19937 rng(2);
  const auto snap = room_map(rng);
  pl::Pose truth = pl::Pose::Identity();
  truth.linear() = Eigen::AngleAxisd(10 * M_PI / 180, Vector3d::UnitZ()).toRotationMatrix();
  truth.translation() = Vector3d(0.4, -0.2, 1.5);
  std::vector<Vector3f> local;
  for (const auto& p : room(0.2, rng, 0.005)) local.push_back((truth.inverse() * p.cast<double>()).cast<float>());
  pl::Pose guess = truth;
  guess.translation() += Vector3d(3, -2, 0);
  guess.linear() = Eigen::AngleAxisd(40 * M_PI / 180, Vector3d::UnitZ()).toRotationMatrix() * truth.linear();
  const pl::MappingConfig cfg;
  // ICP alone, from the guess, does not get there.
  const auto direct = pl::register_to_map(local, *snap, guess, cfg);
  CHECK((direct.pose.translation() - truth.translation()).norm() > 0.5);
  pl::PoseSearch search;
  search.radius_m = 5;
  search.yaw_range_deg = 60;
  const auto found = pl::search_pose(local, *snap, guess, search, cfg);
  INFO("candidates " << found.candidates << " inliers " << found.inlier_fraction);
  CHECK(found.candidates == 21 * 9);
  CHECK((found.best.pose.translation() - truth.translation()).norm() < 0.01);
  CHECK(Eigen::AngleAxisd(found.best.pose.linear().transpose() * truth.linear()).angle() < 0.002);
  CHECK(found.inlier_fraction > 0.5);  // the pairs ICP accepts (a fitted plane, normals agreeing), not every point
}

TEST_CASE("deskew with the true motion puts a moving sensor's points on the surfaces", "[pipeline][deskew]") {
  const auto sim = simulate("pipeline-deskew", 4.0, true);
  const auto& drive = *sim.drive;
  const auto& d = sim.decoded;
  REQUIRE(d.sweeps.size() > 30);
  std::vector<double> fixed, raw;
  for (const auto& s : d.sweeps) {
    if (s.start_ns < drive.start_ns() + 3'000'000'000LL) continue;  // at speed (4.5 m/s)
    auto at = [&](std::int64_t ns) {
      const auto p = drive.sensor_pose(static_cast<double>(ns - drive.start_ns()) * 1e-9);
      return pl::Pose(p.iso());
    };
    const pl::Pose t_start = at(s.start_ns), t_end = at(s.end_ns);
    const pl::SweepMotion m(t_start.inverse() * t_end);
    for (std::size_t i = 0; i < s.points.size(); i += 13) {
      const auto& p = s.points[i];
      const double f = static_cast<double>(p.stamp_ns - s.start_ns) / static_cast<double>(s.end_ns - s.start_ns);
      const Vector3d q(p.x, p.y, p.z);
      fixed.push_back(drive.world().distance_to_surface(t_end * m.to_end(f, q), 5.0));
      raw.push_back(drive.world().distance_to_surface(t_end * q, 5.0));
    }
  }
  REQUIRE(fixed.size() > 1000);
  std::sort(fixed.begin(), fixed.end());
  std::sort(raw.begin(), raw.end());
  INFO("deskewed median " << fixed[fixed.size() / 2] << " p90 " << fixed[fixed.size() * 9 / 10] << "; raw median "
                          << raw[raw.size() / 2] << " p90 " << raw[raw.size() * 9 / 10]);
  CHECK(fixed[fixed.size() / 2] < 0.003);
  CHECK(fixed[fixed.size() * 9 / 10] < 0.01);
  CHECK(raw[raw.size() * 9 / 10] > 5 * fixed[fixed.size() * 9 / 10]);
}

TEST_CASE("sweep-to-map ICP against a map built from the true poses", "[pipeline][icp][sim]") {
  const auto sim = simulate("pipeline-icp-truth", 6.0, true);
  const auto& drive = *sim.drive;
  const auto& d = sim.decoded;
  auto at = [&](std::int64_t ns) { return pl::Pose(drive.sensor_pose(static_cast<double>(ns - drive.start_ns()) * 1e-9).iso()); };
  pl::TiledMap map(0.3);
  pl::FeatureConfig fc;
  pl::MappingConfig mc;
  double worst_t = 0, worst_r = 0;
  for (std::size_t k = 0; k < d.sweeps.size(); ++k) {
    const auto& s = d.sweeps[k];
    const pl::Pose t_start = at(s.start_ns), t_end = at(s.end_ns);
    const pl::SweepMotion m(t_start.inverse() * t_end);
    const auto f = pl::extract_features(s, 16, fc);
    std::vector<Vector3f> pts;
    std::vector<float> times;
    for (const auto* v : {&f.map_edges, &f.map_planes}) {
      for (const auto& p : *v) {
        pts.push_back(m.to_end(p.time, p.p.cast<double>()).cast<float>());
        times.push_back(p.time);
      }
    }
    if (k >= 10 && k % 5 == 0) {
      auto snap = map.snapshot(t_end.translation(), 100);
      pl::Pose start = t_end;
      start.translation() += Vector3d(0.05, -0.03, 0.02);
      start.linear() = start.linear() * Eigen::AngleAxisd(0.004, Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix();
      const auto r = pl::register_to_map(pts, *snap, start, mc);
      const double et = (r.pose.translation() - t_end.translation()).norm();
      const double er = Eigen::AngleAxisd(r.pose.linear().transpose() * t_end.linear()).angle() * 180 / M_PI;
      INFO("sweep " << k << " it " << r.iterations << " pairs " << r.correspondences << " err " << r.mean_error << " -> "
                    << et << " m " << er << " deg");
      CHECK(et < 0.01);
      worst_t = std::max(worst_t, et);
      worst_r = std::max(worst_r, er);
    }
    std::vector<Vector3f> world;
    for (const auto& p : pts) world.push_back((t_end * p.cast<double>()).cast<float>());
    map.insert(world);
  }
  CHECK(worst_t < 0.01);
  CHECK(worst_r < 0.05);
}

TEST_CASE("features: a plane gives planar points, a corner gives edge points", "[pipeline][features]") {
  // One ring looking at a wall x = 10 (a plane), then a corner where a second wall y = 10 meets it.
  pceslam::drivers::Sweep s;
  s.start_ns = 0;
  s.end_ns = 100'000'000;
  std::int64_t t = 0;
  for (std::uint16_t ring = 0; ring < 4; ++ring) {
    const double z = -0.5 + 0.3 * ring;
    for (double y = -8; y < 10; y += 0.05) s.points.push_back({10.0F, static_cast<float>(y), static_cast<float>(z), 50, 1, ring, t++});
    for (double x = 10; x > -8; x -= 0.05) s.points.push_back({static_cast<float>(x), 10.0F, static_cast<float>(z), 50, 1, ring, t++});
  }
  for (auto& p : s.points) p.stamp_ns = p.stamp_ns * 10'000;
  pl::FeatureConfig fc;
  const auto f = pl::extract_features(s, 4, fc);
  REQUIRE(!f.edges.empty());
  REQUIRE(!f.planes.empty());
  for (const auto& e : f.edges) CHECK((e.p.head<2>() - Eigen::Vector2f(10, 10)).norm() < 0.3F);  // the corner
  for (const auto& p : f.planes) CHECK(std::min(std::abs(p.p.x() - 10.0F), std::abs(p.p.y() - 10.0F)) < 1e-4F);
  CHECK(f.edges.size() <= 4 * fc.sub_regions * fc.edges_per_region);
  CHECK(f.planes.size() <= 4 * fc.sub_regions * fc.planes_per_region);
  CHECK(f.map_planes.size() > f.planes.size());
  for (const auto& p : f.planes) CHECK(p.time >= 0.0F);
}

TEST_CASE("sweep-to-sweep LM recovers a known motion to 1e-4", "[pipeline][lm]") {
  std::mt19937 rng(7);
  const auto world = room(0.1, rng, 0.0);
  // Previous sweep's features are the room itself (its end frame = the origin); this sweep's
  // points are the room seen from `motion`, all taken at the sweep's end (s = 1).
  pl::Pose motion = make_pose(2.0, {0.6, 0.15, 0.02});
  std::vector<Vector3f> planes_prev, edges_prev;
  for (const auto& p : world) (std::abs(p.x() - 5) < 0.01F && std::abs(p.y() - 3) < 0.01F ? edges_prev : planes_prev).push_back(p);
  const auto model = pl::make_sweep_model(edges_prev, planes_prev);
  std::vector<pl::FeaturePoint> planes, edges;
  for (std::size_t i = 0; i < world.size(); i += 7) {
    const Vector3f q = (motion.inverse() * world[i].cast<double>()).cast<float>();
    const bool pole = std::abs(world[i].x() - 5) < 0.01F && std::abs(world[i].y() - 3) < 0.01F;
    (pole ? edges : planes).push_back({q, 1.0F, 0, 0.0F});
  }
  pl::SweepToSweepConfig cfg;
  cfg.max_iterations = 30;
  const auto est = pl::estimate_sweep_motion(edges, planes, model, pl::MotionPrior{}, cfg);
  INFO("pairs " << est.correspondences << " iterations " << est.iterations);
  CHECK((est.motion.translation() - motion.translation()).norm() < 1e-4);
  CHECK(Eigen::AngleAxisd(est.motion.linear().transpose() * motion.linear()).angle() < 1e-4);
}

/// The room's points seen from `motion` as one sweep's features at its end (s = 1), in 16 rings
/// by height, every `every`-th point; `keep` picks the world points the scene has.
template <class Keep>
std::vector<pl::FeaturePoint> seen_from(const std::vector<Vector3f>& world, const pl::Pose& motion, std::size_t every, const Keep& keep) {
  std::vector<pl::FeaturePoint> out;
  for (std::size_t i = 0; i < world.size(); i += every) {
    if (!keep(world[i])) continue;
    const Vector3f q = (motion.inverse() * world[i].cast<double>()).cast<float>();
    const auto ring = static_cast<std::uint16_t>(std::clamp(world[i].z() / 8.0F * 16.0F, 0.0F, 15.0F));
    out.push_back({q, 1.0F, ring, 0.0F});
  }
  return out;
}

TEST_CASE("sweep-to-sweep: the batches find a yaw-rate step the prior does not know, and keep the prior where the scene says nothing",
          "[pipeline][lm]") {
  std::mt19937 rng(5);
  const auto world = room(0.1, rng, 0.0);
  auto yawed = [](double deg, const Vector3d& t) {
    pl::Pose p = pl::Pose::Identity();
    p.linear() = Eigen::AngleAxisd(deg * M_PI / 180, Vector3d::UnitZ()).toRotationMatrix();
    p.translation() = t;
    return p;
  };
  const pl::SweepToSweepConfig cfg;
  const pl::Pose truth = yawed(0.0, {0.5, 0.1, 0.0});
  SECTION("a turn that ends: the last sweep turned 3 degrees, this one goes straight") {
    const auto model = pl::make_sweep_model({}, world);
    const auto planes = seen_from(world, truth, 5, [](const Vector3f&) { return true; });
    const pl::MotionPrior prior = pl::constant_velocity_prior(yawed(3.0, {0.5, 0.1, 0.0}), 1.0, cfg);
    const auto s2s = pl::estimate_sweep_to_sweep({}, planes, 16, model, prior, cfg);
    const pl::Pose err = truth.inverse() * s2s.motion;
    INFO("translation " << err.translation().transpose() << " m, rotation " << Eigen::AngleAxisd(err.linear()).angle() * 180 / M_PI << " deg");
    for (std::size_t b = 0; b < 4; ++b) CHECK(s2s.batch_ok[b]);
    CHECK(Eigen::AngleAxisd(err.linear()).angle() * 180 / M_PI < 0.1);  // 3 degrees with the prior's 0.03 sigma in yaw
    CHECK(err.translation().norm() < 0.03);
    CHECK(s2s.degenerate == 0);
    // With the yaw's prior as tight as roll and pitch's, the batches' pairs, Cauchy-weighted at
    // 3 degrees off, cannot pull the LM off it.
    pl::SweepToSweepConfig tight = cfg;
    tight.prior_sigma_yaw_deg = tight.prior_sigma_deg;
    const auto held = pl::estimate_sweep_to_sweep({}, planes, 16, model, pl::constant_velocity_prior(prior.motion, 1.0, tight), tight);
    CHECK(Eigen::AngleAxisd((truth.inverse() * held.motion).linear()).angle() * 180 / M_PI > 0.3);
  }
  SECTION("a corridor: nothing constrains its axis, which keeps the prior's") {
    // Floor and one wall (y = 15): x is free; the prior says 0.55 m where the truth is 0.5.
    auto corridor = [](const Vector3f& p) { return std::abs(p.z()) < 0.01F || std::abs(p.y() - 15) < 0.01F; };
    std::vector<Vector3f> scene;
    for (const auto& p : world) if (corridor(p)) scene.push_back(p);
    const auto model = pl::make_sweep_model({}, scene);
    const auto planes = seen_from(world, truth, 5, corridor);
    const pl::MotionPrior prior = pl::constant_velocity_prior(yawed(0.0, {0.55, 0.1, 0.0}), 1.0, cfg);
    const auto s2s = pl::estimate_sweep_to_sweep({}, planes, 16, model, prior, cfg);
    INFO("motion " << s2s.motion.translation().transpose());
    CHECK(std::abs(s2s.motion.translation().x() - 0.55) < 0.005);
    CHECK(std::abs(s2s.motion.translation().y() - 0.1) < 0.01);
    CHECK(s2s.degenerate >= 1);
  }
}

TEST_CASE("the KD-tree finds what a brute-force search finds", "[pipeline][kdtree]") {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-20, 20);
  std::vector<Vector3f> pts(5000);
  for (auto& p : pts) p = Vector3f(u(rng), u(rng), u(rng) / 4);
  const pl::KdTree tree(pts);
  std::vector<std::pair<std::uint32_t, float>> got;
  for (int q = 0; q < 50; ++q) {
    const Vector3f c(u(rng), u(rng), u(rng) / 4);
    tree.radius(c, 3.0F, got);
    std::vector<std::uint32_t> expect;
    for (std::uint32_t i = 0; i < pts.size(); ++i) {
      if ((pts[i] - c).squaredNorm() <= 9.0F) expect.push_back(i);
    }
    std::vector<std::uint32_t> ids;
    for (const auto& [i, d] : got) ids.push_back(i);
    std::sort(ids.begin(), ids.end());
    CHECK(ids == expect);
    std::size_t idx[5];
    float d2[5];
    REQUIRE(tree.knn(c, 5, idx, d2) == 5);
    std::vector<float> all;
    for (const auto& p : pts) all.push_back((p - c).squaredNorm());
    std::sort(all.begin(), all.end());
    for (int k = 0; k < 5; ++k) CHECK(d2[k] == Approx(all[static_cast<std::size_t>(k)]));
  }
}

TEST_CASE("the voxel key set answers as std::unordered_set through inserts, erases and growth", "[pipeline][voxelset]") {
  // Keys of a few hundred voxels (so that inserts repeat and erases hit), from the real key
  // function; runs of neighbouring slots come from the table being at most half full.
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> cell(-12, 12);
  auto key = [&] { return pl::voxel_key(Vector3f(0.5F * static_cast<float>(cell(rng)), 0.5F * static_cast<float>(cell(rng)), 0.5F * static_cast<float>(cell(rng) / 4)), 0.5); };
  pl::VoxelKeySet set;
  std::unordered_set<std::uint64_t> ref;
  std::bernoulli_distribution erase(0.4);
  for (int op = 0; op < 200000; ++op) {
    const std::uint64_t k = key();
    if (erase(rng)) {
      REQUIRE(set.erase(k) == (ref.erase(k) == 1));
    } else {
      REQUIRE(set.insert(k) == ref.insert(k).second);
    }
    REQUIRE(set.size() == ref.size());
  }
  // Every key still reachable after all the backward shifts; nothing else is there.
  std::size_t found = 0;
  for (int x = -12; x <= 12; ++x) {
    for (int y = -12; y <= 12; ++y) {
      for (int z = -3; z <= 3; ++z) {
        const std::uint64_t k = pl::voxel_key(Vector3f(0.5F * static_cast<float>(x), 0.5F * static_cast<float>(y), 0.5F * static_cast<float>(z)), 0.5);
        CHECK(set.contains(k) == (ref.count(k) == 1));
        if (set.contains(k)) ++found;
      }
    }
  }
  CHECK(found == ref.size());
  CHECK(ref.size() > 100);
  set.clear();
  CHECK(set.size() == 0);
  CHECK_FALSE(set.contains(*ref.begin()));
  CHECK(set.insert(*ref.begin()));
}

TEST_CASE("the local map's two trees answer as one brute-force search over the map", "[pipeline][kdtree][map]") {
  // Points arrive as a vehicle driving along x would add them: 25 updates, so the snapshot holds
  // a base tree (rebuilt every 10 updates on the builder thread) and the points added since.
  for (const bool async : {true, false}) {
    pl::MappingConfig mc;
    mc.async_search = async;
    mc.voxel_m = 0.2;
    pl::LocalMap map(mc);
    pl::TiledMap mirror(mc.voxel_m);
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(-15, 15);
    for (int k = 0; k < 25; ++k) {
      std::vector<Vector3f> pts(400);
      for (auto& p : pts) p = Vector3f(2.0F * static_cast<float>(k) + u(rng), u(rng), u(rng) / 5);
      mirror.insert(pts);
      map.update(pts, Vector3d(2.0 * k, 0, 0));
      const auto snap = map.take();
      REQUIRE(snap);
      CHECK(snap->size() == mirror.size());  // nothing cropped within 150 m
      if (k == 24) CHECK(snap->base_id > 1);   // a rebuilt base is in use
      for (int q = 0; q < 20; ++q) {
        const Vector3f c(2.0F * static_cast<float>(k) + u(rng), u(rng), 0);
        std::size_t idx[8];
        float d2[8];
        REQUIRE(snap->knn(c, 8, idx, d2) == 8);
        std::vector<float> all;
        for (const auto& p : mirror.points()) all.push_back((p - c).squaredNorm());
        std::sort(all.begin(), all.end());
        for (std::size_t i = 0; i < 8; ++i) {
          CHECK(d2[i] == Approx(all[i]));
          CHECK((snap->point(idx[i]) - c).squaredNorm() == Approx(d2[i]));
        }
      }
    }
    CHECK(map.points().size() == mirror.size());
  }
}

TEST_CASE("the pipeline follows a simulated drive", "[pipeline][odometry][sim]") {
  // 20 s of the demo drive: accelerating, a right turn, parked cars, traffic, 2 cm range noise.
  const auto sim = simulate("pipeline-odometry", 20.0, false);
  const auto& d = sim.decoded;
  const auto dir = std::filesystem::path(PCESLAM_BINARY_DIR) / "test-scratch" / "pipeline-odometry";
  REQUIRE(d.sweeps.size() > 150);
  pl::PipelineConfig cfg;
  pl::Odometry odo(cfg, 16);
  pceslam::eval::Trajectory est;
  std::size_t handed = 0;
  for (const auto& s : d.sweeps) {
    // The pose is handed on before the map update: the same pose, the update's time not in yet.
    std::optional<pl::SweepResult> early;
    const auto r = odo.process(s, [&](const pl::SweepResult& e) {
      early = e;
      ++handed;
    });
    REQUIRE(early.has_value());
    CHECK(early->pose.matrix() == r.pose.matrix());
    CHECK(early->index == r.index);
    CHECK(early->ms.map_update == 0.0);
    CHECK(r.ms.map_update > 0.0);
    REQUIRE(r.pose.matrix().allFinite());
    est.push_back({static_cast<double>(r.stamp_ns) * 1e-9, r.pose});
  }
  CHECK(handed == d.sweeps.size());
  const auto ref = pceslam::eval::read_trajectory(dir / "groundtruth.tum");
  const auto m = pceslam::eval::evaluate(pceslam::eval::associate(est, ref, false));
  INFO("ATE " << m.ate_rmse_m << " m over " << m.length_m << " m; KITTI " << m.kitti_trans_pct << " %, "
              << m.kitti_rot_deg_per_100m << " deg/100 m");
  CHECK(m.poses == est.size());
  CHECK(m.length_m > 100.0);
  CHECK(m.ate_rmse_m < 0.05);
  CHECK(m.kitti_trans_pct < 0.5);
  // Segments of 11-88 m here: a tenth of a degree per segment is already 0.3 deg/100 m, so the
  // issue's 0.3 (for urban-loop's 100-800 m) is checked on the long drive, not here.
  CHECK(m.kitti_rot_deg_per_100m < 1.0);
}

namespace {

/// A tile store in RAM: what one pass maps, the next localises in.
struct MemoryTiles final : pl::TileBackend {
  bool has(pl::TileKey k) override { return tiles.count(k) > 0; }
  std::optional<pl::Tile> fetch(pl::TileKey k) override {
    const auto it = tiles.find(k);
    return it == tiles.end() ? std::nullopt : std::optional<pl::Tile>(*it->second);
  }
  void changed(std::vector<std::shared_ptr<const pl::Tile>> changed, std::vector<pl::TileKey> /*evicted*/) override {
    for (auto& t : changed) tiles[t->key] = std::move(t);
  }
  std::map<pl::TileKey, std::shared_ptr<const pl::Tile>> tiles;
};

}  // namespace

TEST_CASE("localising from a start the search cannot reach: the dead reckoning takes no correction for motion",
          "[pipeline][odometry][localize]") {
  // 15 s of the demo drive mapped, then a second pass on the same streets (its own noise and
  // traffic) localised in from 16 m ahead of the truth with a search of 6.4 m: the truth is out of
  // reach, so the first registrations are refused or wrong. A refused candidate left as the last
  // pose, or a relocalisation's jump taken as the sweep's motion, ran the dead reckoning away
  // (0.5-2.7 km in 30 s in pceslamd, turning).
  const auto first = simulate("pipeline-localise-1", 15.0, false, 11, 7);
  const auto second = simulate("pipeline-localise-2", 15.0, false, 12, 7);
  REQUIRE(first.decoded.sweeps.size() > 100);
  REQUIRE(second.decoded.sweeps.size() > 100);
  MemoryTiles tiles;
  {
    pl::Odometry mapping(pl::PipelineConfig{}, 16, &tiles);
    for (const auto& s : first.decoded.sweeps) (void)mapping.process(s);
    mapping.flush_map();
  }
  REQUIRE(tiles.tiles.size() >= 2);
  pl::PipelineConfig cfg;
  cfg.mapping.update_map = false;
  auto localise_from = [&](double x_m) {
    pl::Odometry odo(cfg, 16, &tiles);
    pl::Pose start = pl::Pose::Identity();
    start.translation() = Vector3d(x_m, 0, 0);
    pl::PoseSearch search;
    search.radius_m = 6.4;
    search.yaw_range_deg = 30;
    odo.start_at(start, search);
    std::vector<pl::SweepResult> out;
    for (const auto& s : second.decoded.sweeps) out.push_back(odo.process(s));
    return out;
  };
  // The map's frame is the first pass's first pose; the second pass starts there too.
  const auto truth = pceslam::eval::read_trajectory(std::filesystem::path(PCESLAM_BINARY_DIR) / "test-scratch" / "pipeline-localise-2" / "groundtruth.tum");
  const auto origin = pceslam::eval::interpolate(truth, static_cast<double>(second.decoded.sweeps.front().end_ns) * 1e-9);
  REQUIRE(origin);
  auto error_m = [&](const pl::SweepResult& r) {
    const auto t = pceslam::eval::interpolate(truth, static_cast<double>(r.stamp_ns) * 1e-9);
    return t ? (r.pose.translation() - (origin->inverse() * *t).translation()).norm() : 1e9;
  };
  const auto far = localise_from(16.0);
  double fastest = 0.0, worst = 0.0;
  std::size_t lost = 0;
  for (std::size_t i = 1; i < far.size(); ++i) {
    const double dt = static_cast<double>(far[i].stamp_ns - far[i - 1].stamp_ns) * 1e-9;
    if (!far[i].registered) fastest = std::max(fastest, far[i].motion.translation().norm() / dt);
    worst = std::max(worst, error_m(far[i]));
    lost += far[i].track == pl::Track::lost ? 1U : 0U;
  }
  INFO("from 16 m off: " << lost << " sweeps lost, dead-reckoned at up to " << fastest << " m/s, worst " << worst << " m off");
  // The demo car drives at up to 10 m/s.
  CHECK(fastest < 12.0);
  CHECK(worst < 40.0);

  // From 3 m off, within the search: found at once, never lost, each pose within 0.2 m.
  const auto near = localise_from(3.0);
  CHECK(near.front().registered);
  worst = 0.0;
  lost = 0;
  for (const auto& r : near) {
    lost += r.track == pl::Track::lost ? 1U : 0U;
    worst = std::max(worst, error_m(r));
  }
  INFO("from 3 m off: " << lost << " sweeps lost, worst " << worst << " m off");
  CHECK(lost == 0);
  CHECK(worst < 0.2);
}

TEST_CASE("the standstill test: a registration's distance from the resting pose in its points' units", "[pipeline][standstill]") {
  // Unit-weight information 1 on each translation and 100 on each rotation, from residuals that
  // average 0.01 * sqrt(2 / pi) (sigma 1 cm): translation sigma 1 cm, rotation 1e-3 rad.
  pl::IcpResult icp;
  icp.information.diagonal() << 100, 100, 100, 1, 1, 1;
  icp.mean_error = 0.01 * std::sqrt(2.0 / M_PI);
  const pl::Pose rest = make_pose(30, Vector3d(5, -2, 1));
  icp.pose = rest;
  icp.pose.translation() += Vector3d(0.03, 0, 0.04);  // 5 cm: 5 sigma
  auto t = pl::standstill_test(rest, icp);
  CHECK(t.d2 == Approx(25.0).epsilon(1e-9));
  CHECK(t.worst_sigma_m == Approx(0.01).epsilon(1e-6));
  CHECK(t.worst_sigma_deg == Approx(1e-3 * 180 / M_PI).epsilon(1e-6));
  // A turn of 2 mrad about any axis through the sensor: 2 sigma, d2 = 4.
  icp.pose = rest;
  icp.pose.linear() = Eigen::AngleAxisd(2e-3, Vector3d(1, 2, 3).normalized()).toRotationMatrix() * rest.linear();
  CHECK(pl::standstill_test(rest, icp).d2 == Approx(4.0).epsilon(1e-6));
  // A direction the points do not measure (y): its sigma is practically infinite.
  icp.information(4, 4) = 0.0;
  t = pl::standstill_test(rest, icp);
  CHECK(t.worst_sigma_m > 100.0);
  CHECK(t.worst_sigma_deg == Approx(1e-3 * 180 / M_PI).epsilon(1e-6));
}
