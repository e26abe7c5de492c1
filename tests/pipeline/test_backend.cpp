// The back end (issue 19): the pose graph's math, and the fusion of GPS fixes with a drifting
// odometry on a synthetic drive: what it gains, the gates, outages, and the same result on a
// thread.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>
#include <vector>

#include "pceslam/pipeline/backend.hpp"
#include "pceslam/pipeline/geo.hpp"
#include "pceslam/pipeline/pose_graph.hpp"

namespace pl = pceslam::pipeline;
namespace drv = pceslam::drivers;
using Eigen::Vector3d;

namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr std::int64_t kT0 = 1'780'308'000'000'000'000;  // 2026-06-01 10:00 UTC

pl::Pose yaw_pose(double yaw, const Vector3d& t) {
  pl::Pose p = pl::Pose::Identity();
  p.linear() = Eigen::AngleAxisd(yaw, Vector3d::UnitZ()).toRotationMatrix();
  p.translation() = t;
  return p;
}

/// The ENU frame of the fixes, at a geodetic point.
const pl::GeoFrame kEnu{48.137154, 11.576124, 520.0, 0.0, 0.0, std::nullopt};

/// A drive round a 300 x 150 m block with rounded corners (radius 20 m) at 10 m/s, laps after
/// laps: the true sensor pose in ENU at t seconds. Heading and position along the rounded
/// rectangle by arc length.
pl::Pose truth(double t) {
  const double w = 300.0, h = 150.0, r = 20.0;
  const double sides[4] = {w - 2 * r, h - 2 * r, w - 2 * r, h - 2 * r};
  const double arc = r * M_PI / 2;
  const double lap = 2 * (w + h) - 8 * r + 4 * arc;
  double s = std::fmod(10.0 * t, lap);
  Vector3d p(r, 0, 0);
  double heading = 0;
  for (int k = 0; k < 4; ++k) {
    const Vector3d dir(std::cos(heading), std::sin(heading), 0);
    if (s < sides[k]) return yaw_pose(heading, p + s * dir + Vector3d(0, 0, 2.0));
    s -= sides[k];
    p += sides[k] * dir;
    const Vector3d centre = p + r * Vector3d(-std::sin(heading), std::cos(heading), 0);
    if (s < arc) {
      const double a = s / r;
      const double hh = heading + a;
      return yaw_pose(hh, centre + r * Vector3d(std::sin(hh), -std::cos(hh), 0) + Vector3d(0, 0, 2.0));
    }
    s -= arc;
    heading += M_PI / 2;
    p = centre + r * Vector3d(std::sin(heading), -std::cos(heading), 0);
  }
  return yaw_pose(heading, p + Vector3d(0, 0, 2.0));
}

struct Drive {
  double break_error_ratio = 1.0;
  std::vector<std::int64_t> stamps;
  std::vector<pl::Pose> truth;      ///< T_enu_sensor
  std::vector<pl::Pose> odometry;   ///< T_map_sensor, drifting
  std::vector<drv::GpsFix> fixes;
  std::vector<Vector3d> fix_error;  ///< each fix's error (ENU)
  std::size_t break_sweep = 0;      ///< the sweep the odometry slipped at (0: none)
};

struct DriveSpec {
  double seconds = 300.0;
  double yaw_drift_deg_per_100m = 0.3;   ///< the odometry's heading error grows by this
  double tilt_drift_deg_per_100m = 0.0;  ///< ... and it tilts by this about the axis across its travel (a cone's)
  double sigma_h = 1.5, sigma_v = 3.0, share = 0.8, tau = 60.0;
  double outage_from = -1, outage_to = -1;  ///< no fixes in between (s)
  unsigned seed = 7;
  double break_at = -1;                     ///< the odometry jumps sideways here (s) ...
  double break_m = 0;
  bool break_flagged = true;                ///< ... as a relocalisation (else unflagged, as tracking)
  double break_error_ratio = 5.0;           ///< its residual against the recent ones' (3 or more: in doubt)
  Vector3d antenna = Vector3d::Zero();  ///< in the sensor frame
};

