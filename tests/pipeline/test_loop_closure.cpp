// Loop closure (issue 20): the pose graph closed by a closure and not wrecked by a wrong one; the
// detector's candidates and verification on a synthetic town; the back end closing a drifting
// lap of it.
#include <catch2/catch.hpp>

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <variant>
#include <vector>

#include <Eigen/Geometry>

#include "pceslam/pipeline/backend.hpp"
#include "pceslam/pipeline/loop_closure.hpp"
#include "pceslam/pipeline/pose_graph.hpp"

namespace pl = pceslam::pipeline;
using Eigen::Vector3d;

namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr std::int64_t kT0 = 1'780'308'000'000'000'000;

pl::Pose yaw_pose(double yaw, const Vector3d& t) {
  pl::Pose p = pl::Pose::Identity();
  p.linear() = Eigen::AngleAxisd(yaw, Vector3d::UnitZ()).toRotationMatrix();
  p.translation() = t;
  return p;
}

/// A lap of a 160 x 100 m block and 70 m on along its first side again: the sensor's pose (2 m
/// up) after s metres, with sharp corners.
pl::Pose lap(double s) {
  const double sides[4] = {160.0, 100.0, 160.0, 100.0};
  Vector3d p(0, 0, 2.0);
  double heading = 0.0;
  for (int k = 0;; k = (k + 1) % 4) {
    if (s <= sides[k]) return yaw_pose(heading, p + s * Vector3d(std::cos(heading), std::sin(heading), 0.0));
    s -= sides[k];
    p += sides[k] * Vector3d(std::cos(heading), std::sin(heading), 0.0);
    heading += M_PI / 2;
  }
}
constexpr double kLap_m = 520.0;
constexpr double kDrive_m = kLap_m + 70.0;

/// The town's walls: building fronts along both sides of the block's streets, 9-13 m from the
/// street's centre, with gaps, and across-street walls and poles now and then, as points every
/// 0.3 m (world frame, the ground at z = 0).
std::vector<Eigen::Vector3f> town(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Vector3f> out;
  auto wall = [&](const Vector3d& a, const Vector3d& b, double height) {
    const double len = (b - a).norm();
    for (double s = 0.0; s <= len; s += 0.3) {
      const Vector3d p = a + (b - a) * (s / len);
      for (double z = 0.0; z <= height; z += 0.3) out.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(z));
    }
  };
  const Vector3d corners[5] = {{0, 0, 0}, {160, 0, 0}, {160, 100, 0}, {0, 100, 0}, {0, 0, 0}};
  for (int k = 0; k < 4; ++k) {
    const Vector3d dir = (corners[k + 1] - corners[k]).normalized();
    const Vector3d left(-dir.y(), dir.x(), 0.0);
    for (const double side : {-1.0, 1.0}) {
      double s = -20.0;
      while (s < 180.0) {
        const double len = 6.0 + 14.0 * u(rng), offset = 9.0 + 4.0 * u(rng), height = 4.0 + 12.0 * u(rng);
        const Vector3d a = corners[k] + s * dir + side * offset * left;
        wall(a, a + len * dir, height);
        if (u(rng) < 0.5) wall(a, a + side * 6.0 * left, height);  // a building's end wall, across the street
        s += len + 2.0 + 8.0 * u(rng);
      }
      // Poles by the kerb: vertical edges.
      for (double t = 5.0; t < 160.0; t += 15.0 + 10.0 * u(rng)) {
        const Vector3d p = corners[k] + t * dir + side * 6.0 * left;
        for (double z = 0.0; z <= 5.0; z += 0.2) out.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(z));
      }
    }
  }
  return out;
}

/// What a sensor at `T_world_sensor` sees of the town within 60 m, and the ground around it in
/// rings (its frame; no occlusion).
std::shared_ptr<const std::vector<Eigen::Vector3f>> seen(const std::vector<Eigen::Vector3f>& world, const pl::Pose& T_world_sensor) {
  auto out = std::make_shared<std::vector<Eigen::Vector3f>>();
  const Eigen::Isometry3f T = T_world_sensor.inverse().cast<float>();
  for (const auto& p : world) {
    const Eigen::Vector3f q = T * p;
    if (q.head<2>().norm() < 60.0F) out->push_back(q);
  }
  for (double r = 3.0; r < 40.0; r *= 1.15) {
    for (double a = 0.0; a < 2 * M_PI; a += 0.4 / r) out->emplace_back(static_cast<float>(r * std::cos(a)), static_cast<float>(r * std::sin(a)), -2.0F);
  }
  return out;
}

