#include "pceslam/pipeline/backend.hpp"

#include <GeographicLib/LocalCartesian.hpp>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <limits>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <numbers>
#include <thread>
#include <utility>
#include <variant>

#include "pceslam/pipeline/pose_graph.hpp"

namespace pceslam::pipeline {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr std::int64_t kKeepOdometry_ns = 10'000'000'000;
constexpr std::int64_t kMaxOdometryGap_ns = 1'000'000'000;
constexpr std::int64_t kSettle_ns = 1'200'000'000;

double seconds(std::int64_t ns) { return static_cast<double>(ns) * 1e-9; }

/// The pose a fraction `a` of the way from `p` to `q` (rotation by slerp).
Pose interpolate(const Pose& p, const Pose& q, double a) {
  Pose out = Pose::Identity();
  out.linear() = Eigen::Quaterniond(p.linear()).slerp(a, Eigen::Quaterniond(q.linear())).toRotationMatrix();
  out.translation() = (1.0 - a) * p.translation() + a * q.translation();
  return out;
}

/// The correction at `t` between keyframes 0..n-1 (times `stamp(i)`, corrections `at(i)`):
/// interpolated between the two around it, the first's before it, the last's after it.
template <class Stamp, class At>
Pose correction_in_time(std::size_t n, std::int64_t t, const Stamp& stamp, const At& at) {
  std::size_t lo = 0, hi = n;  // the first keyframe later than t
  while (lo < hi) {
    const std::size_t mid = (lo + hi) / 2;
    if (t < stamp(mid)) {
      hi = mid;
    } else {
      lo = mid + 1;
    }
  }
  if (lo == 0) return at(0);
  const std::size_t i = lo - 1;
  if (i + 1 >= n) return at(i);
  const double a = static_cast<double>(t - stamp(i)) / static_cast<double>(stamp(i + 1) - stamp(i));
  return interpolate(at(i), at(i + 1), a);
}

/// A sweep's covariance from ICP (sigma^2 times the inverse normal matrix, every direction
/// capped at max_sigma), in the sensor's frame: the normal matrix is in world axes.
Matrix6d icp_covariance(const SweepResult& r, const PipelineConfig& pc) {
  const BackendConfig& c = pc.backend;
  const double s2 = c.icp_sigma_m * c.icp_sigma_m, cap2 = c.max_icp_sigma_m * c.max_icp_sigma_m;
  Matrix6d cov = Matrix6d::Zero();
  if (!r.registered) {
    // Dead-reckoned: the prediction's own uncertainty (its rotation as a displacement at 20 m).
    const double s = std::min(r.prediction_sigma_m, c.max_icp_sigma_m);
    cov.diagonal() << Eigen::Vector3d::Constant(s * s / 400.0), Eigen::Vector3d::Constant(s * s);
    return cov;
  }
  Eigen::SelfAdjointEigenSolver<Matrix6d> es(r.icp.information);
  Vector6d var;
  for (int i = 0; i < 6; ++i) {
    const double lambda = es.eigenvalues()[i];
    var[i] = lambda > s2 / cap2 ? s2 / lambda : cap2;
  }
  const Matrix6d world = es.eigenvectors() * var.asDiagonal() * es.eigenvectors().transpose();
  Matrix6d R = Matrix6d::Zero();
  R.topLeftCorner<3, 3>() = r.pose.linear().transpose();
  R.bottomRightCorner<3, 3>() = r.pose.linear().transpose();
  cov = R * world * R.transpose();
  if (r.track == Track::relocalised && r.error_ratio > pc.tracking.doubt_error_ratio) {
    // Found by a search, and its residual is still several times the recent ones': the search may
    // have found the wrong place, so the step from the last pose is as uncertain as the
    // prediction was. A relocalisation that fits the map as well as tracking does keeps ICP's
    // covariance: loosening those bent the shape to the fixes after every gap (demo with 1 s
    // gaps, fused shape 0.31 m against the odometry's 0.02 m); if it was wrong after all, the
    // fixes that disagree are gated and then rejoined (gps_rejoined). A sweep bridged over a gap
    // is registered from its prediction as any other: its step is ICP's.
    const double s = std::min(r.prediction_sigma_m, c.max_icp_sigma_m);
    cov.diagonal() += (Vector6d() << Eigen::Vector3d::Constant(s * s / 400.0), Eigen::Vector3d::Constant(s * s)).finished();
  }
  return cov;
}

/// A position of the map frame and where it is on the Earth at one time, as a pair for GeoFit:
/// the pose held over a millisecond, so that the fit pairs it whatever the time to the next.
void add_pair(GeoFit& fit, std::int64_t t_ns, const Pose& T_map, const Geodetic& at, bool has_height) {
  fit.add_pose(t_ns - 1'000'000, T_map);
  fit.add_pose(t_ns, T_map);
  fit.add_fix(t_ns, at, has_height);
}

struct SweepEvent {
  std::int64_t stamp_ns = 0;
  Pose pose = Pose::Identity();
  Matrix6d icp_cov = Matrix6d::Zero();
  std::shared_ptr<const std::vector<Eigen::Vector3f>> cloud;  ///< SweepResult::cloud (loop closure)
  std::uint32_t map_sweep = kNoSweep;  ///< SweepResult::map_sweep
};
using Event = std::variant<SweepEvent, drivers::GpsFix>;

/// A fix waiting for the odometry to pass its time.
struct Pending {
  std::int64_t time_ns = 0;
  Geodetic geo;
  bool has_height = false;
  std::optional<double> hdop;
  std::optional<int> satellites;
};

/// A fix paired with the odometry, ready for the graph (or held until the map is placed).
struct Paired {
  std::int64_t time_ns = 0;
  Geodetic geo;
  bool has_height = false;
  double sigma_h = 1.0;
  std::size_t keyframe = 0;
  Eigen::Vector3d lever = Eigen::Vector3d::Zero();  ///< the antenna in the keyframe's frame
  Eigen::Vector3d antenna_odometry = Eigen::Vector3d::Zero();  ///< the antenna in the map frame, by the odometry
};

struct Keyframe {
  std::int64_t stamp_ns = 0;
  Pose odometry = Pose::Identity();
  double travelled_m = 0.0;  ///< the odometry's travel to it from the first
};

}  // namespace

