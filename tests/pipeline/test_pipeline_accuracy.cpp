// The pipeline on real data and on the long simulated drive: accuracy against ground truth, and
// every real capture run through without an exception, a NaN or a jump the vehicle cannot make.
#include <algorithm>
#include <vector>
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <functional>
#include <fstream>
#include <iomanip>

#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "pceslam/drivers/capture_edit.hpp"
#include "pceslam/eval/trajectory.hpp"
#include "pceslam/pipeline/odometry.hpp"
#include "pceslam/run/feed.hpp"
#include "pceslam/sim/drive.hpp"
#include "support/support.hpp"

namespace pl = pceslam::pipeline;
namespace ev = pceslam::eval;
using pceslam::test::require_pinned;
using pceslam::test::shared_data;

namespace {

struct Run {
  ev::Trajectory trajectory;
  std::size_t lost = 0, relocalised = 0, bridged = 0, restarted = 0;
  double restarted_t = 0.0;  ///< when the track last restarted (s)
  std::size_t converged_while_lost = 0;  ///< sweeps flagged converged though lost (must stay 0)
  double worst_step_m = 0.0, worst_turn_deg = 0.0;  ///< per second of input time
  double least_paired = 1.0;  ///< the smallest share of a registration's points paired with the map
  std::size_t motion_told_wrong = 0;  ///< sweeps whose motion (velocity) the pose sink got differently from the result
  double distance_m = 0.0;            ///< the motions' lengths summed
  std::size_t sweeps = 0;
  std::vector<bool> still;            ///< per sweep: held at its resting pose (standstill)
};

/// The pipeline over `input` (a feed spec) with its default configuration for that input (or
/// `variant`'s changes of it); `edit` (if given) changes each sweep before it is processed;
/// `behind`: every sweep processed as a daemon behind its input would (Odometry::set_behind).
Run run_pipeline(const std::string& input, const std::function<void(pceslam::drivers::Sweep&)>& edit = {},
                 const std::function<void(pl::PipelineConfig&)>& variant = {}, bool behind = false) {
  auto feed = pceslam::run::open_feed(input);
  pl::PipelineConfig cfg;
  if (feed->compensated()) cfg.deskew = pl::Deskew::none;
  if (variant) variant(cfg);
  std::unique_ptr<pl::Odometry> odo;
  Run out;
  pceslam::drivers::Sweep s;
  double decode_ms = 0;
  while (feed->next(s, decode_ms)) {
    if (!odo) odo = std::make_unique<pl::Odometry>(cfg, feed->rings(s));
    if (edit) edit(s);
    odo->set_behind(behind);
    pl::Pose told = pl::Pose::Identity();  // the motion as the pose sink saw it, before the map update
    const auto r = odo->process(s, [&](const pl::SweepResult& early) { told = early.motion; });
    if (!told.isApprox(r.motion, 1e-12)) ++out.motion_told_wrong;
    out.distance_m += r.motion.translation().norm();
    if (r.registered && r.source_points > 0) {
      out.least_paired = std::min(out.least_paired, static_cast<double>(r.icp.correspondences) / static_cast<double>(r.source_points));
    }
    REQUIRE(r.pose.matrix().allFinite());
    const double t = static_cast<double>(r.stamp_ns) * 1e-9;
    if (!out.trajectory.empty()) {
      const auto& prev = out.trajectory.back();
      const double dt = std::max(t - prev.t, 0.05);
      const pl::Pose d = prev.pose.inverse() * r.pose;
      out.worst_step_m = std::max(out.worst_step_m, d.translation().norm() / dt);
      out.worst_turn_deg = std::max(out.worst_turn_deg, Eigen::AngleAxisd(d.linear()).angle() * 180.0 / M_PI / dt);
    }
    out.trajectory.push_back({t, r.pose});
    out.still.push_back(r.still);
    ++out.sweeps;
    out.lost += r.track == pl::Track::lost ? 1 : 0;
    out.relocalised += r.track == pl::Track::relocalised ? 1 : 0;
    out.bridged += r.track == pl::Track::bridged ? 1 : 0;
    if (r.track == pl::Track::restarted) {
      ++out.restarted;
      out.restarted_t = t;
    }
    if (r.track == pl::Track::lost && r.converged()) ++out.converged_while_lost;
  }
  return out;
}

/// The demo drive (as tools/demo.sh makes it) and the pipeline's run on it without loss.
/// pceslam-run --out-loops's closures against the true sensor path: each closure's largest error
/// (m) against the truth's relative pose of its two keyframes, and how many are false (more than
/// 1 m off: another place).
struct ClosureCheck {
  std::size_t closures = 0, false_closures = 0;
  double worst_m = 0.0;
};
ClosureCheck check_closures(const std::filesystem::path& csv, const ev::Trajectory& truth) {
  ClosureCheck c;
  std::ifstream in(csv);
  std::string line;
  REQUIRE(std::getline(in, line));  // the header
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::stringstream ss(line);
    for (std::string field; std::getline(ss, field, ',');) v.push_back(std::stod(field));
    REQUIRE(v.size() == 12);
    const auto a = ev::interpolate(truth, v[0]), b = ev::interpolate(truth, v[1]);
    REQUIRE(a);
    REQUIRE(b);
    Eigen::Isometry3d measured = Eigen::Isometry3d::Identity();
    measured.linear() = Eigen::Quaterniond(v[8], v[5], v[6], v[7]).normalized().toRotationMatrix();
    measured.translation() = Eigen::Vector3d(v[2], v[3], v[4]);
    const double error = ((a->inverse() * *b).inverse() * measured).translation().norm();
    ++c.closures;
    c.worst_m = std::max(c.worst_m, error);
    if (error > 1.0) ++c.false_closures;
  }
  return c;
}