/// Sweeps at 10 Hz with the odometry's drift, fixes at 1 Hz (an RMC and a GGA each) with a
/// Gauss-Markov bias and white noise, of the antenna.
Drive make_drive(const DriveSpec& spec) {
  Drive d;
  d.break_error_ratio = spec.break_error_ratio;
  std::mt19937 rng(spec.seed);
  std::normal_distribution<double> n01;
  const pl::Pose T_enu_map = truth(0.0);
  pl::Pose odo = pl::Pose::Identity();
  const int sweeps = static_cast<int>(spec.seconds * 10);
  for (int i = 0; i < sweeps; ++i) {
    const double t = 0.1 * i;
    const pl::Pose T = truth(t);
    if (i > 0) {
      const pl::Pose step = d.truth.back().inverse() * T;
      const double ds = step.translation().norm();
      odo = odo * step * yaw_pose(spec.yaw_drift_deg_per_100m * kDeg * ds / 100.0, Vector3d::Zero());
      if (spec.tilt_drift_deg_per_100m != 0.0 && ds > 0.0) {
        pl::Pose tilt = pl::Pose::Identity();
        tilt.linear() = Eigen::AngleAxisd(spec.tilt_drift_deg_per_100m * kDeg * ds / 100.0, Vector3d::UnitZ().cross(step.translation()).normalized())
                            .toRotationMatrix();
        odo = odo * tilt;
      }
      if (spec.break_at >= 0 && t >= spec.break_at && t - 0.1 < spec.break_at) {
        odo = odo * yaw_pose(0, Vector3d(0, spec.break_m, 0));
        if (spec.break_flagged) d.break_sweep = static_cast<std::size_t>(i);
      }
    }
    d.stamps.push_back(kT0 + static_cast<std::int64_t>(i) * 100'000'000);
    d.truth.push_back(T);
    d.odometry.push_back(i == 0 ? T_enu_map.inverse() * T : odo);
  }
  const double ch = spec.sigma_h * std::sqrt(spec.share), wh = spec.sigma_h * std::sqrt(1 - spec.share);
  const double cv = spec.sigma_v * std::sqrt(spec.share), wv = spec.sigma_v * std::sqrt(1 - spec.share);
  const double phi = std::exp(-1.0 / spec.tau), q = std::sqrt(1 - phi * phi);
  Vector3d bias(ch * n01(rng), ch * n01(rng), cv * n01(rng));
  for (int k = 0; k < static_cast<int>(spec.seconds); ++k) {
    bias = phi * bias + q * Vector3d(ch * n01(rng), ch * n01(rng), cv * n01(rng));
    const Vector3d err = bias + Vector3d(wh * n01(rng), wh * n01(rng), wv * n01(rng));
    if (k >= spec.outage_from && k < spec.outage_to) continue;
    const Vector3d antenna = truth(k) * spec.antenna;
    const pl::Geodetic g = pl::to_geodetic(kEnu, antenna + err);
    drv::GpsFix f;
    f.utc_ns = kT0 + static_cast<std::int64_t>(k) * 1'000'000'000;
    f.stamp_ns = *f.utc_ns + 50'000'000;
    f.latitude_deg = g.lat_deg;
    f.longitude_deg = g.lon_deg;
    f.sentence = drv::NmeaType::rmc;
    d.fixes.push_back(f);
    f.sentence = drv::NmeaType::gga;
    f.stamp_ns += 500'000'000;
    f.altitude_m = g.alt_m;
    f.hdop = spec.sigma_h;  // uere 1 m
    f.satellites = 9;
    d.fixes.push_back(f);
    d.fix_error.push_back(err);
  }
  return d;
}

pl::SweepResult sweep(const Drive& d, std::size_t i) {
  pl::SweepResult r;
  r.index = i;
  r.stamp_ns = d.stamps[i];
  r.pose = d.odometry[i];
  r.registered = true;
  r.icp.converged = true;
  r.icp.information = 1e6 * pl::Matrix6d::Identity();
  if (i > 0 && i == d.break_sweep) {
    // The pipeline found itself again by a search, the prediction this uncertain.
    r.track = pl::Track::relocalised;
    r.prediction_sigma_m = 30.0;
    r.error_ratio = d.break_error_ratio;
  }
  return r;
}

/// Feeds the drive as pceslam-run does (the fixes received by each sweep's end first).
void feed(pl::Backend& b, const Drive& d, const std::vector<drv::GpsFix>& fixes) {
  std::size_t f = 0;
  for (std::size_t i = 0; i < d.stamps.size(); ++i) {
    while (f < fixes.size() && fixes[f].stamp_ns <= d.stamps[i]) b.add_fix(fixes[f++]);
    b.add_sweep(sweep(d, i));
  }
  while (f < fixes.size()) b.add_fix(fixes[f++]);
  b.finish();
}

pl::PipelineConfig config() {
  pl::PipelineConfig c;
  c.gps.uere_m = 1.0;
  return c;
}

/// The final estimate in the ENU frame of the fixes.
std::vector<pl::Pose> final_enu(const pl::Backend& b, const Drive& d) {
  const auto placement = b.placement();
  REQUIRE(placement);
  const pl::Pose T = pl::enu_to_enu(placement->origin, {kEnu.lat_deg, kEnu.lon_deg, kEnu.alt_m}) * placement->T_enu_map;
  std::vector<pl::Pose> out;
  for (std::size_t i = 0; i < d.stamps.size(); ++i) out.push_back(T * b.final_pose(d.stamps[i], d.odometry[i]));
  return out;
}