/// The odometry's poses for the truth's: each step turned by a heading error of
/// `deg_per_100m` per 100 m (a smooth drift).
std::vector<pl::Pose> drifting(const std::vector<pl::Pose>& truth, double deg_per_100m) {
  std::vector<pl::Pose> out{truth.front()};
  for (std::size_t i = 1; i < truth.size(); ++i) {
    const pl::Pose step = truth[i - 1].inverse() * truth[i];
    out.push_back(out.back() * step * yaw_pose(deg_per_100m * kDeg * step.translation().norm() / 100.0, Vector3d::Zero()));
  }
  return out;
}

double rms(const std::vector<pl::Pose>& a, const std::vector<pl::Pose>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += (a[i].translation() - b[i].translation()).squaredNorm();
  return std::sqrt(s / static_cast<double>(a.size()));
}

pl::Matrix6d edge_information(double sigma_m, double sigma_rad) {
  pl::Matrix6d info = pl::Matrix6d::Zero();
  info.diagonal() << Vector3d::Constant(1.0 / (sigma_rad * sigma_rad)), Vector3d::Constant(1.0 / (sigma_m * sigma_m));
  return info;
}

/// A pose graph of the drive every 5 m, its edges the drifting odometry's steps.
pl::PoseGraph graph_of(const std::vector<pl::Pose>& odometry) {
  pl::PoseGraph g;
  g.add_keyframe(odometry.front());
  for (std::size_t i = 1; i < odometry.size(); ++i) {
    pl::PoseGraph::Edge e;
    e.measured = odometry[i - 1].inverse() * odometry[i];
    // 0.1 deg per 100 m of heading drift over 5 m, a millimetre of translation.
    e.information = edge_information(0.005, 0.1 * kDeg * std::sqrt(0.05));
    g.add_keyframe(odometry[i], e);
  }
  return g;
}

std::vector<pl::Pose> poses(const pl::PoseGraph& g) {
  std::vector<pl::Pose> out;
  for (std::size_t i = 0; i < g.keyframes(); ++i) out.push_back(g.keyframe(i));
  return out;
}

/// The back end on a lap of the town, a sweep every metre (10 m/s at 10 Hz) with the town's
/// points seen from the true pose and the odometry's pose: its final estimate of each sweep.
/// `stored`: keyframes stored with the map; `kept`: this run's kept for loops, to store.
std::vector<pl::Pose> closed_lap(const pl::PipelineConfig& cfg, const std::vector<Eigen::Vector3f>& world, const std::vector<pl::Pose>& truth,
                                 const std::vector<pl::Pose>& odometry, pl::BackendStats& stats,
                                 const std::vector<pl::KeptKeyframe>& stored = {}, std::vector<pl::KeptKeyframe>* kept = nullptr,
                                 std::vector<pl::Pose>* live = nullptr) {
  pl::Backend b(cfg, false, stored);
  if (kept != nullptr) b.hand_out_keyframes();
  for (std::size_t i = 0; i < truth.size(); ++i) {
    pl::SweepResult r;
    r.index = i;
    r.map_sweep = static_cast<std::uint32_t>(i);
    r.stamp_ns = kT0 + static_cast<std::int64_t>(i) * 100'000'000;
    r.pose = odometry[i];
    r.registered = true;
    r.icp.converged = true;
    r.icp.information = 1e6 * pl::Matrix6d::Identity();
    r.cloud = seen(world, truth[i]);
    b.add_sweep(r);
  }
  if (live != nullptr) {
    // The estimate as the windowed solves left it, before the final one (what a run keeps with
    // its map while it goes on).
    const auto table = b.keyframe_corrections();
    REQUIRE(table);
    live->clear();
    for (std::size_t i = 0; i < truth.size(); ++i) live->push_back(table->at(kT0 + static_cast<std::int64_t>(i) * 100'000'000) * odometry[i]);
  }
  b.finish();
  stats = b.stats();
  if (kept != nullptr) *kept = b.take_kept_keyframes();
  std::vector<pl::Pose> out;
  for (std::size_t i = 0; i < truth.size(); ++i) out.push_back(b.final_pose(kT0 + static_cast<std::int64_t>(i) * 100'000'000, odometry[i]));
  return out;
}

}  // namespace