/// A key's value in a program's key=value output.
double output_key(const std::string& out, const std::string& name) {
  const auto at = out.find("\n" + name + "=");
  REQUIRE(at != std::string::npos);
  return std::stod(out.substr(at + name.size() + 2));
}

struct LossDrive {
  std::filesystem::path dir;
  ev::Trajectory truth;
  Run clean;
  double clean_ate = 0.0;
};
LossDrive loss_drive(const std::string& name) {
  LossDrive d;
  d.dir = pceslam::test::scratch_dir(name);
  pceslam::sim::Drive(*pceslam::sim::scenario_defaults("demo")).write(d.dir);
  d.truth = ev::read_trajectory(d.dir / "groundtruth.tum");
  d.clean = run_pipeline("pcap:" + (d.dir / "drive.pcap").string());
  d.clean_ate = ev::evaluate(ev::associate(d.clean.trajectory, d.truth, false)).ate_rmse_m;
  INFO("loss-free ATE " << d.clean_ate << " m");
  REQUIRE(d.clean_ate < 0.05);
  return d;
}

/// A loss drive's copy with `loss` (pceslam-bench lossy's syntax) applied, through the pipeline.
struct LossyRun {
  Run run;
  double ate_m = 0.0;
  std::string what;  ///< for INFO
};
LossyRun run_lossy(const LossDrive& d, const std::string& loss, bool behind = false) {
  const auto lossy = d.dir / "lossy.pcap";
  const auto st = pceslam::drivers::remove_packets(d.dir / "drive.pcap", lossy, pceslam::drivers::parse_packet_loss(loss));
  LossyRun out{run_pipeline("pcap:" + lossy.string(), {}, {}, behind), 0.0, {}};
  out.ate_m = ev::evaluate(ev::associate(out.run.trajectory, d.truth, false)).ate_rmse_m;
  std::ostringstream what;
  what << loss << ": " << st.data_removed << " of " << st.data_packets << " data packets removed, " << out.run.sweeps
       << " sweeps, ATE " << out.ate_m << " m, bridged " << out.run.bridged << ", relocalised " << out.run.relocalised << ", lost "
       << out.run.lost;
  out.what = what.str();
  return out;
}

}  // namespace

TEST_CASE("KITTI snippets: ATE against the official ground truth", "[pipeline][regression][kitti]") {
  const auto root = shared_data("kitti-odometry-frames");
  const auto calib = shared_data("kitti-odometry-groundtruth") / "velo_to_cam_Tr.txt";
  require_pinned(root / "MANIFEST.txt", "570860dda66219500a6b12c70c39b8ff2feba9f7c21a6eb51403105149f393da");
  require_pinned(calib, "de4dcbadeaeeeaf1d7b4abc8fd0fbcb7f3949fe2ea3b142c8cf5520689186196");
  struct Case {
    const char* seq;
    const char* gt_sha256;
    double max_ate_m;  ///< measured (BENCHMARK.md) plus a margin
  };
  // 00: the official ground truth moves exactly 8.294 m/s for frames 0-13 (to 1 mm/s; every other
  // sequence's speed varies from frame to frame), while the scans align best at 6.6 m/s rising to
  // 7.8 m/s by frame 9 (3,241 forward-facing points of frames 0-1 fit better at 0.69 m than at
  // the ground truth's 0.86 m, 146 the other way): the ground truth holds a constant speed there
  // and we cannot match it (0.34 m; BENCHMARK.md). The others: measured plus a margin.
  const Case cases[] = {{"00", "c87759fb364817f484fce3435208f47ac2c0e166a892ecdf08d28e343bd40a70", 0.38}, {"01", "f562cd84177032fff49d9beaf3a3e522ddd64ff01df18cad1391152ddefd44ab", 0.03}, {"04", "eda75b15e052aef486467c0d160c731e9e6d92356152c56dfcaf8f4ecf60f000", 0.04},
                        {"07", "43d5fc2c1c371284aff2053ef95e744effcb3e5e37fe41ae3e043b2e0879c5db", 0.008}, {"10", "16d84a98f552c15232c3ceef8ea01e694de201e3145c592a91096724495a6131", 0.02}};
  double sum_others = 0;
  for (const auto& c : cases) {
    const auto dir = root / "sequences" / c.seq;
    require_pinned(dir / "poses_gt_first10.txt", c.gt_sha256);
    const auto run = run_pipeline("kitti:" + dir.string());
    REQUIRE(run.sweeps == 10);
    // Ground truth in the camera frame, one pose per scan; ours at each scan's end.
    auto ref = ev::camera_to_velodyne(ev::read_trajectory(dir / "poses_gt_first10.txt"), ev::read_kitti_calib(calib, c.seq));
    ev::Trajectory est = run.trajectory;
    for (std::size_t i = 0; i < est.size(); ++i) est[i].t = static_cast<double>(i);
    for (std::size_t i = 0; i < ref.size(); ++i) ref[i].t = static_cast<double>(i);
    const auto m = ev::evaluate(ev::associate(est, ref, false));
    INFO("KITTI " << c.seq << ": ATE " << m.ate_rmse_m << " m over " << m.length_m << " m");
    CHECK(m.poses == 10);
    CHECK(m.ate_rmse_m < c.max_ate_m);
    if (std::string(c.seq) != "00") sum_others += m.ate_rmse_m;
  }
  CHECK(sum_others / 4.0 < 0.02);  // 0.017 measured
}