double rms(const std::vector<pl::Pose>& est, const std::vector<pl::Pose>& ref, bool horizontal = false) {
  double s = 0;
  for (std::size_t i = 0; i < est.size(); ++i) {
    const Vector3d e = est[i].translation() - ref[i].translation();
    s += horizontal ? e.head<2>().squaredNorm() : e.squaredNorm();
  }
  return std::sqrt(s / static_cast<double>(est.size()));
}

double gps_rms(const Drive& d) {
  double s = 0;
  for (const Vector3d& e : d.fix_error) s += e.squaredNorm();
  return std::sqrt(s / static_cast<double>(d.fix_error.size()));
}

/// The largest difference between an estimate's step from one pose to the next and the truth's.
double worst_step_error(const std::vector<pl::Pose>& est, const std::vector<pl::Pose>& ref) {
  double worst = 0;
  for (std::size_t i = 1; i < est.size(); ++i) {
    const double step = (est[i].translation() - est[i - 1].translation()).norm();
    const double true_step = (ref[i].translation() - ref[i - 1].translation()).norm();
    worst = std::max(worst, std::abs(step - true_step));
  }
  return worst;
}

/// RMS of the last minute (600 sweeps) against the truth.
double last_minute_rms(const std::vector<pl::Pose>& est, const std::vector<pl::Pose>& ref) {
  return rms(std::vector<pl::Pose>(est.end() - 600, est.end()), std::vector<pl::Pose>(ref.end() - 600, ref.end()));
}

/// The odometry placed on the Earth at its start as well as can be (the truth's first pose).
std::vector<pl::Pose> odometry_enu(const Drive& d) {
  std::vector<pl::Pose> out;
  for (const auto& p : d.odometry) out.push_back(d.truth.front() * p);
  return out;
}

}  // namespace

TEST_CASE("pose graph: exact fixes of a known placement give it back", "[backend]") {
  pl::PoseGraph g;
  const pl::Pose placement = yaw_pose(30 * kDeg, Vector3d(100, -40, 3));
  // An L: 100 m east in the map, then 50 m north, keyframes every 5 m, the odometry exact.
  std::vector<pl::Pose> poses;
  for (int i = 0; i <= 30; ++i) {
    const Vector3d p = i <= 20 ? Vector3d(5.0 * i, 0, 0) : Vector3d(100, 5.0 * (i - 20), 0);
    poses.push_back(yaw_pose(i <= 20 ? 0.0 : M_PI / 2, p));
  }
  const pl::Pose wrong_start = yaw_pose(0.2, Vector3d(5, 5, 0));  // the graph starts from a poor guess of each
  g.add_keyframe(poses[0]);
  for (std::size_t i = 1; i < poses.size(); ++i) {
    pl::PoseGraph::Edge e;
    e.measured = poses[i - 1].inverse() * poses[i];
    e.information = 1e4 * pl::Matrix6d::Identity();
    g.add_keyframe(wrong_start * poses[i], e);
  }
  for (std::size_t i = 0; i < poses.size(); ++i) {
    pl::PoseGraph::Fix f;
    f.keyframe = i;
    f.lever = Vector3d(-0.5, 0, 1);
    f.enu = placement * (poses[i] * f.lever);
    f.white_sigma = Vector3d::Constant(0.1);
    f.bias_sigma = Vector3d::Constant(0.01);
    f.phi = i == 0 ? 0.0 : 0.9;
    g.add_fix(f);
  }
  g.set_placement(yaw_pose(20 * kDeg, Vector3d::Zero()), Vector3d::UnitZ(), 1 * kDeg);
  const auto rep = g.solve(1, 0, 100);
  CHECK(rep.usable);
  CHECK(rep.final_cost < 1e-8);
  CHECK((g.placement().translation() - placement.translation()).norm() < 1e-4);
  CHECK(Eigen::AngleAxisd(g.placement().linear().transpose() * placement.linear()).angle() < 1e-6);
  for (std::size_t i = 0; i < poses.size(); ++i) CHECK((g.keyframe(i).translation() - poses[i].translation()).norm() < 1e-4);
}

