#include "pceslam/pipeline/odometry.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <tuple>

namespace pceslam::pipeline {
namespace {

using Clock = std::chrono::steady_clock;

/// Milliseconds since the last lap.
class Stopwatch {
 public:
  double lap() {
    const auto now = Clock::now();
    const double ms = std::chrono::duration<double, std::milli>(now - t_).count();
    t_ = now;
    return ms;
  }

 private:
  Clock::time_point t_ = Clock::now();
};

constexpr double kPi = 3.14159265358979;
/// Rotation errors weigh as the displacement they cause at this range (m): the range of most
/// of the features the map registration pairs.
constexpr double kLeverM = 20.0;
/// A local map this small holds nothing to register against (the first sweeps of a new map).
constexpr std::size_t kMinMapPoints = 50;

/// Re-orthonormalises the rotation (products of many poses drift from SO(3)).
Pose normalised(const Pose& p) {
  Pose out = p;
  out.linear() = Eigen::Quaterniond(p.linear()).normalized().toRotationMatrix();
  return out;
}

double angle_of(const Pose& d) { return Eigen::AngleAxisd(d.linear()).angle(); }

/// A pose's error as one length: translation plus rotation as the displacement at kLeverM.
double deviation(const Pose& from, const Pose& to) {
  const Pose d = from.inverse() * to;
  return d.translation().norm() + kLeverM * angle_of(d);
}

}  // namespace

const char* to_string(Track t) {
  switch (t) {
    case Track::starting: return "starting";
    case Track::tracking: return "tracking";
    case Track::bridged: return "bridged";
    case Track::relocalised: return "relocalised";
    case Track::lost: return "lost";
    case Track::restarted: return "restarted";
  }
  return "?";
}

const char* to_string(Refusal r) {
  switch (r) {
    case Refusal::none: return "none";
    case Refusal::pairs: return "pairs";
    case Refusal::residual: return "residual";
    case Refusal::paired: return "paired";
    case Refusal::jump: return "jump";
  }
  return "?";
}

/// Where this sweep's end is expected, and how sure that is.
struct Odometry::Prediction {
  Pose motion = Pose::Identity();  ///< from the last sweep's end to this one's
  Pose pose = Pose::Identity();    ///< T_world_sensor at this sweep's end: pose_ * motion
  double sigma_m = 0.0;            ///< how wrong its position may be (m; the recent errors with rotation as the displacement at kLeverM)
  double sigma_icp_m = 0.0;        ///< ... and the points ICP pairs, its heading's error as the displacement at kLeverM added
  double sigma_yaw_deg = 0.0;      ///< how wrong its heading may be
  double unseen_s = 0.0;           ///< time since the last registration taken, beyond this sweep's own
  double sweeps_since_good = 1.0;  ///< that time in sweeps (1: the last sweep was registered, no gap)
  std::vector<MotionEstimate> batches;  ///< the ring batches' sweep-to-sweep estimates (Deskew::batch)
  std::vector<bool> batch_ok;
};

/// The mapping features as measured, with their times and intensities, and motion-corrected to
/// the sweep's end; the edges first (`edges` of them), then the planes.
struct Odometry::Deskewed {
  std::vector<Eigen::Vector3f> raw, points;
  std::vector<float> times;
  std::vector<std::uint8_t> intensity;
  std::size_t edges = 0;
};

/// The points registered: one per source voxel, deskewed at the prediction, and as measured.
struct Odometry::Source {
  std::vector<Eigen::Vector3f> deskewed, raw;
  std::vector<float> times;
};

Odometry::Odometry(const PipelineConfig& config, std::size_t rings, TileBackend* tiles)
    : config_(config), rings_(rings), map_(std::make_unique<LocalMap>(config.mapping, tiles)) {}

void Odometry::start_at(const Pose& T_world_sensor, const std::optional<PoseSearch>& search) {
  if (count_ > 0) throw std::logic_error("Odometry::start_at after the first sweep");
  pose_ = normalised(T_world_sensor);
  map_->seed(pose_.translation());
  seeded_ = true;
  search_ = search;
}

Odometry::~Odometry() = default;

void Odometry::number_sweeps_from(std::uint32_t first) {
  if (count_ > 0) throw std::logic_error("Odometry::number_sweeps_from after the first sweep");
  first_sweep_ = first;
}

SweepResult Odometry::process(const drivers::Sweep& sweep, const PoseSink& on_pose) {
  Stopwatch total, step;
  SweepResult res;
  res.index = count_;
  // Numbers run out after 2^32 - 1 sweeps (13.6 years at 10 Hz); beyond, points are not numbered.
  const std::uint64_t number = first_sweep_ + count_;
  res.map_sweep = number < kNoSweep ? static_cast<std::uint32_t>(number) : kNoSweep;
  res.stamp_ns = sweep.end_ns;
  if (count_ > 0) res.gap_s = static_cast<double>(std::max<std::int64_t>(0, sweep.start_ns - last_end_ns_)) * 1e-9;

  FeatureSet f = extract(sweep, res);
  res.ms.features = step.lap();
  const Prediction pred = predict(sweep, f, res);
  res.ms.sweep_to_sweep = step.lap();
  Deskewed deskewed = deskew_features(f, pred);
  res.ms.deskew = step.lap();
  const std::shared_ptr<MapSnapshot> snap = count_ > 0 || seeded_ ? map_->take(&res.ms.map_wait) : nullptr;
  if (snap) {
    res.ms.map_build = snap->build_ms;
    res.ms.map_base_build = snap->base_build_ms;
    res.map_points = snap->size();
  }
  step.lap();
  const Source src = source_filter(deskewed);
  register_sweep(src, snap, pred, res);
  res.motion = pose_.inverse() * res.pose;  // before the pose goes out: its velocity
  res.ms.sweep_to_map = step.lap();
  if (on_pose) on_pose(res);  // the pose is out; the map update follows
  update(std::move(deskewed), res);
  res.ms.map_update = step.lap();
  ++count_;
  res.ms.total = total.lap();
  return res;
}

/// Features (LOAM's smoothness per ring); each point's time becomes its fraction of the interval
/// from the last sweep's end to this one's, so that after a gap the motion model spans the gap.
FeatureSet Odometry::extract(const drivers::Sweep& sweep, SweepResult& res) const {
  FeatureSet f = extract_features(sweep, rings_, config_.features);
  const double interval = count_ > 0 ? static_cast<double>(sweep.end_ns - last_end_ns_) : 0.0;
  const double span = static_cast<double>(sweep.end_ns - sweep.start_ns);
  const bool gap = count_ > 0 && sweep.start_ns > last_end_ns_ && interval > span;
  const auto u0 = static_cast<float>(gap ? 1.0 - span / interval : 0.0);
  for (auto* v : {&f.edges, &f.planes, &f.map_edges, &f.map_planes}) {
    for (auto& p : *v) {
      if (config_.deskew == Deskew::none) p.time = 1.0F;  // already motion-compensated: as measured at the end
      else if (gap) p.time = u0 + p.time * (1.0F - u0);
    }
  }
  res.edges = f.edges.size();
  res.planes = f.planes.size();
  return f;
}

/// The prediction: constant velocity scaled to the time since the last sweep, or the ring
/// batches' sweep-to-sweep estimates (one oneTBB task each) fused by their information; its
/// uncertainty grows with the time no registration was taken.
Odometry::Prediction Odometry::predict(const drivers::Sweep& sweep, const FeatureSet& f, SweepResult& res) {
  Prediction pred;
  const std::int64_t interval = res.stamp_ns - last_end_ns_;
  const TrackingConfig& tc = config_.tracking;
  // The last motion scaled to the time since the last sweep: after a dropped sweep or lost
  // packets the vehicle moved for longer. An interval within 1 % of the last one (the cut's
  // jitter of a firing or two, 0.05-0.1 %) keeps the motion as it is: the difference is below
  // what ICP resolves, and the clean path's trajectory stays the same bits.
  if (count_ > 0 && velocity_ns_ > 0 && std::abs(static_cast<double>(interval - velocity_ns_)) > 0.01 * static_cast<double>(velocity_ns_)) {
    // Over more than two sweeps, the mean velocity of the last registered ones: one sweep's
    // error, scaled by a long gap, grows with it (a sweep 0.25 m off before 10 s of silence on
    // the demo drive left the prediction 30 m off, beyond the search).
    Vector6d velocity = twist(velocity_);
    auto per_ns = static_cast<double>(velocity_ns_);
    if (interval > 2 * velocity_ns_ && recent_motions_.size() > 1) std::tie(velocity, per_ns) = recent_motion();
    const auto scaled = [&](double ns) { return from_twist(velocity * (ns / per_ns)); };
    pred.motion = scaled(static_cast<double>(interval));
    // Over a gap longer than can be bridged the heading turns no further than over the bridge:
    // a car's turn does not last (its yaw rate held for 10 s turned the demo drive 35 degrees off).
    const double bridge_ns = tc.turn_hold_s * 1e9;
    if (static_cast<double>(interval - velocity_ns_) > bridge_ns) pred.motion.linear() = scaled(bridge_ns + static_cast<double>(velocity_ns_)).linear();
  } else {
    pred.motion = velocity_;
  }
  if (previous_ && config_.sweep_to_sweep.enabled) {
    // The ring batches against the last sweep, the constant velocity a term of each batch's
    // cost (none before the first registration: no velocity has been measured yet).
    const double ratio = velocity_ns_ > 0 ? static_cast<double>(interval) / static_cast<double>(velocity_ns_) : 1.0;
    MotionPrior prior = constant_velocity_prior(pred.motion, ratio, config_.sweep_to_sweep);
    if (registrations_ == 0) prior.information.setZero();
    SweepToSweep s2s = estimate_sweep_to_sweep(f.edges, f.planes, rings_, *previous_, prior, config_.sweep_to_sweep);
    pred.motion = s2s.motion;
    res.s2s_degenerate = s2s.degenerate;
    res.ms.batch_max = s2s.batch_max_ms;
    res.ms.batch_sum = s2s.batch_sum_ms;
    pred.batches = std::move(s2s.batches);
    pred.batch_ok = std::move(s2s.batch_ok);
  }
  pred.pose = pose_ * pred.motion;
  res.prediction_motion = pred.motion;

  // Uncertainty: the recent prediction errors per sweep (the first registration starts from
  // standing still: the configured guess), times the sweeps since the last registration taken,
  // plus what an unseen change of velocity adds (a t^2 / 2) over the time beyond this sweep.
  const double steady = registrations_ == 0 ? config_.mapping.initial_prediction_sigma_m : std::sqrt(prediction_dev2_);
  const auto span = static_cast<double>(sweep.end_ns - sweep.start_ns);
  const double since_good = count_ > 0 ? static_cast<double>(res.stamp_ns - good_end_ns_) : span;
  pred.sweeps_since_good = span > 0 ? std::max(1.0, since_good / span) : 1.0;
  pred.unseen_s = std::max(0.0, since_good - span) * 1e-9;
  const double t2 = 0.5 * pred.unseen_s * pred.unseen_s;
  pred.sigma_m = steady * pred.sweeps_since_good + tc.accel_mps2 * t2;
  pred.sigma_icp_m = pred.sigma_m + kLeverM * tc.yaw_accel_dps2 * t2 * kPi / 180.0;
  pred.sigma_yaw_deg = steady * pred.sweeps_since_good / kLeverM * 180.0 / kPi + tc.yaw_accel_dps2 * t2;
  res.prediction_sigma_m = pred.sigma_icp_m;
  return pred;
}

/// Motion correction of the mapping features to the sweep's end, with the motion to the
/// prediction (written as ICP's first association writes it, so that ICP starts from these
/// points, the same bits); Deskew::batch with each ring batch's own sweep-to-sweep motion.
Odometry::Deskewed Odometry::deskew_features(const FeatureSet& f, const Prediction& pred) const {
  Deskewed d;
  const std::size_t n = f.map_edges.size() + f.map_planes.size();
  d.edges = f.map_edges.size();
  d.raw.reserve(n);
  d.times.reserve(n);
  d.intensity.reserve(n);
  std::vector<std::uint8_t> batch;
  const std::size_t nb = std::max<std::size_t>(1, config_.sweep_to_sweep.batches);
  const bool per_batch = config_.deskew == Deskew::batch && !pred.batches.empty();
  for (const auto* v : {&f.map_edges, &f.map_planes}) {
    for (const auto& p : *v) {
      d.raw.push_back(p.p);
      d.times.push_back(p.time);
      d.intensity.push_back(p.intensity);
      if (per_batch) batch.push_back(static_cast<std::uint8_t>(ring_batch(p.ring, rings_, nb)));
    }
  }
  if (config_.deskew == Deskew::none) {
    d.points = d.raw;
    return d;
  }
  const Pose whole = pose_.inverse() * pred.pose;
  std::vector<SweepMotion> motions;
  if (per_batch) {
    for (std::size_t b = 0; b < nb; ++b) motions.emplace_back(pred.batch_ok[b] ? pred.batches[b].motion : whole);
  } else {
    motions.emplace_back(whole);
  }
  deskew(d.raw, d.times, motions, batch, d.points);
  return d;
}

/// The points registered: one per voxel (the first), so that dense surfaces close by do not dominate.
Odometry::Source Odometry::source_filter(const Deskewed& d) const {
  Source src;
  const double v = config_.mapping.source_voxel_m;
  VoxelKeySet seen;
  seen.reserve(d.points.size());
  for (std::size_t i = 0; i < d.points.size(); ++i) {
    if (v > 0 && !seen.insert(voxel_key(d.points[i], v))) continue;
    src.deskewed.push_back(d.points[i]);
    src.raw.push_back(d.raw[i]);
    src.times.push_back(d.times[i]);
  }
  return src;
}

/// Why a registration is not taken (Refusal::none: it is): too few pairs, a residual or a share
/// of points paired unlike the recent registrations', or farther from the prediction than the
/// vehicle can have moved away from it.
Refusal Odometry::refusal(const IcpResult& icp, const Prediction& pred, std::size_t points) const {
  const TrackingConfig& tc = config_.tracking;
  if (!icp.pose.matrix().allFinite() || icp.correspondences < tc.min_pairs) return Refusal::pairs;
  // A registration into the wrong place leaves larger residuals than the recent ones: 2 m on the
  // demo drive after a 1 s gap (ICP from a prediction 7 m uncertain), against 3 cm. (Not
  // converging is no reason by itself: a few good sweeps a minute end at the iteration limit.)
  const bool recent = segment_registrations_ > 0;  // else nothing to compare with: a new map, or one restarted
  if (recent && icp.mean_error > std::max(tc.min_error_gate_m, tc.max_error_ratio * error_mean_)) return Refusal::residual;
  if (recent && paired_share(icp, points) < tc.min_paired_ratio * paired_mean_) return Refusal::paired;
  // The first registration in a stored map: the map holds the place, so a right start pairs most
  // of the points and a wrong one few (the search's best candidate is ICP's start here, so the
  // jump below cannot tell).
  if (!recent && seeded_ && paired_share(icp, points) < tc.min_stored_paired_share) return Refusal::paired;
  const Pose d = pred.pose.inverse() * icp.pose;
  const bool near = d.translation().norm() < tc.max_jump_m + 3.0 * pred.sigma_m &&
                    angle_of(d) * 180.0 / kPi < tc.max_jump_deg + 3.0 * pred.sigma_yaw_deg;
  return near ? Refusal::none : Refusal::jump;
}

/// The pose search around the prediction, over 3 sigma of it (bounded), on a grid coarsened to
/// stay within the candidate budget.
PoseSearchResult Odometry::search_around(const Source& src, const MapSnapshot& snap, const Prediction& pred) const {
  const TrackingConfig& tc = config_.tracking;
  PoseSearch s;
  s.radius_m = std::clamp(3.0 * pred.sigma_m, s.step_m, std::max(s.step_m, tc.max_search_radius_m));
  s.yaw_range_deg = std::min(tc.max_search_yaw_deg, std::max(5.0, 3.0 * pred.sigma_yaw_deg));
  const auto count = [&] {
    const double n = 2.0 * std::floor(s.radius_m / s.step_m) + 1.0;
    return n * n * (2.0 * std::floor(s.yaw_range_deg / s.yaw_step_deg) + 1.0);
  };
  // Coarser in both until within the budget (at the end: the prediction alone). ICP from each
  // candidate pairs as far as the grid's spacing, so a coarser grid still covers the area.
  while (count() > static_cast<double>(tc.max_search_candidates)) {
    if (s.step_m <= s.radius_m) s.step_m *= 1.25;
    if (s.yaw_step_deg <= s.yaw_range_deg) s.yaw_step_deg *= 1.25;
    if (s.step_m > s.radius_m && s.yaw_step_deg > s.yaw_range_deg) break;
  }
  return search_pose(src.deskewed, snap, pred.pose, s, config_.mapping);
}

/// Sweep-to-map: ICP from the prediction, with the points deskewed again as it moves
/// (Deskew::continuous); the pose searched for at the start in a stored map, or when ICP's
/// result is not taken. Sets the pose and the track.
void Odometry::register_sweep(const Source& src, const std::shared_ptr<MapSnapshot>& snap, const Prediction& pred,
                              SweepResult& res) {
  res.source_points = src.deskewed.size();
  res.pose = pred.pose;
  if (!snap || snap->size() < kMinMapPoints) {
    res.track = count_ == 0 || (registrations_ == 0 && !seeded_) ? Track::starting : Track::lost;
    return;
  }
  Prediction from = pred;
  // Where the sweep starts: the last pose, or the start search's candidate. It becomes the last
  // pose only once the registration from it is taken (a refused candidate left as the last pose
  // made the motion to the dead-reckoned pose the velocity: a localisation started 16 m off ran
  // away by 480 m in 30 s, turning).
  Pose sweep_start = pose_;
  if (search_ && registrations_ == 0) {
    // Starting in a stored map from a rough pose: search around it; the sweep starts there too
    // (the first sweep is taken as still: no motion to deskew with).
    const PoseSearchResult found = search_pose(src.deskewed, *snap, pred.pose, *search_, config_.mapping);
    res.searched = found.candidates;
    if (found.best.correspondences >= config_.tracking.min_pairs && found.best.pose.matrix().allFinite()) {
      from.pose = sweep_start = normalised(found.best.pose);
    }
  }
  const bool redeskew = config_.deskew == Deskew::continuous;
  // The sweep's motion may differ from constant velocity by what acceleration changes over the
  // interval since the last sweep (a T^2: braking at accel_mps2 over the last and this one).
  const double interval_s = count_ > 0 ? static_cast<double>(res.stamp_ns - last_end_ns_) * 1e-9 : 0.0;
  const TrackingConfig& tc = config_.tracking;
  // The sweep starts at the last pose, within its error; while lost that pose is dead-reckoned,
  // so the start is as uncertain. Its motion is `velocity` (the last one), within what
  // acceleration changes. Without a velocity (the first registration) the points are deskewed
  // with the prediction's (standing still) and the start moves with the end; that pose gives
  // the velocity, and ICP runs again with it. (Estimating the start and a free motion from one
  // sweep, the static VeloView capture ran away: 0.16 m and 56 degrees per sweep. Held at the
  // standing start's motion, a car pulling away at 15 m/s stayed at 4 m/s.) Only a last pose
  // that is known gives that velocity: a searched or dead-reckoned one is off by what ICP
  // corrects, and the correction is no motion (from 16 m off, it gave 38 m/s).
  const MappingConfig& mc = config_.mapping;
  const bool start_known = !lost_ && !(seeded_ && registrations_ == 0);
  auto icp_from = [&](const Pose& start, double sigma, bool deskewed_at_start, const Pose* velocity) {
    const bool loose_start = lost_ || !velocity;
    const IcpDeskew continuous{src.times,
                               sweep_start,
                               deskewed_at_start ? &src.deskewed : nullptr,
                               velocity ? velocity : &pred.motion,
                               std::max(1e-3, tc.accel_mps2 * interval_s * interval_s),
                               std::max(0.01, tc.yaw_accel_dps2 * interval_s * interval_s),
                               loose_start ? std::max(mc.continuity_sigma_m, sigma) : mc.continuity_sigma_m,
                               loose_start ? std::max(mc.continuity_sigma_deg, pred.sigma_yaw_deg) : mc.continuity_sigma_deg};
    IcpResult r = register_to_map(redeskew ? src.raw : src.deskewed, *snap, start, config_.mapping, redeskew ? &continuous : nullptr, sigma);
    if (redeskew && !velocity && start_known && r.pose.matrix().allFinite()) {
      const Pose found = sweep_start.inverse() * r.pose;
      const IcpDeskew with_velocity{src.times, sweep_start, nullptr, &found, continuous.motion_sigma_m, continuous.motion_sigma_deg,
                                    mc.continuity_sigma_m, mc.continuity_sigma_deg};
      r = register_to_map(src.raw, *snap, r.pose, config_.mapping, &with_velocity, sigma);
    }
    return r;
  };
  const Pose* velocity = registrations_ > 0 ? &pred.motion : nullptr;
  // After a gap or a search ICP ran with a widened reach, whose residuals are not comparable with
  // the recent ones: it settles again at the usual reach before the residual gate.
  const double usual_sigma = std::sqrt(prediction_dev2_);
  auto settled = [&](const IcpResult& wide) { return icp_from(wide.pose, usual_sigma, false, velocity); };
  // (Not when only the recent errors widened the reach, a swerve with no gap: settling those
  // moved urban-loop from 0.114 to 0.135 m. Their residuals may exceed the gate's, which then
  // refuses them and searches: the safe side.)
  const bool unusual = registrations_ > 0 && (res.gap_s > 0.0 || lost_);
  // ICP from the prediction first, however uncertain the prediction: after a gap the vehicle is
  // most often near where constant velocity puts it, and the gates below tell a wrong basin.
  // (Searching at once beyond 1 m of uncertainty, half a second without data, cost 100-200 ms a
  // sweep: a daemon that drops sweeps under overload made gaps of its own, each searched, so it
  // dropped more; one sweep in six of urban-loop took 29 s with 228 searches, 2.5 s without, ATE
  // 0.140 against 0.133 m; the tunnel 191 m against 0.30 m, its axis misplaced by the search.)
  res.icp = icp_from(from.pose, from.sigma_icp_m, res.searched == 0, velocity);
  if (unusual && res.icp.pose.matrix().allFinite()) res.icp = settled(res.icp);
  res.refused = refusal(res.icp, from, src.deskewed.size());
  bool taken = res.refused == Refusal::none;
  if (taken) res.track = count_ == 0 ? Track::starting : res.gap_s > 0.0 ? Track::bridged : Track::tracking;
  // While lost, a search at most every search_interval_s of data: each costs seconds, and the
  // sweeps between are dead-reckoned.
  const bool may_search = !lost_ || res.stamp_ns - last_search_ns_ >= static_cast<std::int64_t>(config_.tracking.search_interval_s * 1e9);
  // Taken after a gap, but with residuals a few times the recent ones: a turn begun within the
  // gap may have put ICP into the wrong basin (1.4 s gaps on urban-loop: 41 degrees off at a
  // junction, residual 3.3 times the recent ones, and the track never came back: ATE 132 m).
  // A search around the prediction may find a better one; the lower residual is taken. (Refusing
  // such results outright, max_error_ratio 3, lost more than it saved: repeated-streets with
  // 2 s gaps 2.5 -> 8.0 m.) Not while behind the input: at 30 times the sensor rate such a
  // search took 420 ms, 12 s of data went by unseen, and the track was lost.
  if (taken && !behind_ && res.gap_s > 0.0 && segment_registrations_ > 0 && may_search &&
      res.icp.mean_error > std::max(tc.min_error_gate_m, tc.doubt_error_ratio * error_mean_)) {
    last_search_ns_ = res.stamp_ns;
    const PoseSearchResult found = search_around(src, *snap, pred);
    res.searched += found.candidates;
    IcpResult other = settled(found.best);
    if (refusal(other, pred, src.deskewed.size()) == Refusal::none && other.mean_error < res.icp.mean_error) {
      res.icp = other;
      res.track = Track::relocalised;
    }
  }
  if (!taken && count_ > 0 && may_search) {
    // Found again by searching around the prediction, then ICP from the best candidate.
    last_search_ns_ = res.stamp_ns;
    const PoseSearchResult found = search_around(src, *snap, pred);
    res.searched += found.candidates;
    res.icp = settled(found.best);
    taken = refusal(res.icp, pred, src.deskewed.size()) == Refusal::none;
    if (taken) res.track = Track::relocalised;
  }
  if (!taken) {
    // Until a first registration is taken, a new map is still starting (too few points, a
    // sensor that sees little): the sweep adds to it. Later, or in a stored map, the track is lost.
    res.track = count_ == 0 || (registrations_ == 0 && !seeded_) ? Track::starting : Track::lost;
    // Lost for restart_after_s, searched for again in vain, and the vehicle may be farther off
    // than a search reaches: no search finds it any more (the dead reckoning drifts on: 44 m
    // after 30 s of silence on the demo drive). A new map continues from here, as it started;
    // a stored map (continued or localised in) is not written with an offset: it stays lost.
    const bool beyond_reach = 3.0 * pred.sigma_m > tc.max_search_radius_m;
    const bool long_lost = static_cast<double>(res.stamp_ns - good_end_ns_) >= tc.restart_after_s * 1e9;
    if (res.track == Track::lost && lost_ && res.searched > 0 && beyond_reach && long_lost && config_.mapping.update_map && !seeded_) {
      res.track = Track::restarted;
      segment_registrations_ = 0;  // the gates compare with the restarted map's own registrations
    }
    return;
  }
  res.registered = true;
  // A registration from a last pose that was not known (dead-reckoned while lost, or searched
  // for at the start in a stored map) measures where the sweep is, not how fast it moves: the
  // start it estimates is free, and a wrong place (a street repeating itself) separates start and
  // end at will. The velocity stays the one the dead reckoning had; the next registration, from a
  // known pose, measures it. (The correction taken as velocity, 38 m/s from one found 13 m off,
  // ran a localisation started 16 m off away by 300 m in 15 s.)
  pose_ = start_known ? sweep_start : normalised(res.icp.pose * pred.motion.inverse());
  res.pose = res.icp.pose;
  hold_still(pred, interval_s, res);
  search_.reset();  // the start's search is done
  // The prediction's error per sweep, for the next uncertainty (a gap's error spread over it).
  const double dev = deviation(pred.pose, res.pose) / pred.sweeps_since_good;
  prediction_dev2_ = registrations_ == 0 ? dev * dev : 0.7 * prediction_dev2_ + 0.3 * dev * dev;
  const bool first = segment_registrations_ == 0;
  const double share = paired_share(res.icp, src.deskewed.size());
  if (!first) {
    res.error_ratio = res.icp.mean_error / std::max(error_mean_, 1e-9);
    res.paired_ratio = share / std::max(paired_mean_, 1e-9);
  }
  error_mean_ = first ? res.icp.mean_error : 0.9 * error_mean_ + 0.1 * res.icp.mean_error;
  paired_mean_ = first ? share : 0.9 * paired_mean_ + 0.1 * share;
  ++registrations_;
  ++segment_registrations_;
}

/// Standstill (a zero-velocity update): while the sweeps' registrations show no motion from the
/// pose where the sensor came to rest, the pose stays that one. Only from a pose tracked without
/// a gap, and when the vehicle was slow enough to
/// stop within the sweep (its last motion within 3 sigma of what acceleration changes over the
/// interval), and only where the points would show a motion of standstill.resolution_m (and
/// _deg) in every direction: a degenerate scene (a tunnel's axis) shows no motion while the
/// vehicle drives.
void Odometry::hold_still(const Prediction& pred, double interval_s, SweepResult& res) {
  const TrackingConfig& tc = config_.tracking;
  const StandstillConfig& sc = config_.standstill;
  const Vector6d v = twist(pred.motion);
  const bool slow = v.tail<3>().norm() <= 3.0 * tc.accel_mps2 * interval_s * interval_s &&
                    v.head<3>().norm() * 180.0 / kPi <= 3.0 * tc.yaw_accel_dps2 * interval_s * interval_s;
  const StandstillTest t = standstill_test(rest_pose_ ? *rest_pose_ : pose_, res.icp);
  const double bound = std::sqrt(sc.max_d2);
  const bool observable = bound * t.worst_sigma_m <= sc.resolution_m && bound * t.worst_sigma_deg <= sc.resolution_deg;
  res.still_d2 = t.d2;
  res.still = sc.enabled && res.track == Track::tracking && slow && observable && t.d2 < sc.max_d2;
  if (!res.still) {
    rest_pose_.reset();
    return;
  }
  if (!rest_pose_) rest_pose_ = pose_;
  res.pose = *rest_pose_;
}

/// The summed motions of the recent registered sweeps and the time they span (ns).
std::pair<Vector6d, double> Odometry::recent_motion() const {
  Vector6d sum = Vector6d::Zero();
  double ns = 0.0;
  for (const auto& [v, dt] : recent_motions_) {
    sum += v;
    ns += static_cast<double>(dt);
  }
  return {sum, ns};
}

/// Transform integration and the map update: the map thread inserts the points and prepares the
/// local map around the next sweep's predicted position while this thread goes on. A lost
/// sweep adds nothing to the map.
void Odometry::update(Deskewed d, SweepResult& res) {
  const Pose m = res.motion;
  // Continuous deskew: the points again with the motion ICP estimated (the map gets them as
  // ICP registered them).
  if (config_.deskew == Deskew::continuous) deskew(d.raw, d.times, {SweepMotion(res.registered && !res.still ? res.icp.motion : m)}, {}, d.points);
  const std::int64_t interval = res.stamp_ns - last_end_ns_;
  velocity_ = m.matrix().allFinite() ? normalised(m) : Pose::Identity();
  velocity_ns_ = count_ > 0 ? interval : 0;
  const bool degenerate = res.registered && res.icp.degenerate > 0;
  if (degenerate && recent_motions_.size() > 1) {
    // Directions the points do not constrain kept the prediction: they hold the velocity they
    // had when the scene lost them (a tunnel's axis), so that velocity is the mean of the last
    // constrained sweeps, not the last one's with its error. The simulated tunnel, seeds 1-3:
    // ATE 2.2 / 1.2 / 0.57 m with the last sweep's, 0.39 / 0.24 / 0.29 m with the mean over 1 s
    // (0.55 / 1.13 / 0.54 m before ICP estimated the sweep's start).
    const auto [sum, ns] = recent_motion();
    velocity_ = from_twist(sum * (static_cast<double>(interval) / ns));
  }
  if (res.registered && !lost_ && count_ > 0 && !degenerate) {
    recent_motions_.emplace_back(twist(velocity_), interval);
    std::int64_t span_ns = 0;
    for (const auto& r : recent_motions_) span_ns += r.second;
    while (recent_motions_.size() > 1 && static_cast<double>(span_ns - recent_motions_.front().second) >= config_.tracking.velocity_window_s * 1e9) {
      span_ns -= recent_motions_.front().second;
      recent_motions_.pop_front();
    }
  } else if (!res.registered) {
    recent_motions_.clear();
  }
  pose_ = normalised(res.pose);
  last_end_ns_ = res.stamp_ns;
  lost_ = res.track == Track::lost;
  if (!lost_) good_end_ns_ = res.stamp_ns;
  if (config_.sweep_to_sweep.enabled) {
    // The previous-sweep model for the next sweep-to-sweep: this sweep's features in its end frame.
    const auto split = d.points.begin() + static_cast<std::ptrdiff_t>(d.edges);
    previous_ = make_sweep_model({d.points.begin(), split}, {split, d.points.end()});
  }
  if (lost_) return;
  std::vector<Eigen::Vector3f> world(d.points.size());
  const Eigen::Matrix3f r = res.pose.linear().cast<float>();
  const Eigen::Vector3f t = res.pose.translation().cast<float>();
  for (std::size_t i = 0; i < d.points.size(); ++i) world[i] = r * d.points[i] + t;
  map_->update(std::move(world), (res.pose * velocity_).translation(), std::move(d.intensity), res.map_sweep);
  res.cloud = std::make_shared<const std::vector<Eigen::Vector3f>>(std::move(d.points));
}

}  // namespace pceslam::pipeline