TEST_CASE("every real VLP-16 and HDL-32E capture runs through the pipeline, as far as its GPS says it moved", "[pipeline][regression][captures]") {
  struct Capture {
    const char* path;
    const char* sha256;
    double gps_speed_mps;        ///< the speed over ground its $GPRMC sentences give (SOURCE.md); < 0: none or too short to say
    double max_displacement_m;   ///< first to last pose, at most (a stationary sensor's oracle, else this run's figure pinned)
  };
  // gps_speed: the sentences' knots x 0.5144. Stationary by GPS: mrpt's VLP-16 (0.034 kn);
  // monterey's two fixes (0.0 kn, the same position to 0.2 m, 1 s apart) come before the car
  // pulls away at its ninth sweep: ours 0.47 m and KISS-ICP 0.44 m from there, both along the
  // road, hence its bound. The others' motion is unknown: their figures, pinned (0.064 m, 0.131
  // m, 0.020 m measured on 2026-12-17).
  const Capture captures[] = {
      {"velodyne-mrpt-testdata/sample_velodyne_vlp16_gps.pcap", "d5fbb7373aba06181e9085698598c3f05a376dbacc53a68f829feb68a0209a6a", 0.017, 0.02},
      {"velodyne-mrpt-testdata/sample_velodyne_hdl32.pcap", "53f747b324450961fc7107883b6747933b269d24bc3bdbcf8f238d164a83b242", -1, 0.15},
      {"velodyne-opendavinci-vlp16-downtown/sampleShort.pcap", "8450c1c62d9a8bd7b97f3a42a59d0b4287bafafe7efba16ac0a065eb47412397", 5.30, 10},
      {"velodyne-opendavinci-vlp16-downtown/sampleShort.trimmed.pcap", "bd0c2e148ce35e918d2ef1cc4f5f7572af14197ad3d4fe7a9e7af1212a7aee8d", 5.30, 10},
      {"velodyne-rust-lidar-utils/velodyne_vlp16.pcap", "285e6408802ff628cf60fcfe17f05357519a7c84e68c94b9c292ee1251071916", -1, 0},
      {"velodyne-rust-lidar-utils/velodyne_example.pcap", "34632486672291e45052c9e89a4fea880d09f29e6ef8cabc455cc4bdacdf87ff", -1, 0},
      {"velodyne-rust-lidar-utils/hdl32_example.pcap", "5a64aff7ed6981b530cc86f5e847f0c2b8a4a680d44784b4a591a964ee07a93e", 15.0, 20},
      {"velodyne-rust-lidar-utils/velodyne_vlp32__actually_hdl32e.pcap", "1ecbd133a86f266bf0678e0d8aa557fcf082af56e5453457b36d5b6b965c45b8", -1, 0},
      {"velodyne-veloview-testdata/vlp-16-test-90deg-1-50-frames.pcap", "a38739e33308fb6e5344a29cb117552dbd1477127a773e9010910b53d2645d8b", -1, 0.2},
      {"velodyne-veloview-testdata/monterey-first-100-packets.pcap", "65fd6d3d282aa9c1eb13f04e58133b5137479bf0449277aae29cda9287f08a12", -1, 0.6},
      {"velodyne-nebula-vlp16-dual/vlp16_dual_from_db3.pcap", "b6316db3da5bef9ede229d397a66d9a54ebfa00f816b91536b071fbcb6aefee0", -1, 0.05},
  };
  for (const auto& c : captures) {
    const auto path = shared_data(c.path);
    INFO(c.path);
    require_pinned(path, c.sha256);
    Run run;
    REQUIRE_NOTHROW(run = run_pipeline("pcap:" + path.string()));
    INFO("sweeps " << run.sweeps << ", worst " << run.worst_step_m << " m/s, " << run.worst_turn_deg << " deg/s");
    // A road vehicle: at most 50 m/s and 180 deg/s.
    CHECK(run.worst_step_m < 50.0);
    CHECK(run.worst_turn_deg < 180.0);
    if (c.max_displacement_m == 0.0) {
      CHECK(run.trajectory.size() < 2);  // a rotation or less: no motion to measure
      continue;
    }
    REQUIRE(run.trajectory.size() >= 2);
    const auto& first = run.trajectory.front();
    const auto& last = run.trajectory.back();
    const double moved = (last.pose.translation() - first.pose.translation()).norm();
    const double speed = moved / (last.t - first.t);
    INFO("moved " << moved << " m in " << last.t - first.t << " s: " << speed << " m/s, GPS " << c.gps_speed_mps << " m/s");
    CHECK(moved <= c.max_displacement_m);
    // 6.00 and 15.5 m/s measured (5.55 and 15.2 while ICP deskewed with the motion from the last
    // pose). Over opendavinci's three sweeps the first, mapped as measured, holds a standing
    // start's distortion: KISS-ICP 7.0 m/s on the same sweeps.
    if (c.gps_speed_mps > 1.0) CHECK(std::abs(speed - c.gps_speed_mps) < 0.15 * c.gps_speed_mps);
  }
}