TEST_CASE("back end: GPS holds the drift of a drifting odometry down, and keeps its shape", "[backend]") {
  DriveSpec spec;
  spec.antenna = Vector3d(-0.6, -0.2, 0.1);
  const Drive d = make_drive(spec);
  pl::PipelineConfig c = config();
  // The antenna 0.6 m behind and 0.2 m right of the sensor, level with it: as the mount and the
  // antenna's keys give it (sensor at 0.6, 0.2, 1.9 in the vehicle, antenna at 0, 0, 2.0).
  c.mount.x_m = 0.6;
  c.mount.y_m = 0.2;
  c.mount.z_m = 1.9;
  c.gps.antenna_z_m = 2.0;
  pl::Backend b(c, false);
  feed(b, d, d.fixes);
  const auto fused = final_enu(b, d);
  const auto odo = odometry_enu(d);
  const double gps = gps_rms(d), f = rms(fused, d.truth), o = rms(odo, d.truth);
  INFO("gps " << gps << " m, fused " << f << " m (horizontal " << rms(fused, d.truth, true) << "), odometry " << o << " m");
  const auto st = b.stats();
  CHECK(st.used == 300);
  CHECK(st.fixes == 300);
  CHECK(st.rejected[static_cast<std::size_t>(pl::FixRejection::gated)] == 0);
  CHECK(st.keyframes >= 1000);  // every 2 m (and every second)
  // 3 km of 0.3 deg per 100 m: the odometry ends 9 degrees off, 11.7 m RMS from the truth.
  CHECK(o > 10.0);
  CHECK(f < 0.6 * gps);
  // The floor: the correlated error over 300 s (tau 60 s) averages to sqrt(2 tau / (T + 2 tau))
  // of its sigma per axis: 0.53 * (1.34, 1.34, 2.68) m = 1.85 m RMS in 3-D. Above it, but not far.
  CHECK(f > 0.5);
  CHECK(f < 2.5);
  // The correction is continuous: consecutive final poses step as the truth does, to a few cm.
  CHECK(worst_step_error(fused, d.truth) < 0.05);
  const pl::Correction live = b.correction();
  CHECK(live.basis == pl::Basis::gps);
  CHECK(live.placement);
}

TEST_CASE("back end: a systematic tilt per metre of the odometry is estimated", "[backend]") {
  // A common elevation error of the lasers tilts each registration about the axis across the
  // travel (the simulator's `real` unit: 0.4 deg per 100 m). The same drive and fixes with and
  // without that tilt in the odometry: the rate found differs by the tilt undone. (What the rate
  // is on its own also carries the fixes' slow vertical error: -0.06 to -0.86 over five seeds
  // of this drive, whose block is too small for the height it builds, BENCHMARK.md; the gate,
  // the next test, leaves such a rate out.)
  pl::PipelineConfig c = config();
  CHECK(c.backend.tilt_rate_deg_per_100m == 1.0);  // on by default, behind the gate
  DriveSpec spec;
  spec.yaw_drift_deg_per_100m = 0.1;
  const Drive level = make_drive(spec);
  c.backend.tilt_rate_deg_per_100m = 0.0;
  pl::Backend off(c, false);
  feed(off, level, level.fixes);
  CHECK(off.stats().tilt_rate_deg_per_100m.isZero());
  CHECK(off.stats().tilt_rate_chi2 == -1.0);  // not tested
  c.backend.tilt_rate_deg_per_100m = 1.0;
  c.backend.tilt_rate_gate_chi2 = 0.0;  // the estimate itself, always kept
  spec.tilt_drift_deg_per_100m = 0.4;
  const Drive tilted = make_drive(spec);
  pl::Backend a(c, false), b(c, false);
  feed(a, tilted, tilted.fixes);
  feed(b, level, level.fixes);
  const Eigen::Vector2d ra = a.stats().tilt_rate_deg_per_100m, rb = b.stats().tilt_rate_deg_per_100m;
  INFO("rate with the tilt " << ra.transpose() << ", without " << rb.transpose() << " deg per 100 m; fused " << rms(final_enu(a, tilted), tilted.truth)
                             << " and " << rms(final_enu(b, level), level.truth) << " m, fixes " << gps_rms(tilted) << " m");
  // The tilt undone across the travel (-0.37 measured over five seeds), nothing along it.
  CHECK(ra.x() - rb.x() == Approx(-0.4).margin(0.08));
  CHECK(std::abs(ra.y() - rb.y()) < 0.05);
  CHECK(rms(final_enu(a, tilted), tilted.truth) < 0.6 * gps_rms(tilted));
}