TEST_CASE("pose graph: a closure takes a drifting lap back to its shape, and a wrong one does not wreck it", "[loop]") {
  std::vector<pl::Pose> truth;
  for (double s = 0.0; s <= kDrive_m; s += 5.0) truth.push_back(lap(s));
  const std::vector<pl::Pose> odometry = drifting(truth, 0.8);
  const double open = rms(odometry, truth);
  INFO("odometry alone: " << open << " m");
  REQUIRE(open > 3.0);

  // Closures where the lap comes back, every 5 m over the last 70 m: the true relative pose.
  pl::PoseGraph g = graph_of(odometry);
  const std::size_t laps = static_cast<std::size_t>(kLap_m / 5.0);
  for (std::size_t i = laps; i < truth.size(); i += 2) {
    pl::PoseGraph::Loop l;
    l.from = i - laps;
    l.to = i;
    l.measured = truth[l.from].inverse() * truth[l.to];
    l.information = edge_information(0.05, 0.05 / 20.0);
    g.add_loop(l);
  }
  REQUIRE(g.loops() == 8);
  const pl::PoseGraph::Report rep = g.solve(1, 0, 100);
  REQUIRE(rep.usable);
  const std::vector<pl::Pose> closed = poses(g);
  const double closed_rms = rms(closed, truth);
  INFO("closed: " << closed_rms << " m");
  CHECK(closed_rms < open / 3.0);
  CHECK(closed_rms < 0.5);

  // A wrong closure on top, joining the far side of the block to the start as if it were there
  // (120 m off): the robust loss leaves the closed graph where it was, within 0.1 m.
  for (const double wrong_m : {120.0, 8.0}) {
    pl::PoseGraph w = graph_of(odometry);
    for (std::size_t i = 0; i < g.loops(); ++i) w.add_loop(g.loop(i));
    pl::PoseGraph::Loop l;
    l.from = 5;
    l.to = 40;
    l.measured = truth[l.from].inverse() * truth[l.to];
    l.measured.translation() += Vector3d(0.0, wrong_m, 0.0);
    l.information = edge_information(0.05, 0.05 / 20.0);
    w.add_loop(l);
    REQUIRE(w.solve(1, 0, 100).usable);
    const std::vector<pl::Pose> wrecked = poses(w);
    INFO("a wrong closure " << wrong_m << " m off: " << rms(wrecked, truth) << " m against the closed graph's " << closed_rms);
    CHECK(std::abs(rms(wrecked, truth) - closed_rms) < 0.1);
  }
}