namespace {

/// The median of `v` (which it sorts).
double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

TEST_CASE("a sensor standing still stays still: the VeloView capture with a car passing", "[pipeline][standstill][accuracy]") {
  // 5 s of a VLP-16 on a tripod (SOURCE.md), with something moving beside it from about the
  // 37th sweep. Each registration alone is 4-6 mm and 0.04-0.08 degrees uncertain (250 pairs):
  // without standstill the poses wander by that much per sweep.
  const auto path = shared_data("velodyne-veloview-testdata/vlp-16-test-90deg-1-50-frames.pcap");
  require_pinned(path, "a38739e33308fb6e5344a29cb117552dbd1477127a773e9010910b53d2645d8b");
  auto per_sweep = [](const Run& run) {
    std::vector<double> mm, deg;
    for (std::size_t i = 1; i < run.trajectory.size(); ++i) {
      const pl::Pose d = run.trajectory[i - 1].pose.inverse() * run.trajectory[i].pose;
      mm.push_back(1000.0 * d.translation().norm());
      deg.push_back(Eigen::AngleAxisd(d.linear()).angle() * 180.0 / M_PI);
    }
    return std::pair{median(mm), median(deg)};
  };
  const Run held = run_pipeline("pcap:" + path.string());
  const Run free = run_pipeline("pcap:" + path.string(), {}, [](pl::PipelineConfig& c) { c.standstill.enabled = false; });
  REQUIRE(held.sweeps == 50);
  const auto [held_mm, held_deg] = per_sweep(held);
  const auto [free_mm, free_deg] = per_sweep(free);
  const auto still = static_cast<std::size_t>(std::count(held.still.begin(), held.still.end(), true));
  INFO("median per sweep: held " << held_mm << " mm, " << held_deg << " deg (" << still << " sweeps held); free " << free_mm << " mm, "
                                 << free_deg << " deg");
  // The bound: below 1 mm and 0.02 degrees per sweep (5.0 mm and 0.040 deg free, 2026-12-17).
  CHECK(held_mm < 1.0);
  CHECK(held_deg < 0.02);
  CHECK(still >= 30);
  CHECK(free_mm > 2.0);
  // The whole capture: the passing car still pulls a few registrations beyond the test (0.11 m
  // and 0.25 deg end to end, against 0.12 m and 0.24 deg free), hence this run's figure pinned.
  const double moved = (held.trajectory.back().pose.translation() - held.trajectory.front().pose.translation()).norm();
  INFO("end to end " << moved << " m");
  CHECK(moved < 0.15);
}

TEST_CASE("urban-loop: 1 km without loop closure within the KITTI-metric targets", "[pipeline][sim][accuracy]") {
  const auto dir = pceslam::test::scratch_dir("pipeline-urban-loop");
  pceslam::sim::Drive(*pceslam::sim::scenario_defaults("urban-loop")).write(dir);
  const auto run = run_pipeline("pcap:" + (dir / "drive.pcap").string());
  const auto m = ev::evaluate(ev::associate(run.trajectory, ev::read_trajectory(dir / "groundtruth.tum"), false));
  INFO("ATE " << m.ate_rmse_m << " m over " << m.length_m << " m; KITTI " << m.kitti_trans_pct << " %, "
              << m.kitti_rot_deg_per_100m << " deg/100 m over " << m.kitti_segments << " segments");
  CHECK(m.length_m > 900.0);
  CHECK(m.kitti_segments > 100);
  CHECK(m.kitti_trans_pct < 0.5);
  CHECK(m.kitti_rot_deg_per_100m < 0.3);
  CHECK(m.ate_rmse_m < 0.5);
  // Held at a resting pose only while the car stands (at its stops: 40 sweeps held, at most
  // 0.023 m/s true speed, 2026-12-17).
  const auto truth = ev::read_trajectory(dir / "groundtruth.tum");
  std::size_t held = 0, held_moving = 0;
  for (std::size_t i = 1; i < run.trajectory.size(); ++i) {
    if (!run.still[i]) continue;
    ++held;
    const auto a = ev::interpolate(truth, run.trajectory[i - 1].t), b = ev::interpolate(truth, run.trajectory[i].t);
    REQUIRE((a && b));
    if ((b->translation() - a->translation()).norm() / (run.trajectory[i].t - run.trajectory[i - 1].t) > 0.05) ++held_moving;
  }
  INFO(held << " sweeps held still, " << held_moving << " of them moving");
  CHECK(held >= 10);
  CHECK(held_moving == 0);
}

TEST_CASE("the pipeline's variants on a simulated drive: the map searched on the pipeline thread, batch deskew, sweep-to-sweep", "[pipeline][sim][variants]") {
  // The variants side by side through one drive (small_gicp's practice): the local map searched
  // synchronously gives the same trajectory bit for bit; the others stay accurate (on the 60 s
  // demo drive, 2026-12-17: continuous 0.032 m, batch 0.059, sweep-to-sweep 0.038, both 0.036).
  const auto dir = pceslam::test::scratch_dir("pipeline-variants");
  auto sim = *pceslam::sim::scenario_defaults("demo");
  sim.duration_s = 25.0;
  pceslam::sim::Drive(sim).write(dir);
  const auto truth = ev::read_trajectory(dir / "groundtruth.tum");
  const std::string input = "pcap:" + (dir / "drive.pcap").string();
  const auto base = run_pipeline(input);
  const double base_ate = ev::evaluate(ev::associate(base.trajectory, truth, false)).ate_rmse_m;
  INFO("continuous deskew, map searched on its own thread: ATE " << base_ate << " m");
  REQUIRE(base.sweeps > 200);
  CHECK(base_ate < 0.05);
  // The pose sink (pceslamd's publisher) gets each sweep's motion, its velocity, as the result has it.
  CHECK(base.motion_told_wrong == 0);
  CHECK(base.distance_m > 100.0);
  const auto sync = run_pipeline(input, {}, [](pl::PipelineConfig& c) { c.mapping.async_search = false; });
  REQUIRE(sync.trajectory.size() == base.trajectory.size());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < sync.trajectory.size(); ++i) {
    if (sync.trajectory[i].pose.matrix() != base.trajectory[i].pose.matrix()) ++differ;
  }
  CHECK(differ == 0);
  struct Variant {
    const char* name;
    pl::Deskew deskew;
    bool sweep_to_sweep;
  };
  for (const Variant v : {Variant{"batch deskew", pl::Deskew::batch, false}, Variant{"sweep-to-sweep prediction", pl::Deskew::continuous, true},
                          Variant{"batch deskew with each ring batch's sweep-to-sweep motion", pl::Deskew::batch, true}}) {
    const auto run = run_pipeline(input, {}, [&](pl::PipelineConfig& c) {
      c.deskew = v.deskew;
      c.sweep_to_sweep.enabled = v.sweep_to_sweep;
    });
    const double ate = ev::evaluate(ev::associate(run.trajectory, truth, false)).ate_rmse_m;
    INFO(v.name << ": ATE " << ate << " m, lost " << run.lost << ", relocalised " << run.relocalised);
    CHECK(run.sweeps == base.sweeps);
    CHECK(run.lost == 0);
    CHECK(ate < 3.0 * base_ate);
  }
}