TEST_CASE("back end: the tilt rate is kept only where the graph tells it from zero", "[backend]") {
  // Round this small block a tilt of 0.4 deg per 100 m builds less height than the fixes' slow
  // vertical error: free, the rate follows that error (-0.06 to -0.86 over five seeds, BENCHMARK.md)
  // and bends the shape. The gate (rate' C^-1 rate of its marginal covariance against 11.8)
  // leaves it out: the result is that without the rate. A tilt five times larger is told from
  // zero, kept and undone.
  pl::PipelineConfig c = config();
  REQUIRE(c.backend.tilt_rate_deg_per_100m == 1.0);  // the defaults
  REQUIRE(c.backend.tilt_rate_gate_chi2 == Approx(11.8));
  pl::PipelineConfig off = c;
  off.backend.tilt_rate_deg_per_100m = 0.0;
  struct Outcome {
    pl::BackendStats stats;
    double fused = 0, fused_without = 0;  ///< absolute, m
  };
  const auto drive = [&](double tilt_deg_per_100m) {
    DriveSpec spec;
    spec.yaw_drift_deg_per_100m = 0.1;
    spec.tilt_drift_deg_per_100m = tilt_deg_per_100m;
    const Drive d = make_drive(spec);
    pl::Backend gated(c, false), without(off, false);
    feed(gated, d, d.fixes);
    feed(without, d, d.fixes);
    const Outcome o{gated.stats(), rms(final_enu(gated, d), d.truth), rms(final_enu(without, d), d.truth)};
    UNSCOPED_INFO(tilt_deg_per_100m << " deg per 100 m: chi2 " << o.stats.tilt_rate_chi2 << ", rate " << o.stats.tilt_rate_deg_per_100m.transpose()
                                    << ", kept in " << o.stats.tilt_rate_kept_solves << " of " << o.stats.solves << " solves; fused " << o.fused
                                    << " m, without the rate " << o.fused_without << " m, fixes " << gps_rms(d) << " m");
    return o;
  };
  const Outcome small = drive(0.4);
  CHECK(small.stats.tilt_rate_chi2 >= 0.0);  // tested
  CHECK(small.stats.tilt_rate_chi2 < 11.8);
  CHECK(small.stats.tilt_rate_deg_per_100m.isZero());
  CHECK(small.stats.tilt_rate_kept_solves == 0);
  CHECK(small.fused == Approx(small.fused_without).margin(0.02));
  const Outcome steep = drive(2.0);
  CHECK(steep.stats.tilt_rate_chi2 > 11.8);
  CHECK(steep.stats.tilt_rate_kept_solves > 0);
  CHECK(steep.stats.tilt_rate_deg_per_100m.x() == Approx(-2.0).margin(0.5));
  CHECK(steep.fused < steep.fused_without);
}

TEST_CASE("back end: the map frame's georeference, fitted to the graph's keyframes", "[backend]") {
  // An odometry without drift and the antenna 1.5 m ahead of the sensor: the map frame is the
  // first sensor pose (truth(0)), so its origin and heading are known; what is left is the fixes'
  // slow bias over the drive (1.34 m per axis, averaged over 240 s to about half of it): 0.61 m
  // and 0.14 degrees off measured.
  DriveSpec spec;
  spec.seconds = 240;
  spec.yaw_drift_deg_per_100m = 0.0;
  spec.antenna = Vector3d(1.5, 0, 0);
  const Drive d = make_drive(spec);
  pl::PipelineConfig c = config();
  c.gps.antenna_x_m = 1.5;
  pl::Backend b(c, false);
  feed(b, d, d.fixes);
  const auto g = b.map_georeference();
  REQUIRE(g);
  const Vector3d origin = pl::to_map(kEnu, {g->lat_deg, g->lon_deg, g->alt_m});
  const Vector3d truth_origin = truth(0.0).translation();
  const double heading_err = std::remainder(g->heading_deg, 360.0);  // truth(0) heads east
  INFO("origin " << (origin - truth_origin).head<2>().norm() << " m off horizontally, " << origin.z() - truth_origin.z() << " m in height; heading "
                 << heading_err << " deg off; residual " << g->sigma_m << " m");
  CHECK((origin - truth_origin).head<2>().norm() < 2.0);
  CHECK(std::abs(origin.z() - truth_origin.z()) < 4.0);
  CHECK(std::abs(heading_err) < 0.3);
  // The graph's keyframes are the odometry bent toward the fixes' slow bias by what the drift
  // model allows (0.1 deg per 100 m over 2.4 km): a rigid fit leaves half a metre (0.51 m
  // measured), not the fixes' 1.5 m.
  CHECK(g->sigma_m < 1.0);
  CHECK(b.correction().map_georeference_fixes > 0);
}

TEST_CASE("back end: without fixes the final poses are the odometry's", "[backend]") {
  DriveSpec spec;
  spec.seconds = 60;
  const Drive d = make_drive(spec);
  pl::Backend b(config(), false);
  feed(b, d, {});
  CHECK_FALSE(b.placement());
  CHECK(b.correction().basis == pl::Basis::odometry);
  double worst = 0;
  for (std::size_t i = 0; i < d.stamps.size(); ++i) {
    worst = std::max(worst, (b.final_pose(d.stamps[i], d.odometry[i]).translation() - d.odometry[i].translation()).norm());
  }
  CHECK(worst < 1e-9);
  CHECK(b.stats().solves == 0);
}

TEST_CASE("back end: gps.fusion=false uses no fix", "[backend]") {
  DriveSpec spec;
  spec.seconds = 60;
  const Drive d = make_drive(spec);
  pl::PipelineConfig c = config();
  c.gps.fusion = false;
  pl::Backend b(c, false);
  feed(b, d, d.fixes);
  CHECK_FALSE(b.placement());
  CHECK(b.stats().fixes == 0);
  CHECK((b.final_pose(d.stamps.back(), d.odometry.back()).translation() - d.odometry.back().translation()).norm() < 1e-9);
}