TEST_CASE("loop detector: the revisit is found and verified, a wrong place and an inconsistent fit are not taken", "[loop]") {
  const std::vector<Eigen::Vector3f> world = town(3);
  std::vector<pl::Pose> truth;
  for (double s = 0.0; s <= kDrive_m; s += 5.0) truth.push_back(lap(s));
  const std::vector<pl::Pose> odometry = drifting(truth, 0.2);
  pl::PipelineConfig cfg;
  const pl::PoseGraph g = graph_of(odometry);

  pl::LoopDetector detector(cfg.backend, cfg.mapping);
  const std::size_t back = static_cast<std::size_t>(kLap_m / 5.0) + 4;  // 20 m into the second lap
  for (std::size_t i = 0; i <= back; ++i) {
    detector.add(i, kT0 + static_cast<std::int64_t>(i) * 500'000'000, 5.0 * static_cast<double>(i), std::numeric_limits<double>::infinity(),
                 *seen(world, truth[i]), Vector3d::UnitZ());
    if (i < 100) {
      // Before the lap comes back (from 500 m on, the start 20 m ahead): no candidate among the
      // keyframes just driven past.
      const auto early = detector.candidates(g);
      for (const auto& e : early) UNSCOPED_INFO("keyframe " << i << ": candidate " << e.keyframe << " descriptor " << e.from_descriptor << " " << e.descriptor_distance);
      CHECK(early.empty());
    }
  }
  const std::vector<pl::LoopCandidate> found = detector.candidates(g);
  REQUIRE(!found.empty());
  const pl::LoopCandidate& c = found.front();
  INFO("candidate " << c.keyframe << " (descriptor " << c.from_descriptor << "), sigma " << c.sigma_m << " m, search " << c.radius_m << " m");
  CHECK(c.keyframe >= 2);
  CHECK(c.keyframe <= 6);
  const auto verdict = detector.verify(c, g);
  REQUIRE(std::holds_alternative<pl::LoopClosure>(verdict));
  const pl::LoopClosure& l = std::get<pl::LoopClosure>(verdict);
  const pl::Pose expected = truth[l.from].inverse() * truth[l.to];
  const pl::Pose error = expected.inverse() * l.T_from_to;
  INFO("closure " << l.from << " -> " << l.to << ": overlap " << l.overlap << ", residual " << l.residual_m << " m, error "
                  << error.translation().norm() << " m, " << Eigen::AngleAxisd(error.linear()).angle() / kDeg << " deg; the graph had it "
                  << l.offset_m << " m off");
  CHECK(l.to == back);
  CHECK(error.translation().norm() < 0.1);
  CHECK(Eigen::AngleAxisd(error.linear()).angle() / kDeg < 0.3);
  CHECK(l.offset_m > 1.0);  // the drift it corrects

  // The far side of the block (another street) as the candidate, guessed as if it were here.
  pl::LoopCandidate wrong = c;
  wrong.keyframe = 50;
  wrong.guess = pl::Pose::Identity();
  wrong.radius_m = 4.0;
  const auto w = detector.verify(wrong, g);
  REQUIRE(std::holds_alternative<pl::LoopRejection>(w));
  CHECK(std::get<pl::LoopRejection>(w) == pl::LoopRejection::fit);

  // The points kept at 1 cm, 6 bytes each, and a descriptor of 20 x 60 cells and its two keys
  // (5,120 bytes) per keyframe, all of them within the budget.
  CHECK(detector.forgotten() == 0);
  const std::size_t descriptors = detector.size() * (20 * 60 + 20 + 60) * sizeof(float);
  REQUIRE(detector.bytes() > descriptors);
  CHECK((detector.bytes() - descriptors) % 6 == 0);
  CHECK(detector.bytes() - descriptors > 1000 * 6 * detector.size());

  // A budget of a tenth of that: the oldest keyframes let their points go, and the lap's start
  // is no candidate any more.
  pl::PipelineConfig small = cfg;
  small.backend.loop_memory_mb = static_cast<double>(detector.bytes()) * 1e-6 / 10.0;
  pl::LoopDetector forgetful(small.backend, small.mapping);
  for (std::size_t i = 0; i <= back; ++i) {
    forgetful.add(i, kT0 + static_cast<std::int64_t>(i) * 500'000'000, 5.0 * static_cast<double>(i), std::numeric_limits<double>::infinity(),
                  *seen(world, truth[i]), Vector3d::UnitZ());
  }
  INFO("kept " << forgetful.bytes() << " bytes of " << detector.bytes() << ", " << forgetful.forgotten() << " keyframes let go");
  CHECK(static_cast<double>(forgetful.bytes()) <= small.backend.loop_memory_mb * 1e6);
  CHECK(forgetful.forgotten() > back / 2);
  for (const auto& f : forgetful.candidates(g)) CHECK(f.keyframe >= forgetful.forgotten());

  // The right place, but the graph claims to know better than the fit: inconsistent.
  pl::LoopCandidate sure = c;
  sure.sigma_m = 0.1;
  const auto s = detector.verify(sure, g);
  REQUIRE(std::holds_alternative<pl::LoopRejection>(s));
  CHECK(std::get<pl::LoopRejection>(s) == pl::LoopRejection::inconsistent);
}

TEST_CASE("back end: loop closure takes a drifting lap back to its shape, and off it leaves the odometry", "[loop]") {
  const std::vector<Eigen::Vector3f> world = town(5);
  // Sweeps every metre (10 m/s at 10 Hz).
  std::vector<pl::Pose> truth;
  for (double s = 0.0; s <= kDrive_m; s += 1.0) truth.push_back(lap(s));
  const std::vector<pl::Pose> odometry = drifting(truth, 0.2);
  auto run = [&](bool closure, pl::BackendStats& stats) {
    pl::PipelineConfig cfg;
    cfg.backend.loop_closure = closure;
    return closed_lap(cfg, world, truth, odometry, stats);
  };
  pl::BackendStats off_stats, on_stats;
  const std::vector<pl::Pose> off = run(false, off_stats);
  const std::vector<pl::Pose> on = run(true, on_stats);
  const double open = rms(odometry, truth), closed = rms(on, truth);
  INFO("odometry " << open << " m, closed " << closed << " m; candidates " << on_stats.loop_candidates << ", closures " << on_stats.loop_closures
                   << ", rejected " << on_stats.loop_rejected[0] << " + " << on_stats.loop_rejected[1]);
  CHECK(off_stats.loop_candidates == 0);
  for (std::size_t i = 0; i < off.size(); ++i) REQUIRE(off[i].matrix() == odometry[i].matrix());  // to the bit: nothing moved
  CHECK(on_stats.loop_closures >= 3);
  CHECK(on_stats.loop_rejected[1] == 0);
  CHECK(closed < open / 3.0);
}