TEST_CASE("lost data: a new map whose first sweep is cut short keeps its track", "[pipeline][sim][loss]") {
  const auto d = loss_drive("pipeline-loss-cut");
  const auto& [dir, truth, clean, clean_ate] = d;
  // A new map whose first sweep holds only its last third (pceslamd started mid-rotation, the
  // start of the sweep lost): the first registrations pair few of their points, a share below
  // the 0.4 a fixed floor once required; the track is kept, not searched for or lost.
  bool first = true;
  const auto run = run_pipeline("pcap:" + (dir / "drive.pcap").string(), [&](pceslam::drivers::Sweep& s) {
    if (!std::exchange(first, false)) return;
    const std::int64_t from = s.start_ns + (s.end_ns - s.start_ns) * 2 / 3;
    std::erase_if(s.points, [&](const pceslam::drivers::Point& p) { return p.stamp_ns < from; });
  });
  const auto m = ev::evaluate(ev::associate(run.trajectory, truth, false));
  INFO("first sweep cut to its last third: ATE " << m.ate_rmse_m << " m, least share paired " << run.least_paired << ", relocalised "
                                                 << run.relocalised << ", lost " << run.lost);
  CHECK(run.least_paired < 0.4);
  CHECK(run.lost == 0);
  CHECK(run.relocalised == 0);
  CHECK(m.ate_rmse_m < 2.0 * clean_ate);
}

TEST_CASE("lost data: after 30 s of silence, beyond the search's reach, the track restarts", "[pipeline][sim][loss]") {
  const auto d = loss_drive("pipeline-loss-restart");
  const auto& [dir, truth, clean, clean_ate] = d;
  // The sensor silent for 30 s: when data returns the vehicle may be farther from the dead
  // reckoning than any search reaches (it is, 40-50 m). The track is searched for, then
  // restarted from the dead-reckoned pose: the odometry goes on from there, as good as before
  // (before the restart: lost for all 99 sweeps to the end, 43.7 m ATE; with it the whole
  // drive's ATE is about the same, the restart pose's offset).
  const auto lossy = dir / "lossy-long.pcap";
  pceslam::drivers::remove_packets(dir / "drive.pcap", lossy, pceslam::drivers::parse_packet_loss("silence:30@20"));
  const auto run = run_pipeline("pcap:" + lossy.string());
  INFO("silence:30@20: " << run.sweeps << " sweeps, relocalised " << run.relocalised << ", lost " << run.lost << ", restarted "
                         << run.restarted << " at " << run.restarted_t);
  CHECK(run.restarted == 1);
  CHECK(run.lost < 20);  // one search in vain a second, then the restart
  CHECK(run.converged_while_lost == 0);
  ev::Trajectory after;
  for (const auto& p : run.trajectory) {
    if (p.t > run.restarted_t + 0.5) after.push_back(p);
  }
  REQUIRE(after.size() > 50);
  const auto m = ev::evaluate(ev::associate(after, truth, false));
  INFO("after the restart: " << after.size() << " sweeps over " << m.length_m << " m, ATE " << m.ate_rmse_m << " m");
  CHECK(m.ate_rmse_m < 2.0 * clean_ate);
}

TEST_CASE("one sweep in six, as a daemon that sheds load sees it: registered from the prediction, not searched for", "[pipeline][sim][loss]") {
  // 0.4 s of data removed every 0.6 s leaves one whole sweep in six, 0.5 s apart: the gaps a
  // pceslamd three times over its capacity makes itself. Each sweep after such a gap used to be
  // searched for (100-200 ms, which made the next gap longer); ICP from the prediction takes
  // them now, as accurately.
  const auto d = loss_drive("pipeline-one-in-six");
  const auto [run, ate_m, what] = run_lossy(d, "window:0.4/0.6");
  INFO(what);
  REQUIRE(run.sweeps > 60);
  CHECK(run.sweeps < d.clean.sweeps / 4);
  CHECK(run.lost == 0);
  CHECK(run.bridged >= run.sweeps * 9 / 10);  // registered across their gaps from the prediction
  CHECK(run.relocalised <= run.sweeps / 20);
  CHECK(ate_m < 3.0 * d.clean_ate);
}