/// The largest distance between two estimates of the same poses.
double worst_gap(const std::vector<pl::Pose>& est, const std::vector<pl::Pose>& ref) {
  double worst = 0;
  for (std::size_t i = 0; i < est.size(); ++i) worst = std::max(worst, (est[i].translation() - ref[i].translation()).norm());
  return worst;
}

TEST_CASE("back end: a 30 m jump, a frozen receiver, poor fixes and late ones move nothing", "[backend]") {
  DriveSpec spec;
  spec.seconds = 200;
  const Drive d = make_drive(spec);
  pl::Backend clean_b(config(), false);
  feed(clean_b, d, d.fixes);
  const auto clean = final_enu(clean_b, d);

  // Each fault alone, injected into epochs [from, to) (fixes 2k and 2k+1 are epoch k's RMC and
  // GGA): its rejection is counted, and the estimate is the one without those epochs at all, so
  // the fault moves nothing; what is left against the clean drive is the fixes' absence alone.
  // (A loop, not SECTIONs: those would run the clean drive again for each fault.)
  struct Fault {
    const char* name;
    pl::FixRejection reason;
    std::size_t from, to, rejected;
  };
  const Fault faults[] = {
      {"a 30 m multipath jump", pl::FixRejection::gated, 120, 121, 1},
      {"a receiver stuck at one position for 10 s while the car drives on", pl::FixRejection::frozen, 151, 161, 10},
      {"a fix from a poor geometry (HDOP 25)", pl::FixRejection::low_quality, 170, 171, 1},
      {"an old epoch's sentence replayed after a newer one", pl::FixRejection::stale, 0, 0, 1},
  };
  for (const Fault& fault : faults) {
    INFO(fault.name);
    std::vector<drv::GpsFix> bad = d.fixes, absent;
    for (std::size_t j = 0; j < d.fixes.size(); ++j) {
      if (j / 2 < fault.from || j / 2 >= fault.to) absent.push_back(d.fixes[j]);
    }
    switch (fault.reason) {
      case pl::FixRejection::gated:
        for (std::size_t j : {2 * fault.from, 2 * fault.from + 1}) {
          const Vector3d e = pl::to_map(kEnu, {bad[j].latitude_deg, bad[j].longitude_deg, 520.0});
          const pl::Geodetic g = pl::to_geodetic(kEnu, e + Vector3d(30.0, 0, 0));
          bad[j].latitude_deg = g.lat_deg;
          bad[j].longitude_deg = g.lon_deg;
        }
        break;
      case pl::FixRejection::frozen:
        for (std::size_t j = 2 * fault.from; j < 2 * fault.to; ++j) {
          bad[j].latitude_deg = bad[2 * fault.from - 2].latitude_deg;
          bad[j].longitude_deg = bad[2 * fault.from - 2].longitude_deg;
        }
        break;
      case pl::FixRejection::low_quality: bad[2 * fault.from + 1].hdop = 25.0; break;
      default: {
        drv::GpsFix late = bad[2 * 100];
        late.stamp_ns = bad[2 * 180].stamp_ns + 1;
        bad.insert(bad.begin() + static_cast<std::ptrdiff_t>(2 * 180 + 1), late);
      }
    }
    pl::Backend b(config(), false);
    feed(b, d, bad);
    const auto st = b.stats();
    for (std::size_t r = 0; r < st.rejected.size(); ++r) {
      CHECK(st.rejected[r] == (r == static_cast<std::size_t>(fault.reason) ? fault.rejected : 0U));
    }
    CHECK(st.used == 200 - (fault.to - fault.from));
    const auto fused = final_enu(b, d);
    if (absent.size() == d.fixes.size()) {  // no epoch left out: that estimate is the clean one
      CHECK(worst_gap(fused, clean) < 1e-6);
    } else {
      pl::Backend without(config(), false);
      feed(without, d, absent);
      CHECK(worst_gap(fused, final_enu(without, d)) < 1e-6);
    }
    // Against the clean drive only the fixes' absence is left: worst / RMS 0.007 / 0.005 m for
    // the jump's one epoch, 0.06 / 0.03 m for the poor one, 0.37 / 0.16 m for the frozen 10 s
    // (the odometry alone over 100 m, drifting 0.3 deg per 100 m).
    CHECK(rms(fused, clean) < 0.25);
  }
}