TEST_CASE("back end: a tilt the odometry took in the map's first metres is put back there by the closures, not spread over the lap", "[loop]") {
  // The odometry exact but for a pitch of 0.8 degrees taken at its third metre (what the
  // simulator's drives show as the vehicle pulls away against a map seen from one place): the
  // rest of the lap is that much tilted about there, its far side 2.2 m out in height. The
  // closures to the lap's first keyframe measure the tilt (a part of it: the map they are
  // verified against holds the keyframes after it too, 0.2-0.5 degrees are left in them); with
  // the young map's tilt sigma (backend.young_map_tilt_deg) the graph undoes it where it was
  // taken, without it the closures bend the lap to spread it: 0.51 against 1.08 m measured, the
  // odometry 1.31 m.
  const std::vector<Eigen::Vector3f> world = town(5);
  std::vector<pl::Pose> truth, odometry;
  pl::Pose tilt = pl::Pose::Identity();
  tilt.linear() = Eigen::AngleAxisd(-0.8 * kDeg, Vector3d::UnitY()).toRotationMatrix();
  for (double s = 0.0; s <= kDrive_m; s += 1.0) {
    truth.push_back(lap(s));
    odometry.push_back(s < 3.0 ? truth.back() : truth[2] * tilt * truth[2].inverse() * truth.back());
  }
  auto run = [&](double young_tilt_deg, pl::BackendStats& stats) {
    pl::PipelineConfig cfg;
    cfg.backend.young_map_tilt_deg = young_tilt_deg;
    return closed_lap(cfg, world, truth, odometry, stats);
  };
  pl::BackendStats young_stats, spread_stats;
  REQUIRE(pl::PipelineConfig{}.backend.young_map_tilt_deg == 1.0);  // the default
  const double open = rms(odometry, truth);
  const double young = rms(run(1.0, young_stats), truth), spread = rms(run(0.0, spread_stats), truth);
  INFO("odometry " << open << " m; closed with the young map's tilt " << young << " m (" << young_stats.loop_closures << " closures), without "
                   << spread << " m (" << spread_stats.loop_closures << ")");
  REQUIRE(young_stats.loop_closures >= 3);
  REQUIRE(spread_stats.loop_closures >= 3);
  CHECK(open > 1.0);
  CHECK(young < 0.5 * open);
  CHECK(young < 0.6 * spread);
}