TEST_CASE("one sweep in fifteen, gaps in the turns: a registration into the wrong basin is checked by a search", "[pipeline][sim][loss]") {
  // 1.3 s of data removed every 1.5 s: a turn begun within a gap leaves the prediction tens of
  // degrees off, ICP from it can settle in the wrong basin with residuals a few times the recent
  // ones, and the track never came back (ATE 35 m). A search around the prediction checks such
  // results now (TrackingConfig::doubt_error_ratio), and the lower residual is taken.
  const auto d = loss_drive("pipeline-one-in-fifteen");
  const auto [run, ate_m, what] = run_lossy(d, "window:1.3/1.5");
  INFO(what);
  REQUIRE(run.sweeps > 30);
  CHECK(run.lost == 0);
  CHECK(run.relocalised > 0);  // the check found better registrations
  CHECK(ate_m < 0.3);
  // Behind its input, the daemon does without the check (its time would make the next gap longer).
  const auto behind = run_lossy(d, "window:1.3/1.5", true);
  INFO("behind: " << behind.what);
  CHECK(behind.run.relocalised < run.relocalised);
}

TEST_CASE("lost data does not lose the track: the demo drive with packets removed", "[pipeline][sim][loss]") {
  // Copies of the demo drive with data removed as a network or a sensor would remove it; each
  // run within twice the loss-free ATE, no sweep lost (issue 16).
  const auto d = loss_drive("pipeline-loss");
  const auto& [dir, truth, clean, clean_ate] = d;
  CHECK(clean.lost == 0);
  CHECK(clean.relocalised == 0);
  struct Case {
    const char* loss;
    bool gaps;  ///< the loss leaves sweeps out (else it only thins them)
  };
  // 50 consecutive data packets every 2 s (two thirds of a sweep: 1-2 sweeps dropped; 3.7 m ATE
  // before the prediction was scaled to the time passed); 10 % at random; the sensor silent for
  // 5 s (8-15 m ATE over 10 s before, with no warning and poses flagged converged); all data of
  // 1 s every 20 s (the third gap in a turn: 13.8 m while the search ranked its candidates by
  // ICP's pairs). 10 s of silence is beyond the search's 12 m here: the car slows in it (31 m
  // driven where the speed before says 48 m); found only by luck before (a bad last sweep).
  const Case cases[] = {{"burst:50/2", true}, {"random:0.1", false}, {"silence:5@20", true}, {"window:1/20@10", true}};
  for (const auto& c : cases) {
    const auto lossy = dir / (std::string("lossy-") + c.loss[0] + ".pcap");
    const auto st = pceslam::drivers::remove_packets(dir / "drive.pcap", lossy, pceslam::drivers::parse_packet_loss(c.loss));
    const auto run = run_pipeline("pcap:" + lossy.string());
    const auto m = ev::evaluate(ev::associate(run.trajectory, truth, false));
    INFO(c.loss << ": " << st.data_removed << " of " << st.data_packets << " data packets removed, " << run.sweeps << " sweeps, ATE "
                << m.ate_rmse_m << " m, bridged " << run.bridged << ", relocalised " << run.relocalised << ", lost " << run.lost);
    CHECK(st.data_removed > 0);
    CHECK(m.ate_rmse_m < 2.0 * clean_ate);
    CHECK(run.converged_while_lost == 0);
    CHECK(run.lost == 0);  // every gap found again by its first search
    if (c.gaps) {
      CHECK(run.sweeps < clean.sweeps);
      CHECK(run.bridged + run.relocalised > 0);  // the gaps were seen and bridged or searched across
    }
  }
}