TEST_CASE("back end: through a 60 s outage the odometry carries the pose, and the fixes rejoin", "[backend]") {
  DriveSpec spec;
  spec.seconds = 240;
  spec.outage_from = 100;
  spec.outage_to = 160;
  spec.yaw_drift_deg_per_100m = 0.5;  // 5 times the back end's model: 600 m in the dark leave it metres off
  const Drive d = make_drive(spec);
  pl::PipelineConfig c = config();
  pl::Backend b(c, false);
  std::size_t f = 0;
  pl::Basis during = pl::Basis::odometry;
  for (std::size_t i = 0; i < d.stamps.size(); ++i) {
    while (f < d.fixes.size() && d.fixes[f].stamp_ns <= d.stamps[i]) b.add_fix(d.fixes[f++]);
    b.add_sweep(sweep(d, i));
    if (i == 1500) during = b.correction().basis;
  }
  b.finish();
  CHECK(during == pl::Basis::outage);
  const auto fused = final_enu(b, d);
  const auto st = b.stats();
  INFO("used " << st.used << ", gated " << st.rejected[static_cast<std::size_t>(pl::FixRejection::gated)] << ", rejoined " << st.rejoined);
  CHECK(st.used + st.rejected[static_cast<std::size_t>(pl::FixRejection::gated)] == 180);
  CHECK(st.used >= 175);
  // After the outage the track is back on the fixes: the last minute within the GPS's error.
  CHECK(last_minute_rms(fused, d.truth) < 3.0);
  // The final estimate bends the outage's drift away smoothly: no step between poses over 10 cm
  // more than the truth's.
  CHECK(worst_step_error(fused, d.truth) < 0.1);
}

TEST_CASE("back end: an odometry that relocalised into a wrong place in an outage is taken back to the fixes", "[backend]") {
  DriveSpec spec;
  spec.seconds = 200;
  spec.outage_from = 80;
  spec.outage_to = 120;
  spec.break_at = 100;  // the odometry relocalises 25 m sideways in the dark (into a wrong place)
  spec.break_m = 25;
  bool rejoins = true;
  SECTION("flagged (Track::relocalised) with a residual in doubt: the edge is loosened, the fixes used at once") { rejoins = false; }
  SECTION("flagged, but fitting the map as tracking does: the fixes are gated, then rejoined") { spec.break_error_ratio = 1.2; }
  SECTION("unflagged: the fixes are gated, then taken as a run that agrees (rejoined)") { spec.break_flagged = false; }
  const Drive d = make_drive(spec);
  pl::Backend b(config(), false);
  feed(b, d, d.fixes);
  const auto st = b.stats();
  INFO("used " << st.used << ", gated " << st.rejected[static_cast<std::size_t>(pl::FixRejection::gated)] << ", rejoined " << st.rejoined);
  CHECK(st.rejoined == (rejoins ? 1U : 0U));
  CHECK(st.rejected[static_cast<std::size_t>(pl::FixRejection::gated)] == 0);  // a rejoined run's fixes are used after all
  CHECK(st.used == 160);
  // The last minute back on the fixes, within the GPS's error.
  const auto fused = final_enu(b, d);
  CHECK(last_minute_rms(fused, d.truth) < 3.0);
}

TEST_CASE("back end: on its own thread it reaches the same result", "[backend]") {
  DriveSpec spec;
  spec.seconds = 120;
  const Drive d = make_drive(spec);
  pl::Backend inline_b(config(), false), threaded(config(), true);
  feed(inline_b, d, d.fixes);
  feed(threaded, d, d.fixes);
  INFO("inline: used " << inline_b.stats().used << " gated " << inline_b.stats().rejected[2] << " rejoined " << inline_b.stats().rejoined
       << " ATE " << rms(final_enu(inline_b, d), d.truth) << "; threaded: used " << threaded.stats().used << " gated "
       << threaded.stats().rejected[2] << " rejoined " << threaded.stats().rejoined << " ATE " << rms(final_enu(threaded, d), d.truth));
  CHECK(inline_b.stats().used == threaded.stats().used);
  // The thread works off the same events in the same order: the same solves, the same poses.
  CHECK(inline_b.stats().solves == threaded.stats().solves);
  double worst = 0;
  for (std::size_t i = 0; i < d.stamps.size(); i += 10) {
    worst = std::max(worst, (inline_b.final_pose(d.stamps[i], d.odometry[i]).translation() -
                             threaded.final_pose(d.stamps[i], d.odometry[i]).translation()).norm());
  }
  CHECK(worst == 0.0);

  // The table of corrections a map's writer keeps while the run goes on (Backend::
  // keyframe_corrections): published as the graph goes, and after finish() the final estimate.
  for (const pl::Backend* b : {&inline_b, &threaded}) {
    const auto table = b->keyframe_corrections();
    REQUIRE(table);
    CHECK(table->fixes > 0);
    CHECK(table->stamp_ns.size() == b->stats().keyframes);
    CHECK(table->revision > table->stamp_ns.size() / pl::KeyframeCorrections::kTableEvery);
    CHECK(table->solves == b->stats().solves + 1);  // the window solves and the final one
    double apart = 0;
    for (std::size_t i = 0; i < d.stamps.size(); i += 7) {
      apart = std::max(apart, (table->at(d.stamps[i]).matrix() - b->correction_at(d.stamps[i]).matrix()).cwiseAbs().maxCoeff());
    }
    CHECK(apart < 1e-12);
  }
  {
    // Before the first keyframe there is none; halfway, one that the end's does not equal.
    pl::Backend b(config(), false);
    CHECK(!b.keyframe_corrections());
    std::size_t f = 0;
    for (std::size_t i = 0; i < d.stamps.size() / 2; ++i) {
      while (f < d.fixes.size() && d.fixes[f].stamp_ns <= d.stamps[i]) b.add_fix(d.fixes[f++]);
      b.add_sweep(sweep(d, i));
    }
    const auto half = b.keyframe_corrections();
    REQUIRE(half);
    CHECK(half->stamp_ns.back() <= d.stamps[d.stamps.size() / 2]);
    CHECK(half->at(d.stamps.back()).isApprox(pl::Pose(half->T_fused_odometry.back()), 1e-12));  // after its last: the last's
    CHECK(half->revision < inline_b.keyframe_corrections()->revision);
    CHECK(half->solves < inline_b.keyframe_corrections()->solves);
  }

  // stop(): a thread with a long queue ends at once, without working it off.
  pl::Backend stopped(config(), true);
  for (int lap = 0; lap < 20; ++lap) {
    for (std::size_t i = 0; i < d.stamps.size(); ++i) stopped.add_sweep(sweep(d, i));  // 20 x 1,200 sweeps (later laps out of order: ignored)
  }
  for (const auto& f : d.fixes) stopped.add_fix(f);
  stopped.stop();
  // 120 fixes need 120 solves of a few milliseconds each: stop() came long before their end.
  CHECK(stopped.stats().used < 120);
}

