#include "pceslam/pipeline/odometry.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <stdexcept>

namespace pceslam::pipeline {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

Vector6d twist(const Pose& m) {
  Vector6d x;
  x.head<3>() = log_so3(m.linear());
  x.tail<3>() = m.translation();
  return x;
}

Pose from_twist(const Vector6d& x) {
  Pose m = Pose::Identity();
  m.linear() = exp_so3(x.head<3>());
  m.translation() = x.tail<3>();
  return m;
}

/// An ICP result is taken only if finite and within what a vehicle can move away from the
/// prediction in one sweep (2 m, 10 degrees); otherwise the prediction stands.
bool plausible(const Pose& p, const Pose& prediction) {
  if (!p.matrix().allFinite()) return false;
  const Pose d = prediction.inverse() * p;
  return d.translation().norm() < 2.0 && Eigen::AngleAxisd(d.linear()).angle() < 10.0 * 3.14159265358979 / 180.0;
}

/// Re-orthonormalises the rotation (products of many poses drift from SO(3)).
Pose normalised(const Pose& p) {
  Pose out = p;
  out.linear() = Eigen::Quaterniond(p.linear()).normalized().toRotationMatrix();
  return out;
}

}  // namespace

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

SweepResult Odometry::process(const drivers::Sweep& sweep, const PoseSink& on_pose) {
  const auto t_all = Clock::now();
  SweepResult res;
  res.index = count_;
  res.stamp_ns = sweep.end_ns;

  // 1. Features.
  auto t0 = Clock::now();
  FeatureSet f = extract_features(sweep, rings_, config_.features);
  if (config_.deskew == Deskew::none) {
    // Already motion-compensated: every point is taken as measured at the sweep's end.
    for (auto* v : {&f.edges, &f.planes, &f.map_edges, &f.map_planes}) {
      for (auto& p : *v) p.time = 1.0F;
    }
  }
  res.edges = f.edges.size();
  res.planes = f.planes.size();
  res.ms.features = ms_since(t0);

  // 2. Sweep-to-sweep in ring batches, one oneTBB task each; fused by their information.
  t0 = Clock::now();
  const std::size_t nb = std::max<std::size_t>(1, config_.sweep_to_sweep.batches);
  std::vector<MotionEstimate> batch(nb);
  std::vector<bool> batch_ok(nb, false);
  Pose motion = velocity_;
  if (previous_ && config_.sweep_to_sweep.enabled) {
    std::vector<std::vector<FeaturePoint>> be(nb), bp(nb);
    auto batch_of = [&](std::uint16_t ring) { return std::min(nb - 1, static_cast<std::size_t>(ring) * nb / rings_); };
    for (const auto& p : f.edges) be[batch_of(p.ring)].push_back(p);
    for (const auto& p : f.planes) bp[batch_of(p.ring)].push_back(p);
    std::vector<double> took(nb, 0.0);
    tbb::task_group tasks;
    for (std::size_t b = 0; b < nb; ++b) {
      tasks.run([&, b] {
        const auto tb = Clock::now();
        batch[b] = estimate_sweep_motion(be[b], bp[b], *previous_, velocity_, config_.sweep_to_sweep);
        took[b] = ms_since(tb);
      });
    }
    tasks.wait();
    Matrix6d h = Matrix6d::Zero();
    Vector6d hx = Vector6d::Zero();
    for (std::size_t b = 0; b < nb; ++b) {
      res.ms.batch_max = std::max(res.ms.batch_max, took[b]);
      res.ms.batch_sum += took[b];
      batch_ok[b] = batch[b].correspondences >= 12;
      if (!batch_ok[b]) continue;
      h += batch[b].information;
      hx += batch[b].information * twist(batch[b].motion);
      res.s2s_degenerate = std::max(res.s2s_degenerate, batch[b].degenerate);
    }
    // Information-weighted mean of the batch motions; the prediction where they say nothing.
    const Eigen::SelfAdjointEigenSolver<Matrix6d> es(h + 1e-6 * Matrix6d::Identity());
    if (es.eigenvalues()(0) > config_.sweep_to_sweep.degeneracy_eigenvalue) motion = from_twist(h.ldlt().solve(hx));
  }
  res.ms.sweep_to_sweep = ms_since(t0);

  // 3. Deskew the mapping features to the sweep's end: batch with each ring batch's own
  // sweep-to-sweep motion at the point's time; continuous with one motion for the whole sweep
  // (the fused estimate), re-applied with the refined motion after ICP.
  t0 = Clock::now();
  std::vector<Eigen::Vector3f> raw;
  std::vector<float> times;
  std::vector<std::size_t> batch_index;
  std::vector<std::uint8_t> intensity;
  raw.reserve(f.map_edges.size() + f.map_planes.size());
  for (const auto* v : {&f.map_edges, &f.map_planes}) {
    for (const auto& p : *v) {
      raw.push_back(p.p);
      intensity.push_back(p.intensity);
      times.push_back(p.time);
      batch_index.push_back(std::min(nb - 1, static_cast<std::size_t>(p.ring) * nb / rings_));
    }
  }
  std::vector<Eigen::Vector3f> pts(raw.size());
  auto deskew_all = [&](const Pose& whole, bool per_batch) {
    if (config_.deskew == Deskew::none) {
      pts = raw;
      return;
    }
    std::vector<SweepMotion> ms;
    for (std::size_t b = 0; b < nb; ++b) ms.emplace_back(per_batch && batch_ok[b] ? batch[b].motion : whole);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, raw.size(), 512), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i < r.end(); ++i) {
        pts[i] = ms[batch_index[i]].to_end(times[i], raw[i].cast<double>()).cast<float>();
      }
    });
  };
  Pose prediction = pose_ * motion;
  // The motion to the prediction written as ICP's first association writes it, so that ICP can
  // start from these points (the same bits) instead of deskewing them again.
  deskew_all(pose_.inverse() * prediction, config_.deskew == Deskew::batch);
  res.ms.deskew = ms_since(t0);

  // 4. Sweep-to-map: wait for the local map searched since the last sweep, then ICP.
  res.prediction_motion = motion;
  t0 = Clock::now();
  double waited = 0.0;
  const std::shared_ptr<MapSnapshot> snap = count_ > 0 || seeded_ ? map_->take(&waited) : nullptr;
  res.ms.map_wait = waited;
  if (snap) {
    res.ms.map_build = snap->build_ms;
    res.ms.map_base_build = snap->base_build_ms;
    res.map_points = snap->size();
  }
  t0 = Clock::now();
  Pose pose = prediction;
  // The points registered: one per voxel (the first), so dense near surfaces close by do not dominate.
  std::vector<Eigen::Vector3f> src, src_raw;
  std::vector<float> src_times;
  {
    const double v = config_.mapping.source_voxel_m;
    VoxelKeySet seen;
    seen.reserve(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (v > 0 && !seen.insert(voxel_key(pts[i], v))) continue;
      src.push_back(pts[i]);
      src_raw.push_back(raw[i]);
      src_times.push_back(times[i]);
    }
  }
  if (snap && snap->size() >= 50 && search_ && registrations_ == 0) {
    // Starting in a stored map from a rough pose: search around it; the sweep starts there too
    // (the first sweep is taken as still: no motion to deskew with).
    const PoseSearchResult found = search_pose(src, *snap, prediction, *search_, config_.mapping);
    res.searched = found.candidates;
    if (found.best.correspondences >= 30 && found.best.pose.matrix().allFinite()) prediction = pose_ = normalised(found.best.pose);
  }
  if (snap && snap->size() >= 50) {
    // Continuous deskew: the points re-deskewed with the motion to the current estimate at every
    // association; otherwise as deskewed above.
    // The deskewed points hold for ICP's start unless the pose search moved the prediction.
    const IcpDeskew continuous{src_times, pose_, res.searched == 0 ? &src : nullptr};
    const bool redeskew = config_.deskew == Deskew::continuous;
    // How wrong the prediction may be: the first registration starts from standing still.
    const double sigma = registrations_ == 0 ? config_.mapping.initial_prediction_sigma_m : std::sqrt(prediction_dev2_);
    res.icp = register_to_map(redeskew ? src_raw : src, *snap, prediction, config_.mapping, redeskew ? &continuous : nullptr,
                              sigma);
    if (res.icp.correspondences >= 30 && plausible(res.icp.pose, prediction)) {
      pose = res.icp.pose;
      res.registered = true;
      // The prediction's error: translation plus rotation as the displacement at 20 m.
      const Pose d = prediction.inverse() * pose;
      const double dev = d.translation().norm() + 20.0 * Eigen::AngleAxisd(d.linear()).angle();
      prediction_dev2_ = registrations_ == 0 ? dev * dev : 0.7 * prediction_dev2_ + 0.3 * dev * dev;
      ++registrations_;
    }
  }
  res.ms.sweep_to_map = ms_since(t0);

  // 5. The pose is out; then integration and map update (the search for the next sweep's local
  // map starts at once).
  const Pose m = pose_.inverse() * pose;
  res.pose = pose;
  res.motion = m;
  if (on_pose) on_pose(res);
  t0 = Clock::now();
  if (config_.deskew == Deskew::continuous) deskew_all(m, false);
  std::vector<Eigen::Vector3f> world(pts.size());
  const Eigen::Matrix3f r = pose.linear().cast<float>();
  const Eigen::Vector3f t = pose.translation().cast<float>();
  for (std::size_t i = 0; i < pts.size(); ++i) world[i] = r * pts[i] + t;
  velocity_ = m.matrix().allFinite() ? normalised(m) : Pose::Identity();
  pose_ = normalised(pose);
  // The map thread inserts the points and prepares the local map around the next sweep's
  // predicted position while this thread goes on.
  map_->update(std::move(world), (pose * velocity_).translation(), std::move(intensity));
  if (config_.sweep_to_sweep.enabled) {
    // The previous-sweep model for the next sweep-to-sweep: this sweep's features in its end frame.
    const auto split = pts.begin() + static_cast<std::ptrdiff_t>(f.map_edges.size());
    previous_ = make_sweep_model({pts.begin(), split}, {split, pts.end()});
  }
  res.ms.map_update = ms_since(t0);
  ++count_;
  res.ms.total = ms_since(t_all);
  return res;
}

}  // namespace pceslam::pipeline