TEST_CASE("GPS fusion on urban-loop, as the road makes it: pceslam-run --out-enu against the true ENU path, no alignment", "[pipeline][sim][gps]") {
  const auto dir = pceslam::test::scratch_dir("pipeline-gps-fusion");
  auto sim = *pceslam::sim::scenario_defaults("urban-loop");
  REQUIRE_NOTHROW(pceslam::sim::apply_profile(sim, "real"));
  pceslam::sim::Drive(sim).write(dir);
  const std::string run = PCESLAM_BINARY_DIR "/tools/run/pceslam-run --quiet --input pcap:" + (dir / "drive.pcap").string();
  // The mount and the antenna as the simulated vehicle has them; the ENU frame the simulator's.
  std::ostringstream keys;
  keys << " --set sensor.mount_x_m=" << sim.sensor.mount_x_m << " --set sensor.mount_y_m=" << sim.sensor.mount_y_m
       << " --set sensor.mount_z_m=" << sim.sensor.mount_height_m << " --set sensor.mount_roll_deg=" << sim.sensor.mount_roll_deg
       << " --set sensor.mount_pitch_deg=" << sim.sensor.mount_pitch_deg << " --set sensor.mount_yaw_deg=" << sim.sensor.mount_yaw_deg
       << " --set gps.antenna_x_m=" << sim.gps.antenna_x_m << " --set gps.antenna_y_m=" << sim.gps.antenna_y_m
       << " --set gps.antenna_z_m=" << sim.gps.antenna_z_m << std::setprecision(10) << " --enu-origin " << sim.gps.origin_lat_deg << ','
       << sim.gps.origin_lon_deg << ',' << sim.gps.origin_alt_m;
  const auto out = [&](const char* name) { return (dir / name).string(); };
  const auto fused = pceslam::test::run_command(run + keys.str() + " --out " + out("o.tum") + " --out-final " + out("f.tum") + " --out-enu " +
                                                out("e.tum") + " --out-gps " + out("g.tum") + " --geo " + out("t.geojson") + " --plot-enu " +
                                                out("t.png") + " --out-live-enu " + out("l.tum"));
  INFO(fused.out);
  REQUIRE(fused.status == 0);
  CHECK(fused.out.find("georeferenced=1") != std::string::npos);
  const auto truth = ev::read_trajectory(dir / "groundtruth.tum");
  const auto enu = ev::evaluate(ev::associate(ev::read_trajectory(dir / "e.tum"), truth, false), false);
  const auto gps = ev::evaluate(ev::associate(ev::read_trajectory(dir / "g.tum"), ev::read_trajectory(dir / "groundtruth_antenna.csv"), false), false);
  INFO("ENU ATE " << enu.ate_rmse_m << " m (horizontal " << enu.ate_horizontal_rmse_m << "), GPS alone " << gps.ate_rmse_m << " m (horizontal "
                  << gps.ate_horizontal_rmse_m << ")");
  // 2026-12-21: 1.74 m against the fixes' 2.84 m (0.61; horizontal 1.64 / 2.17, the floor of
  // the correlated error over 140 s 1.30 m; BENCHMARK "GPS fusion").
  CHECK(gps.poses > 120);
  CHECK(enu.ate_rmse_m < 0.7 * gps.ate_rmse_m);
  CHECK(enu.ate_horizontal_rmse_m < 0.85 * gps.ate_horizontal_rmse_m);
  // The poses as published live (each with the correction known at its sweep, from the map's
  // placement after about 20 s on): 2.00 m against the fixes' 2.84 m; the final estimate, which
  // also has the fixes after each pose, is better still.
  const auto live = ev::evaluate(ev::associate(ev::read_trajectory(dir / "l.tum"), truth, false), false);
  INFO("live ATE " << live.ate_rmse_m << " m over " << live.poses << " poses");
  CHECK(live.poses > 1000);
  CHECK(live.ate_rmse_m < 0.85 * gps.ate_rmse_m);
  CHECK(enu.ate_rmse_m < live.ate_rmse_m);
  // GeoJSON a GIS opens: the trajectory (a pose per sweep) and the fixes, in WGS-84 near the origin.
  {
    std::ifstream in(dir / "t.geojson");
    const auto j = nlohmann::json::parse(in);
    REQUIRE(j["features"].size() == 2);
    CHECK(j["features"][0]["geometry"]["type"] == "LineString");
    CHECK(j["features"][0]["geometry"]["coordinates"].size() == ev::read_trajectory(dir / "e.tum").size());
    CHECK(j["features"][1]["geometry"]["coordinates"].size() == gps.poses);
    const double lon = j["features"][0]["geometry"]["coordinates"][0][0], lat = j["features"][0]["geometry"]["coordinates"][0][1];
    CHECK(std::abs(lat - sim.gps.origin_lat_deg) < 0.01);
    CHECK(std::abs(lon - sim.gps.origin_lon_deg) < 0.01);
    std::ifstream png(dir / "t.png", std::ios::binary);
    char magic[4] = {};
    png.read(magic, 4);
    CHECK(std::string(magic + 1, 3) == "PNG");
  }
  // The real-time poses are the odometry's, as without the back end.
  const auto odo = ev::evaluate(ev::associate(ev::read_trajectory(dir / "o.tum"), truth, false));
  CHECK(odo.ate_rmse_m < 0.5);

  // No fusion and no loop closure: the final estimate is the odometry's, and there is no ENU
  // frame to write. (With closures on, the closure at the lap's end moves it: "[loop]".)
  const auto off = pceslam::test::run_command(run + keys.str() + " --set gps.fusion=false --set backend.loop_closure=false --out " + out("o2.tum") + " --out-final " + out("f2.tum") +
                                              " --out-enu " + out("e2.tum") + " 2>&1");
  INFO(off.out);
  CHECK(off.status == 1);
  CHECK(off.out.find("--out-enu " + out("e2.tum") + ": not written") != std::string::npos);
  const auto o2 = ev::read_trajectory(dir / "o2.tum"), f2 = ev::read_trajectory(dir / "f2.tum");
  REQUIRE(o2.size() == f2.size());
  double worst = 0;
  for (std::size_t i = 0; i < o2.size(); ++i) worst = std::max(worst, (o2[i].pose.translation() - f2[i].pose.translation()).norm());
  CHECK(worst < 1e-5);

  // Loop closure alone (the default, without fixes): the lap comes back to its start at its end,
  // and the closures there take the final estimate closer to the truth than the odometry,
  // horizontally most (2026-12-24: 2 closures, ATE 0.449 -> 0.385 m, horizontal 0.080 -> 0.046 m).
  const auto loop = pceslam::test::run_command(run + keys.str() + " --set gps.fusion=false --out " + out("o3.tum") + " --out-final " + out("f3.tum") +
                                               " --out-loops " + out("loops.csv"));
  INFO(loop.out);
  REQUIRE(loop.status == 0);
  const auto key = [&](const std::string& name) { return output_key(loop.out, name); };
  CHECK(key("loop_closures") >= 1);
  const ClosureCheck closures = check_closures(dir / "loops.csv", truth);
  INFO("closures " << closures.closures << ", the worst " << closures.worst_m << " m off the truth");
  CHECK(static_cast<double>(closures.closures) == key("loop_closures"));
  CHECK(closures.worst_m < 0.3);
  CHECK(key("loop_candidates") == key("loop_closures") + key("loop_rejected"));  // each verified once
  const auto odo3 = ev::evaluate(ev::associate(ev::read_trajectory(dir / "o3.tum"), truth, false));
  const auto closed = ev::evaluate(ev::associate(ev::read_trajectory(dir / "f3.tum"), truth, false));
  INFO("odometry ATE " << odo3.ate_rmse_m << " m (horizontal " << odo3.ate_horizontal_rmse_m << "), loop-closed " << closed.ate_rmse_m << " m ("
                       << closed.ate_horizontal_rmse_m << ")");
  CHECK(closed.ate_rmse_m < odo3.ate_rmse_m);
  CHECK(closed.ate_horizontal_rmse_m < 0.8 * odo3.ate_horizontal_rmse_m);
}