TEST_CASE("back end: a continued map closes loops against the keyframes stored with it", "[loop]") {
  // The first run drove the lap's first 150 m with an exact odometry and kept its keyframes (as
  // the map stores them). The second starts 200 m into the lap, where that map has it, and
  // drives on round it with a drifting odometry to 70 m past the start: it never comes back to
  // a place of its own, only into the first run's streets.
  const std::vector<Eigen::Vector3f> world = town(5);
  std::vector<pl::Pose> first;
  for (double s = 0.0; s <= 150.0; s += 1.0) first.push_back(lap(s));
  pl::PipelineConfig cfg;
  pl::BackendStats first_stats;
  std::vector<pl::KeptKeyframe> kept;
  closed_lap(cfg, world, first, first, first_stats, {}, &kept);
  REQUIRE(kept.size() >= 25);  // every 5 m
  for (const auto& k : kept) {
    // The sweep numbered and the odometry's pose at it.
    REQUIRE(k.sweep < first.size());
    CHECK(k.stamp_ns == kT0 + static_cast<std::int64_t>(k.sweep) * 100'000'000);
    CHECK((k.pose.matrix() - first[k.sweep].matrix()).cwiseAbs().maxCoeff() < 1e-12);
    CHECK(k.points.size() > 500);
  }
  std::vector<pl::Pose> truth;
  for (double s = 200.0; s <= kDrive_m; s += 1.0) truth.push_back(lap(s));
  const std::vector<pl::Pose> odometry = drifting(truth, 0.3);
  // The second run's last 70 m, in the first run's streets.
  const auto tail_rms = [&](const std::vector<pl::Pose>& est) {
    const std::size_t from = truth.size() - 70;
    return rms(std::vector<pl::Pose>(est.begin() + static_cast<std::ptrdiff_t>(from), est.end()),
               std::vector<pl::Pose>(truth.begin() + static_cast<std::ptrdiff_t>(from), truth.end()));
  };
  pl::BackendStats alone_stats, tied_stats;
  const std::vector<pl::Pose> alone = closed_lap(cfg, world, truth, odometry, alone_stats);
  std::vector<pl::KeptKeyframe> second_kept;
  std::vector<pl::Pose> live;
  const std::vector<pl::Pose> tied = closed_lap(cfg, world, truth, odometry, tied_stats, kept, &second_kept, &live);
  INFO("odometry " << rms(odometry, truth) << " m (last 70 m " << tail_rms(odometry) << "), with the stored keyframes " << rms(tied, truth)
                   << " m (" << tail_rms(tied) << "); candidates " << tied_stats.loop_candidates << ", closures to the map "
                   << tied_stats.map_closures << ", rejected " << tied_stats.loop_rejected[0] << " + " << tied_stats.loop_rejected[1]);
  CHECK(alone_stats.loop_closures == 0);
  CHECK(alone_stats.map_closures == 0);
  for (std::size_t i = 0; i < alone.size(); ++i) REQUIRE(alone[i].matrix() == odometry[i].matrix());
  CHECK(tied_stats.loop_stored == kept.size());
  CHECK(tied_stats.loop_closures == 0);
  CHECK(tied_stats.map_closures >= 3);
  CHECK(tied_stats.loop_rejected[1] == 0);
  CHECK(tail_rms(odometry) > 1.0);
  CHECK(tail_rms(tied) < tail_rms(odometry) / 5.0);
  INFO("before the final solve: last 70 m " << tail_rms(live) << " m");
  CHECK(tail_rms(live) < tail_rms(odometry) / 5.0);
  CHECK(rms(tied, truth) < rms(odometry, truth) / 2.0);

  // The second run's keyframes handed out for the map: none where the map stores one already.
  CHECK(second_kept.size() + 10 < tied_stats.loop_keyframes);
  CHECK(second_kept.size() > 40);
  for (const auto& k : second_kept) {
    double nearest = 1e9;
    for (const auto& f : kept) nearest = std::min(nearest, (f.pose.translation() - tied[k.sweep].translation()).norm());
    CHECK(nearest > 2.0);
  }
  // A back end not asked to hand them out keeps none for it.
  pl::BackendStats quiet_stats;
  std::vector<pl::KeptKeyframe> none{kept.front()};
  {
    pl::Backend b(cfg, false);
    for (std::size_t i = 0; i < 200; ++i) {
      pl::SweepResult r;
      r.index = i;
      r.stamp_ns = kT0 + static_cast<std::int64_t>(i) * 100'000'000;
      r.pose = first[std::min<std::size_t>(i, first.size() - 1)];
      r.registered = true;
      r.icp.converged = true;
      r.icp.information = 1e6 * pl::Matrix6d::Identity();
      r.cloud = seen(world, r.pose);
      b.add_sweep(r);
    }
    b.finish();
    CHECK(b.stats().loop_keyframes > 20);
    none = b.take_kept_keyframes();
  }
  CHECK(none.empty());

  // The stored keyframes take at most half of loop_memory_mb: beyond it the oldest are left out
  // (the first run's start), and the newest still tie the drive's start.
  pl::PipelineConfig small = cfg;
  double stored_bytes = 0.0;
  for (const auto& k : kept) stored_bytes += static_cast<double>(k.points.size() * 6 + (20 * 60 + 20 + 60) * 4);
  small.backend.loop_memory_mb = 2.0 * 1e-6 * stored_bytes / 3.0;  // room for a third of them
  pl::BackendStats small_stats;
  closed_lap(small, world, truth, odometry, small_stats, kept);
  INFO("kept " << small_stats.loop_stored << ", left out " << small_stats.loop_stored_left_out << "; closures to the map " << small_stats.map_closures);
  CHECK(small_stats.loop_stored + small_stats.loop_stored_left_out == kept.size());
  CHECK(small_stats.loop_stored_left_out > kept.size() / 3);
  CHECK(small_stats.loop_stored > 3);
}