const char* to_string(FixRejection r) {
  switch (r) {
    case FixRejection::low_quality: return "low_quality";
    case FixRejection::frozen: return "frozen";
    case FixRejection::gated: return "gated";
    case FixRejection::unpaired: return "unpaired";
    case FixRejection::stale: return "stale";
  }
  return "?";
}

const char* to_string(Basis b) {
  switch (b) {
    case Basis::odometry: return "odometry";
    case Basis::gps: return "gps";
    case Basis::outage: return "outage";
  }
  return "?";
}

GeoFrame Placement::geo_frame() const {
  GeoFrame f;
  const GeographicLib::LocalCartesian enu(origin.lat_deg, origin.lon_deg, origin.alt_m);
  const Eigen::Vector3d o = T_enu_map.translation();
  enu.Reverse(o.x(), o.y(), o.z(), f.lat_deg, f.lon_deg, f.alt_m);
  const Eigen::Vector3d x = T_enu_map.linear().col(0);
  f.heading_deg = std::atan2(x.y(), x.x()) / kDeg;
  return f;
}

Pose mount_pose(const MountConfig& m) {
  Pose T = Pose::Identity();
  T.linear() = (Eigen::AngleAxisd(m.yaw_deg * kDeg, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(m.pitch_deg * kDeg, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(m.roll_deg * kDeg, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(m.x_m, m.y_m, m.z_m);
  return T;
}

Pose enu_to_enu(const Geodetic& from, const Geodetic& to) {
  const GeographicLib::LocalCartesian target(to.lat_deg, to.lon_deg, to.alt_m);
  double x = 0, y = 0, z = 0;
  std::vector<double> M(9);
  target.Forward(from.lat_deg, from.lon_deg, from.alt_m, x, y, z, M);
  Pose T = Pose::Identity();
  // M takes a vector of the local frame at `from` into the frame at `to` (GeographicLib).
  T.linear() = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(M.data());
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

struct Backend::Impl {
  Impl(const PipelineConfig& c, bool threaded, std::vector<KeptKeyframe> stored) : cfg(c), loops(c.backend, c.mapping) {
    graph.set_tilt_rate_prior(cfg.backend.tilt_rate_deg_per_100m * kDeg / 100.0, cfg.backend.tilt_rate_gate_chi2);
    const Pose T_vehicle_sensor = mount_pose(c.mount);
    lever_sensor = T_vehicle_sensor.inverse() * Eigen::Vector3d(c.gps.antenna_x_m, c.gps.antenna_y_m, c.gps.antenna_z_m);
    // The map frame is the first sweep's sensor frame: up in it is the vehicle's up, if the
    // vehicle stood level, seen through the mount.
    up_in_map = T_vehicle_sensor.linear().transpose() * Eigen::Vector3d::UnitZ();
    if (cfg.backend.loop_closure) {
      // The newest first: beyond the stored keyframes' share of loop_memory_mb the oldest are left out.
      for (auto k = stored.rbegin(); k != stored.rend(); ++k) {
        if (!loops.add_stored(std::move(*k), up_in_map)) ++stats.loop_stored_left_out;
      }
    }
    if (threaded) worker = std::thread([this] { run(); });
  }

  ~Impl() { stop_worker(); }

  void stop_worker() {
    if (!worker.joinable()) return;
    {
      std::lock_guard lock(queue_mutex);
      stopping = true;
    }
    queue_cv.notify_all();
    worker.join();
  }

  void push(Event e) {
    if (!worker.joinable()) {
      handle(e);
      return;
    }
    {
      std::lock_guard lock(queue_mutex);
      queue.push_back(std::move(e));
    }
    queue_cv.notify_one();
  }

  void run() {
    std::unique_lock lock(queue_mutex);
    for (;;) {
      queue_cv.wait(lock, [this] { return stopping || !queue.empty(); });
      if (queue.empty() || discard) return;  // stopping, and all is done (or the rest not wanted)
      Event e = std::move(queue.front());
      queue.pop_front();
      lock.unlock();
      handle(e);
      lock.lock();
    }
  }

  void handle(const Event& e) {
    if (const auto* s = std::get_if<SweepEvent>(&e)) on_sweep(*s);
    else on_fix(std::get<drivers::GpsFix>(e));
  }

  // ---- the odometry ----

  void on_sweep(const SweepEvent& s) {
    if (!odometry.empty() && s.stamp_ns <= odometry.back().first) return;  // out of order
    odometry.emplace_back(s.stamp_ns, s.pose);
    if (s.map_sweep != kNoSweep) last_map_sweep = s.map_sweep;
    while (odometry.size() > 2 && odometry.back().first - odometry.front().first > kKeepOdometry_ns) odometry.pop_front();
    if (keyframes.empty()) {
      keyframes.push_back({s.stamp_ns, s.pose, 0.0});
      graph.add_keyframe(s.pose);
      keep_for_loops(s);
      publish();
    } else {
      edge_cov += s.icp_cov;
      const Keyframe& last = keyframes.back();
      const Pose motion = last.odometry.inverse() * s.pose;
      const double d = motion.translation().norm();
      const double turn = Eigen::AngleAxisd(motion.linear()).angle() / kDeg;
      if (d >= cfg.backend.keyframe_m || turn >= cfg.backend.keyframe_deg || seconds(s.stamp_ns - last.stamp_ns) >= cfg.backend.keyframe_s) {
        add_keyframe(s, motion, d);
      }
    }
    drain();
  }

  /// Takes the fixes the odometry has passed whose epoch is complete: a later epoch has begun,
  /// or kSettle_ns have passed (an epoch's GGA may come up to a fix interval after its RMC).
  void drain() {
    if (odometry.empty()) return;
    const std::int64_t now = odometry.back().first;
    while (!pending.empty() && pending.front().time_ns <= now && (pending.size() > 1 || pending.front().time_ns + kSettle_ns <= now)) {
      const Pending p = pending.front();
      pending.pop_front();
      take(p);
    }
  }

  void add_keyframe(const SweepEvent& s, const Pose& motion, double d) {
    const BackendConfig& b = cfg.backend;
    // The drift: a random walk of the rotation, a translation error in proportion to the step.
    const double yaw = std::hypot(b.drift_floor_deg * kDeg, b.heading_sigma_rad(d));
    // The map's first metres, shared by their edges as a random walk: its part of this one.
    const double young_m = std::clamp(b.young_map_m - keyframes.back().travelled_m, 0.0, d);
    const double young = b.young_map_m > 0.0 ? b.young_map_tilt_deg * kDeg * std::sqrt(young_m / b.young_map_m) : 0.0;
    const double tilt = std::hypot(b.drift_floor_deg * kDeg, b.tilt_sigma_rad(d), young);
    const double st = std::hypot(b.drift_floor_m, b.step_sigma_pct / 100.0 * d);
    Matrix6d cov = edge_cov;
    // The summed ICP covariances are in each sweep's frame; close enough to the keyframe's over
    // an edge. The sensor's z is the vehicle's up to within the mount's tilt: x and y the tilt.
    cov.diagonal().head<3>() += Eigen::Vector3d(tilt * tilt, tilt * tilt, yaw * yaw);
    cov.diagonal().tail<3>().array() += st * st;
    PoseGraph::Edge e;
    e.measured = motion;
    e.information = cov.inverse();
    e.information = 0.5 * (e.information + e.information.transpose());
    var_since_solve += cov.diagonal().tail<3>().maxCoeff();
    travelled_since_solve += d;
    const Pose initial = graph.keyframe(keyframes.size() - 1) * motion;
    keyframes.push_back({s.stamp_ns, s.pose, keyframes.back().travelled_m + d});
    graph.add_keyframe(initial, e);
    edge_cov.setZero();
    travelled_since_fix += d;
    if (keep_for_loops(s)) close_loop();
    publish();
  }

  // ---- loop closure ----

  /// The keyframe just added keeps its points for loops if it is loop_every_m on from the last
  /// that did; true if it did.
  bool keep_for_loops(const SweepEvent& s) {
    const BackendConfig& b = cfg.backend;
    if (!b.loop_closure || !s.cloud || s.cloud->empty()) return false;
    const Keyframe& k = keyframes.back();
    if (loops.size() > 0 && k.travelled_m - last_loop_keyframe_m < b.loop_every_m) return false;
    last_loop_keyframe_m = k.travelled_m;
    const double sigma = placement ? current_sigma() : std::numeric_limits<double>::infinity();
    loops.add(keyframes.size() - 1, k.stamp_ns, k.travelled_m, sigma, *s.cloud, s.pose.linear().transpose() * up_in_map);
    // For the map (Backend::hand_out_keyframes): not where the map stores one already (a street
    // driven again on another day), so that its keyframes grow with the streets, not the days.
    if (hand_out.load() && !loops.near_stored(graph.keyframe(keyframes.size() - 1).translation(), 0.5 * b.loop_every_m)) {
      std::lock_guard lock(out_mutex);
      kept_out.push_back({last_map_sweep, k.stamp_ns, s.pose, loops.last_points()});
    }
    return true;
  }

  /// The last keyframe kept for loops against its candidates, among this run's keyframes and
  /// among those stored with the map: the first verified of each joins the graph, which is then
  /// solved from the closure's older end on (from the last tie to the stored map on, for one
  /// against it).
  void close_loop() {
    if (const auto l = first_verified(loops.candidates(graph))) {
      closures.push_back({keyframes[l->from].stamp_ns, keyframes[l->to].stamp_ns, l->T_from_to, l->overlap, l->residual_m, l->offset_m, false});
      graph.add_loop({l->from, l->to, l->T_from_to, l->information});
      loops.closed(l->from, l->to);
      solve_from(l->from);
    }
    if (loops.stored() == 0) return;
    const double travelled = keyframes.back().travelled_m;
    if (const auto l = first_verified(loops.stored_candidates(graph, travelled - last_tie_m))) {
      closures.push_back({loops.stored_stamp(l->from), keyframes[l->to].stamp_ns, l->T_from_to, l->overlap, l->residual_m, l->offset_m, true});
      graph.add_tie({l->to, l->T_map_from, l->T_from_to, l->information});
      // From the last tie on, and from the older end of a closure of this run that reaches
      // across it (held outside the window, it would be left out of it).
      std::size_t from = last_tie_keyframe;
      for (std::size_t i = 0; i < graph.loops(); ++i) {
        if (graph.loop(i).to > from && graph.loop(i).from < from) from = graph.loop(i).from;
      }
      solve_from(from);
      last_tie_m = travelled;
      last_tie_keyframe = l->to;
    }
  }

  std::optional<LoopClosure> first_verified(const std::vector<LoopCandidate>& candidates) {
    for (const LoopCandidate& c : candidates) {
      ++stats.loop_candidates;
      const auto t0 = std::chrono::steady_clock::now();
      const auto verdict = loops.verify(c, graph);
      loop_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      if (const auto* r = std::get_if<LoopRejection>(&verdict)) {
        ++stats.loop_rejected[static_cast<std::size_t>(*r)];
        continue;
      }
      return std::get<LoopClosure>(verdict);
    }
    return std::nullopt;
  }

  /// The graph solved from keyframe `from` on (held up to it), with the fixes that hang from
  /// keyframes from there on.
  void solve_from(std::size_t from) {
    std::size_t first_fix = graph.fixes();
    while (first_fix > 0 && graph.fix(first_fix - 1).keyframe >= from) --first_fix;
    const PoseGraph::Report rep = graph.solve(from + 1, first_fix, std::max<std::size_t>(50, cfg.backend.max_iterations));
    solve_ms.push_back(rep.ms);
    ++stats.solves;
    travelled_since_solve = 0.0;
    var_since_solve = 0.0;
    if (placement && graph.fixes() > 0) {
      Placement pl = *placement;
      pl.T_enu_map = graph.placement();
      placement = pl;
    }
  }

  /// Closures in the graph: among this run's keyframes, and against the stored map's.
  [[nodiscard]] std::size_t closures_in_graph() const { return graph.loops() + graph.ties(); }

  /// The odometry's pose at `t` (interpolated), if it covers t without a gap of over a second.
  std::optional<Pose> odometry_at(std::int64_t t) const {
    if (odometry.empty() || t < odometry.front().first || t > odometry.back().first) return std::nullopt;
    std::size_t k = 0;
    while (k < odometry.size() && odometry[k].first < t) ++k;
    if (odometry[k].first == t) return odometry[k].second;
    const auto& [t0, p0] = odometry[k - 1];
    const auto& [t1, p1] = odometry[k];
    if (t1 - t0 > kMaxOdometryGap_ns) return std::nullopt;
    return interpolate(p0, p1, static_cast<double>(t - t0) / static_cast<double>(t1 - t0));
  }

  // ---- the fixes ----

  void on_fix(const drivers::GpsFix& f) {
    const std::int64_t t = f.utc_ns.value_or(f.stamp_ns);
    if (!std::isfinite(f.latitude_deg) || !std::isfinite(f.longitude_deg) || std::abs(f.latitude_deg) > 90.0 || std::abs(f.longitude_deg) > 180.0) return;
    // The VLP-16 repeats the last sentence in every position packet until the next: an epoch's
    // RMC and GGA are one fix (the GGA's height, HDOP and satellites kept).
    for (Pending& p : pending) {
      if (p.time_ns != t) continue;
      if (f.sentence == drivers::NmeaType::gga) merge(p, f);
      return;
    }
    if (last_time_ns && t <= *last_time_ns) {
      if (t < *last_time_ns) ++stats.rejected[static_cast<std::size_t>(FixRejection::stale)], ++stats.fixes;
      return;
    }
    Pending p;
    p.time_ns = t;
    p.geo = {f.latitude_deg, f.longitude_deg, 0.0};
    if (f.sentence == drivers::NmeaType::gga) merge(p, f);
    pending.push_back(p);
    ++stats.fixes;
    last_time_ns = t;
    drain();
  }

  static void merge(Pending& p, const drivers::GpsFix& f) {
    p.geo.lat_deg = f.latitude_deg;
    p.geo.lon_deg = f.longitude_deg;
    if (f.altitude_m && std::isfinite(*f.altitude_m)) {
      p.geo.alt_m = *f.altitude_m;
      p.has_height = true;
    }
    p.hdop = f.hdop;
    p.satellites = f.satellites;
  }

  void reject(FixRejection r) { ++stats.rejected[static_cast<std::size_t>(r)]; }

  /// A fix the odometry has passed: paired, checked, and into the graph.
  void take(const Pending& p) {
    const GpsFusionConfig& g = cfg.gps;
    const std::optional<Pose> at = odometry_at(p.time_ns);
    if (!at || keyframes.empty() || keyframes.front().stamp_ns > p.time_ns) return reject(FixRejection::unpaired);
    // The keyframe at or before the fix.
    auto it = std::upper_bound(keyframes.begin(), keyframes.end(), p.time_ns, [](std::int64_t t, const Keyframe& k) { return t < k.stamp_ns; });
    const auto kf = static_cast<std::size_t>(std::distance(keyframes.begin(), it) - 1);
    Paired q;
    q.time_ns = p.time_ns;
    q.geo = p.geo;
    q.has_height = p.has_height;
    q.keyframe = kf;
    q.lever = keyframes[kf].odometry.inverse() * (*at * lever_sensor);
    q.antenna_odometry = *at * lever_sensor;
    // A receiver that repeats its position while the vehicle moves is stuck.
    const bool same = last_geo && std::abs(last_geo->first.lat_deg - p.geo.lat_deg) < 1e-7 && std::abs(last_geo->first.lon_deg - p.geo.lon_deg) < 1e-7;
    const bool moved = last_geo && (last_geo->second - q.antenna_odometry).norm() > g.frozen_motion_m;
    if (!same || moved) last_geo = std::make_pair(p.geo, q.antenna_odometry);
    if (same && moved) return reject(FixRejection::frozen);
    if ((p.hdop && *p.hdop > g.max_hdop) || (p.satellites && static_cast<std::size_t>(*p.satellites) < g.min_satellites)) {
      return reject(FixRejection::low_quality);
    }
    q.sigma_h = g.uere_m * p.hdop.value_or(g.default_hdop);
    if (!placement) {
      unplaced.push_back(q);
      // Standing for hours before the map can be placed: the last ten minutes are enough.
      if (unplaced.size() > 600) unplaced.erase(unplaced.begin());
      place();
      return;
    }
    gate_and_add(q);
  }

  /// The first placement: a 2-D rigid fit of the antenna's odometry path to the fixes (GeoFit),
  /// once they are enough and span enough; then every fix held so far goes into the graph.
  void place() {
    GeoFit fit;
    for (const Paired& q : unplaced) {
      // The antenna's odometry position at the fix's time.
      Pose T = Pose::Identity();
      T.translation() = q.antenna_odometry;
      add_pair(fit, q.time_ns, T, q.geo, q.has_height);
    }
    const std::optional<GeoFrame> f = fit.solve(20, cfg.gps.min_span_m);
    if (!f) return;
    Placement pl;
    pl.origin = {f->lat_deg, f->lon_deg, f->alt_m};
    // The fit's heading about ENU's up, the map tilted as the mount tilts it.
    const Eigen::Quaterniond level = Eigen::Quaterniond::FromTwoVectors(up_in_map, Eigen::Vector3d::UnitZ());
    pl.T_enu_map.linear() = (Eigen::AngleAxisd(f->heading_deg * kDeg, Eigen::Vector3d::UnitZ()) * level).toRotationMatrix();
    placement = pl;
    enu.Reset(pl.origin.lat_deg, pl.origin.lon_deg, pl.origin.alt_m);
    graph.set_placement(pl.T_enu_map, up_in_map, cfg.gps.map_tilt_sigma_deg * kDeg);
    // The fit's own outlier rule for the fixes it was made from: 3 sigma, at least 5 m.
    const double limit = std::max(5.0, 3.0 * f->sigma_m);
    const std::vector<Paired> held = std::move(unplaced);
    unplaced.clear();
    for (const Paired& q : held) {
      const Eigen::Vector3d e = to_enu(q);
      const Eigen::Vector3d pred = pl.T_enu_map * q.antenna_odometry;
      if ((pred - e).head<2>().norm() > limit) {
        reject(FixRejection::gated);
        continue;
      }
      add(q, e);
    }
    solve();
  }

  Eigen::Vector3d to_enu(const Paired& q) const {
    double x = 0, y = 0, z = 0;
    enu.Forward(q.geo.lat_deg, q.geo.lon_deg, q.has_height ? q.geo.alt_m : placement->origin.alt_m, x, y, z);
    return {x, y, z};
  }

  /// The fix's sigmas and its bias's link to the previous fix's.
  PoseGraph::Fix factor(const Paired& q, const Eigen::Vector3d& e) const {
    const GpsFusionConfig& g = cfg.gps;
    PoseGraph::Fix f;
    f.keyframe = q.keyframe;
    f.lever = q.lever;
    f.enu = e;
    f.has_height = q.has_height;
    const Eigen::Vector3d sigma(q.sigma_h, q.sigma_h, q.sigma_h * g.vertical_ratio);
    f.white_sigma = sigma * std::sqrt(1.0 - g.correlated_share);
    f.bias_sigma = sigma * std::sqrt(g.correlated_share);
    f.phi = last_used_ns ? std::exp(-seconds(q.time_ns - *last_used_ns) / g.correlation_s) : 0.0;
    return f;
  }

  void add(const Paired& q, const Eigen::Vector3d& e) {
    graph.add_fix(factor(q, e));
    fix_times.push_back(q.time_ns);
    if (!first_used_ns) first_used_ns = q.time_ns;
    last_used_ns = q.time_ns;
    last_sigma_h = q.sigma_h;
    travelled_since_fix = 0.0;
    ++stats.used;
  }

  /// The chi-square gate: the fix against where the graph puts the antenna plus the bias it
  /// predicts, with the fix's white noise, the bias's innovation and the odometry's drift since
  /// the last fix used (horizontal; the height has its own sigma) as the innovation's covariance.
  void gate_and_add(const Paired& q) {
    const GpsFusionConfig& g = cfg.gps;
    const Eigen::Vector3d e = to_enu(q);
    const PoseGraph::Fix f = factor(q, e);
    const Pose key = graph.keyframe(q.keyframe);
    Eigen::Vector3d predicted = graph.placement() * (key * q.lever);
    if (graph.fixes() > 0) predicted += f.phi * graph.bias(graph.fixes() - 1);
    const Eigen::Vector3d r = e - predicted;
    // Since the graph was last solved: the keyframes after it are the odometry chained on.
    const double run = travelled_since_solve;
    const double drift = std::hypot(0.5, cfg.backend.across_drift_m(run));
    // The bias's step since the last fix, and how well its level is known after the fixes so far:
    // the best estimate of a Gauss-Markov level from T seconds of it has 2 tau / (T + 2 tau) of
    // its variance left (tools/bench/gps_floor.py), all of it just after the map was placed.
    const double seen_s = first_used_ns && last_used_ns ? seconds(*last_used_ns - *first_used_ns) : 0.0;
    const double level = 2.0 * g.correlation_s / (seen_s + 2.0 * g.correlation_s);
    Eigen::Vector3d var = f.white_sigma.cwiseAbs2() + (1.0 - f.phi * f.phi + level) * f.bias_sigma.cwiseAbs2();
    // ... and what the odometry's edges since then say of themselves (a lost or relocalised
    // sweep among them), the edge still open included.
    var.array() += drift * drift + var_since_solve + edge_cov.diagonal().tail<3>().maxCoeff();
    double d2 = r.x() * r.x() / var.x() + r.y() * r.y() / var.y();
    if (q.has_height) d2 += r.z() * r.z() / var.z();
    if (d2 <= g.gate_chi2) {
      gated_run.clear();
      add(q, e);
      solve();
      return;
    }
    reject(FixRejection::gated);
    gated_run.emplace_back(q, r);
    if (gated_run.size() < g.rejoin_fixes) return;
    // A run of gated fixes that agree with one another: the odometry has drifted beyond the gate
    // (a long outage); they are taken after all, and the graph rejoins them.
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& [p, res] : gated_run) mean += res;
    mean /= static_cast<double>(gated_run.size());
    bool agree = true;
    for (const auto& [p, res] : gated_run) {
      const Eigen::Vector3d d = res - mean;
      double c2 = d.x() * d.x() / var.x() + d.y() * d.y() / var.y();
      if (q.has_height) c2 += d.z() * d.z() / var.z();
      agree = agree && c2 <= g.gate_chi2;
    }
    if (!agree) {
      gated_run.erase(gated_run.begin());
      return;
    }
    // The odometry since the last fix used disagrees with them by the run's mean: its edges are
    // loosened by that much, spread over them.
    const std::size_t from_kf = graph.fixes() > 0 ? graph.fix(graph.fixes() - 1).keyframe : 0;
    graph.relax(from_kf, keyframes.size() - 1, mean.norm());
    for (const auto& [p, res] : gated_run) {
      --stats.rejected[static_cast<std::size_t>(FixRejection::gated)];
      add(p, to_enu(p));
    }
    gated_run.clear();
    ++stats.rejoined;
    solve();
  }

  // ---- the graph ----

  void solve() {
    if (graph.fixes() == 0) return;
    travelled_since_solve = 0.0;
    var_since_solve = 0.0;
    const std::int64_t from_ns = keyframes.back().stamp_ns - static_cast<std::int64_t>(cfg.backend.window_s * 1e9);
    auto kf = std::lower_bound(keyframes.begin(), keyframes.end(), from_ns, [](const Keyframe& k, std::int64_t t) { return k.stamp_ns < t; });
    const auto first_kf = static_cast<std::size_t>(std::distance(keyframes.begin(), kf));
    auto fx = std::lower_bound(fix_times.begin(), fix_times.end(), from_ns);
    const auto first_fix = static_cast<std::size_t>(std::distance(fix_times.begin(), fx));
    const PoseGraph::Report rep = graph.solve(first_kf, first_fix, cfg.backend.max_iterations);
    ++stats.solves;
    if (graph.tilt_rate_kept() && cfg.backend.tilt_rate_deg_per_100m > 0.0) ++stats.tilt_rate_kept_solves;
    solve_ms.push_back(rep.ms);
    // Keyframes added since the window's start keep their place relative to its end? They are
    // all in the window: nothing else to move.
    Placement pl = *placement;
    pl.T_enu_map = graph.placement();
    placement = pl;
    // Every 30 fixes while the baseline is under 2 km (as pceslamd's own fit: beyond it the
    // odometry's drift, not the fixes, limits a rigid placement, and each refit costs a pass
    // over all keyframes); finish() and stop() fit once more.
    if ((stats.used >= map_geo_fixes + 30 || !map_geo) && map_geo_span_m < 2000.0) fit_map_georeference();
    publish();
  }

  /// The odometry's frame, the map's, on the Earth: GeoFit's rigid fit of each keyframe's
  /// odometry pose to the graph's estimate of it (the lever arm, the fixes' bias and their
  /// heights already accounted for there), instead of to the raw fixes.
  void fit_map_georeference() {
    if (!placement || keyframes.empty()) return;
    GeoFit fit;
    const GeoFrame origin{placement->origin.lat_deg, placement->origin.lon_deg, placement->origin.alt_m, 0.0, 0.0, std::nullopt};
    const Pose T_enu_map = graph.placement();
    for (std::size_t i = 0; i < keyframes.size(); ++i) {
      add_pair(fit, keyframes[i].stamp_ns, keyframes[i].odometry, to_geodetic(origin, T_enu_map * graph.keyframe(i).translation()), true);
    }
    if (auto g = fit.solve(20, cfg.gps.min_span_m)) {
      map_geo = *g;
      map_geo_fixes = stats.used;
      map_geo_span_m = fit.span_m();
    }
  }

  void loop_counts(BackendStats& s) const {
    s.loop_closures = graph.loops();
    s.map_closures = graph.ties();
    s.loop_stored = loops.stored();
    s.loop_keyframes = loops.size();
    s.loop_bytes = loops.bytes();
    s.loop_forgotten = loops.forgotten();
  }

  /// The fused pose's horizontal sigma per axis (Correction::sigma_m), once placed.
  double current_sigma() const {
    // The slow part of the last fix's error stays (the white part averages away), plus the
    // odometry's drift since.
    const double s_h = last_sigma_h * std::sqrt(cfg.gps.correlated_share);
    return std::hypot(s_h, cfg.backend.heading_drift_m(travelled_since_fix));
  }

  void publish() {
    Correction c;
    const std::size_t last = keyframes.size() - 1;
    c.T_fused_odometry = graph.keyframe(last) * keyframes[last].odometry.inverse();
    c.placement = placement;
    c.map_georeference = map_geo;
    c.map_georeference_fixes = map_geo_fixes;
    if (placement) {
      const double since = last_used_ns ? seconds(keyframes[last].stamp_ns - *last_used_ns) : 1e9;
      c.basis = since <= cfg.gps.outage_s ? Basis::gps : Basis::outage;
      c.sigma_m = current_sigma();
    }
    c.loop_closures = closures_in_graph();
    BackendStats counts = stats;  // the solve times (solve_ms) only after finish()
    counts.keyframes = keyframes.size();
    loop_counts(counts);
    // The whole table only now and then: after a closure, every kTableEvery keyframes, at the end.
    std::shared_ptr<const KeyframeCorrections> t;
    if (final_table || closures_in_graph() != table_loops || keyframes.size() >= table_keyframes + KeyframeCorrections::kTableEvery) {
      auto k = std::make_shared<KeyframeCorrections>();
      k->stamp_ns.reserve(keyframes.size());
      k->T_fused_odometry.reserve(keyframes.size());
      for (std::size_t i = 0; i < keyframes.size(); ++i) {
        k->stamp_ns.push_back(keyframes[i].stamp_ns);
        k->T_fused_odometry.push_back(graph.keyframe(i) * keyframes[i].odometry.inverse());
      }
      k->placement = placement;
      k->fixes = graph.fixes();
      k->loop_closures = graph.loops();
      k->map_closures = graph.ties();
      k->solves = stats.solves + (final_solved ? 1 : 0);
      k->revision = ++table_revision;
      table_loops = closures_in_graph();
      table_keyframes = keyframes.size();
      t = std::move(k);
    }
    std::lock_guard lock(out_mutex);
    current = c;
    snapshot = std::move(counts);
    if (t) table = std::move(t);
  }

  const PipelineConfig cfg;
  Eigen::Vector3d lever_sensor = Eigen::Vector3d::Zero();
  Eigen::Vector3d up_in_map = Eigen::Vector3d::UnitZ();

  // The graph's side (the worker thread, or the caller's when not threaded).
  PoseGraph graph;
  LoopDetector loops;
  double last_loop_keyframe_m = 0.0;  ///< the travel to the last keyframe kept for loops
  std::uint32_t last_map_sweep = kNoSweep;  ///< the last sweep the map numbered
  double last_tie_m = 0.0;  ///< the travel to the last closure against the stored map (a continued map starts in it)
  std::size_t last_tie_keyframe = 0;
  std::vector<double> loop_ms;        ///< each candidate's verification (BackendStats::loop_ms after finish())
  std::vector<Closure> closures;
  std::vector<Keyframe> keyframes;
  std::deque<std::pair<std::int64_t, Pose>> odometry;
  Matrix6d edge_cov = Matrix6d::Zero();
  double travelled_since_fix = 0.0;
  double travelled_since_solve = 0.0;
  double var_since_solve = 0.0;  ///< the largest translation variance of the edges since the last solve, summed (m^2)
  double last_sigma_h = 1.0;   ///< the last fix used's horizontal sigma per axis (m)
  std::deque<Pending> pending;
  std::optional<std::int64_t> last_time_ns, first_used_ns, last_used_ns;
  std::optional<std::pair<Geodetic, Eigen::Vector3d>> last_geo;  ///< the last fix's position, and the antenna's by the odometry then
  std::vector<Paired> unplaced;
  std::vector<std::pair<Paired, Eigen::Vector3d>> gated_run;
  std::vector<std::int64_t> fix_times;  ///< of the fixes in the graph, in order
  std::optional<Placement> placement;
  std::optional<GeoFrame> map_geo;  ///< Correction::map_georeference
  std::size_t map_geo_fixes = 0;
  double map_geo_span_m = 0.0;  ///< the baseline map_geo was fitted over
  GeographicLib::LocalCartesian enu;
  BackendStats stats;
  std::vector<double> solve_ms;  ///< each window solve's time (BackendStats::solve_ms after finish())

  // Shared.
  mutable std::mutex out_mutex;
  Correction current;
  BackendStats snapshot;  ///< the counts as of the last publish()
  std::shared_ptr<const KeyframeCorrections> table;  ///< Backend::keyframe_corrections()
  std::vector<KeptKeyframe> kept_out;  ///< Backend::take_kept_keyframes()
  std::atomic<bool> hand_out{false};   ///< Backend::hand_out_keyframes()
  // publish()'s bookkeeping of the table (the graph's side).
  std::size_t table_loops = 0, table_keyframes = 0;
  std::uint64_t table_revision = 0;
  bool final_table = false;  ///< finish(): the table of the final estimate
  bool final_solved = false;  ///< finish() solved the whole graph
  std::mutex queue_mutex;
  std::condition_variable queue_cv;
  std::deque<Event> queue;
  bool stopping = false;
  bool discard = false;  ///< stop(): what is still queued is dropped
  std::thread worker;
  bool finished = false;
};

Backend::Backend(const PipelineConfig& config, bool threaded, std::vector<KeptKeyframe> stored)
    : impl_(std::make_unique<Impl>(config, threaded, std::move(stored))) {}
Backend::~Backend() = default;

void Backend::add_sweep(const SweepResult& r) {
  SweepEvent e;
  e.stamp_ns = r.stamp_ns;
  e.pose = r.pose;
  e.cloud = r.cloud;
  e.map_sweep = r.map_sweep;
  if (!r.still) e.icp_cov = icp_covariance(r, impl_->cfg);
  impl_->push(std::move(e));
}

void Backend::add_fix(const drivers::GpsFix& fix) {
  if (!impl_->cfg.gps.fusion) return;
  impl_->push(fix);
}

Correction Backend::correction() const {
  std::lock_guard lock(impl_->out_mutex);
  return impl_->current;
}

void Backend::finish() {
  Impl& m = *impl_;
  if (m.finished) return;
  m.stop_worker();
  // The last epochs: complete now (nothing more comes); after the odometry's end, unpaired.
  while (!m.pending.empty()) {
    const Pending p = m.pending.front();
    m.pending.pop_front();
    m.take(p);
  }
  if (m.graph.fixes() > 0 || m.closures_in_graph() > 0) {
    const PoseGraph::Report rep = m.graph.solve(1, 0, std::max<std::size_t>(100, m.cfg.backend.max_iterations));
    m.stats.final_solve_ms = rep.ms;
    m.final_solved = true;
    m.stats.tilt_rate_deg_per_100m = m.graph.tilt_rate() * 100.0 / kDeg;
    m.stats.tilt_rate_chi2 = m.graph.tilt_rate_chi2();
    if (m.placement && m.graph.fixes() > 0) {
      Placement pl = *m.placement;
      pl.T_enu_map = m.graph.placement();
      m.placement = pl;
      m.fit_map_georeference();
    }
  }
  m.final_table = true;
  if (!m.keyframes.empty()) m.publish();
  m.finished = true;
}

void Backend::stop() {
  Impl& m = *impl_;
  if (m.finished) return;
  {
    std::lock_guard lock(m.queue_mutex);
    m.discard = true;
  }
  m.stop_worker();
  m.fit_map_georeference();  // the graph as the last solve left it
  m.finished = true;
}

Pose Backend::final_pose(std::int64_t stamp_ns, const Pose& odometry) const {
  const Impl& m = *impl_;
  // No fix and no closure in the graph: nothing has moved, and the odometry stays as it is, to the bit.
  if (m.keyframes.empty() || (m.graph.fixes() == 0 && m.closures_in_graph() == 0)) return odometry;
  return correction_in_time(
             m.keyframes.size(), stamp_ns, [&](std::size_t i) { return m.keyframes[i].stamp_ns; },
             [&](std::size_t i) { return m.graph.keyframe(i) * m.keyframes[i].odometry.inverse(); }) *
         odometry;
}

Pose KeyframeCorrections::at(std::int64_t t) const {
  if (stamp_ns.empty()) return Pose::Identity();
  return correction_in_time(
      stamp_ns.size(), t, [&](std::size_t i) { return stamp_ns[i]; }, [&](std::size_t i) { return T_fused_odometry[i]; });
}

std::shared_ptr<const KeyframeCorrections> Backend::keyframe_corrections() const {
  std::lock_guard lock(impl_->out_mutex);
  return impl_->table;
}

bool Backend::corrects() const { return impl_->graph.fixes() > 0 || impl_->closures_in_graph() > 0; }

void Backend::hand_out_keyframes() { impl_->hand_out = true; }

std::vector<KeptKeyframe> Backend::take_kept_keyframes() {
  std::lock_guard lock(impl_->out_mutex);
  return std::exchange(impl_->kept_out, {});
}

std::optional<Placement> Backend::placement() const {
  if (!impl_->finished && impl_->worker.joinable()) return correction().placement;
  return impl_->placement;
}

std::optional<GeoFrame> Backend::map_georeference() const {
  if (!impl_->finished && impl_->worker.joinable()) return correction().map_georeference;
  return impl_->map_geo;
}

BackendStats Backend::stats() const {
  if (!impl_->finished && impl_->worker.joinable()) {
    std::lock_guard lock(impl_->out_mutex);
    return impl_->snapshot;
  }
  BackendStats s = impl_->stats;
  s.keyframes = impl_->keyframes.size();
  s.solve_ms = impl_->solve_ms;
  s.loop_ms = impl_->loop_ms;
  impl_->loop_counts(s);
  return s;
}

std::vector<Backend::Closure> Backend::closures() const {
  if (!impl_->finished) throw std::logic_error("Backend::closures before finish() or stop()");
  return impl_->closures;
}

}  // namespace pceslam::pipeline