TEST_CASE("GPS fusion on the real captures with fixes: decoded, paired or counted, and nothing moves", "[pipeline][regression][gps]") {
  // The captures with valid RMC (SOURCE.md): each under half a second, one or two epochs, too
  // short to place a map (20 fixes over 50 m): every fix is counted, and the final poses are the
  // odometry's to the bit, the parked one's (MRPT, 0.034 kn) as the moving ones'.
  struct Capture {
    const char* path;
    const char* sha256;
    const char* fixes;  ///< epochs (an epoch's sentences repeated in every position packet are one fix)
  };
  const Capture captures[] = {
      {"velodyne-mrpt-testdata/sample_velodyne_vlp16_gps.pcap", "d5fbb7373aba06181e9085698598c3f05a376dbacc53a68f829feb68a0209a6a", "1"},
      {"velodyne-opendavinci-vlp16-downtown/sampleShort.trimmed.pcap", "bd0c2e148ce35e918d2ef1cc4f5f7572af14197ad3d4fe7a9e7af1212a7aee8d", "1"},
      {"velodyne-rust-lidar-utils/hdl32_example.pcap", "5a64aff7ed6981b530cc86f5e847f0c2b8a4a680d44784b4a591a964ee07a93e", "2"},
  };
  for (const Capture& c : captures) {
    SECTION(c.path) {
      const auto path = pceslam::test::shared_data(c.path);
      pceslam::test::require_pinned(path, c.sha256);
      const auto dir = pceslam::test::scratch_dir("pipeline-gps-real");
      const auto r = pceslam::test::run_command(PCESLAM_BINARY_DIR "/tools/run/pceslam-run --quiet --input pcap:" + path.string() + " --out " +
                                                (dir / "o.tum").string() + " --out-final " + (dir / "f.tum").string() + " 2>&1");
      INFO(r.out);
      REQUIRE(r.status == 0);
      const auto summary = pceslam::test::parse_summary(r.out);
      const auto value = [&](const std::string& key) {
        REQUIRE(summary.count(key) == 1);
        return std::stoul(summary.at(key));
      };
      CHECK(value("gps_fixes") == std::stoul(c.fixes));
      const std::size_t counted = value("gps_used") + value("gps_rejected_low_quality") + value("gps_rejected_frozen") + value("gps_rejected_gated") +
                                  value("gps_rejected_unpaired") + value("gps_rejected_stale");
      CHECK(counted == value("gps_fixes"));
      // Their epochs are whole seconds at or before the first sweep's start: no odometry there.
      CHECK(value("gps_rejected_unpaired") == value("gps_fixes"));
      CHECK(value("georeferenced") == 0);
      const auto text = [](const std::filesystem::path& p) {
        std::ifstream in(p);
        std::ostringstream s;
        s << in.rdbuf();
        return s.str();
      };
      const std::string odometry = text(dir / "o.tum");
      CHECK(!odometry.empty());
      CHECK(text(dir / "f.tum") == odometry);
    }
  }
}

TEST_CASE("loop closure on repeated-streets: the identical district is proposed and rejected, no false closure", "[pipeline][sim][loop]") {
  // Two districts built alike side by side, driven one after the other: Scan Context finds the
  // twin of every street, and the graph, which knows it is 80 m and more away, rejects each.
  const auto dir = pceslam::test::scratch_dir("pipeline-loop-repeated");
  auto sim = *pceslam::sim::scenario_defaults("repeated-streets");
  REQUIRE_NOTHROW(pceslam::sim::apply_profile(sim, "real"));
  pceslam::sim::Drive(sim).write(dir);
  std::ostringstream keys;
  keys << " --set sensor.mount_x_m=" << sim.sensor.mount_x_m << " --set sensor.mount_y_m=" << sim.sensor.mount_y_m
       << " --set sensor.mount_z_m=" << sim.sensor.mount_height_m << " --set sensor.mount_roll_deg=" << sim.sensor.mount_roll_deg
       << " --set sensor.mount_pitch_deg=" << sim.sensor.mount_pitch_deg << " --set sensor.mount_yaw_deg=" << sim.sensor.mount_yaw_deg;
  const auto r = pceslam::test::run_command(PCESLAM_BINARY_DIR "/tools/run/pceslam-run --quiet --input pcap:" + (dir / "drive.pcap").string() + keys.str() +
                                            " --set gps.fusion=false --out-loops " + (dir / "loops.csv").string());
  INFO(r.out);
  REQUIRE(r.status == 0);
  // 2026-12-24: 29 candidates, 24 of them the twin (inconsistent), 5 that did not fit, no closure.
  CHECK(output_key(r.out, "loop_rejected_inconsistent") >= 5);
  const ClosureCheck closures = check_closures(dir / "loops.csv", ev::read_trajectory(dir / "groundtruth.tum"));
  INFO("closures " << closures.closures << ", the worst " << closures.worst_m << " m off the truth");
  CHECK(static_cast<double>(closures.closures) == output_key(r.out, "loop_closures"));
  CHECK(closures.false_closures == 0);
}