TEST_CASE("back end: ENU frames at two points", "[backend]") {
  const pl::Geodetic a{48.137154, 11.576124, 520.0}, b{48.14, 11.59, 530.0};
  const pl::Pose T = pl::enu_to_enu(a, b);
  // a's origin in b's frame is where to_map puts it; a point 1 km east of a lands on the same
  // geodetic point either way.
  const Vector3d east_of_a(1000, 0, 0);
  const pl::Geodetic g = pl::to_geodetic({a.lat_deg, a.lon_deg, a.alt_m, 0.0, 0.0, std::nullopt}, east_of_a);
  const Vector3d in_b = pl::to_map({b.lat_deg, b.lon_deg, b.alt_m, 0.0, 0.0, std::nullopt}, g);
  CHECK((T * east_of_a - in_b).norm() < 1e-6);
  CHECK((pl::enu_to_enu(b, a) * T).translation().norm() < 1e-6);
}

// Hidden (four minutes): `test_pipeline "[seeds]"` prints the figures BENCHMARK.md's "The
// odometry's systematic tilt" quotes for five GPS seeds of the block drive, with and without a
// 0.4 deg per 100 m tilt, the rate free and gated.
TEST_CASE("back end: over five seeds of the small block the gated tilt rate changes nothing", "[.][seeds]") {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    for (double tilt : {0.4, 0.0}) {
      DriveSpec spec;
      spec.yaw_drift_deg_per_100m = 0.1;
      spec.tilt_drift_deg_per_100m = tilt;
      spec.seed = seed;
      const Drive d = make_drive(spec);
      pl::PipelineConfig c = config();
      c.backend.tilt_rate_deg_per_100m = 0.0;
      pl::Backend off(c, false);
      feed(off, d, d.fixes);
      c.backend.tilt_rate_deg_per_100m = 1.0;
      pl::Backend gated(c, false);
      feed(gated, d, d.fixes);
      c.backend.tilt_rate_gate_chi2 = 0.0;
      pl::Backend loose(c, false);
      feed(loose, d, d.fixes);
      const double f_off = rms(final_enu(off, d), d.truth), f_gated = rms(final_enu(gated, d), d.truth), f_free = rms(final_enu(loose, d), d.truth);
      std::printf("seed=%u tilt_deg_per_100m=%.1f free_rate=%.3f,%.3f free_fused_m=%.3f gated_chi2=%.2f gated_kept_solves=%zu/%zu gated_fused_m=%.3f "
                  "off_fused_m=%.3f fixes_m=%.3f\n",
                  seed, tilt, loose.stats().tilt_rate_deg_per_100m.x(), loose.stats().tilt_rate_deg_per_100m.y(), f_free,
                  gated.stats().tilt_rate_chi2, gated.stats().tilt_rate_kept_solves, gated.stats().solves, f_gated, f_off, gps_rms(d));
      CHECK(f_gated == Approx(f_off).margin(0.02));
    }
  }
}
