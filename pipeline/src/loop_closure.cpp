#include "pceslam/pipeline/loop_closure.hpp"

#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "pceslam/pipeline/local_map.hpp"
#include "pceslam/pipeline/pose_graph.hpp"
#include "pceslam/pipeline/relocalise.hpp"

namespace pceslam::pipeline {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
/// The closures remembered for the graph's uncertainty between keyframes near them.
constexpr std::size_t kClosuresKept = 200;
/// A descriptor's match is a place within a few metres: its registration searches this far.
constexpr double kDescriptorSearch_m = 4.0;
constexpr double kDescriptorYawRange_deg = 12.0;  ///< two of Scan Context's sectors either way

/// One point per voxel of edge `voxel_m` (the first), as the map keeps them.
std::vector<Eigen::Vector3f> voxel_filter(const std::vector<Eigen::Vector3f>& points, double voxel_m) {
  std::vector<Eigen::Vector3f> out;
  out.reserve(points.size() / 2);
  VoxelKeySet seen;
  seen.reserve(points.size());
  for (const auto& p : points) {
    if (p.allFinite() && seen.insert(voxel_key(p, voxel_m))) out.push_back(p);
  }
  return out;
}

/// The heading change of a rotation: its angle about z after levelling (deg).
double yaw_deg(const Eigen::Matrix3d& r) { return std::abs(std::atan2(r(1, 0), r(0, 0))) / kDeg; }

/// A candidate by position: around `guess`, within 3 sigma of the uncertainty (s m, s_yaw deg).
LoopCandidate near_candidate(const BackendConfig& b, std::size_t keyframe, bool stored, const Pose& guess, double s, double s_yaw) {
  LoopCandidate c;
  c.keyframe = keyframe;
  c.stored = stored;
  c.guess = guess;
  c.sigma_m = s;
  c.sigma_yaw_deg = s_yaw;
  c.radius_m = std::min(3.0 * s, b.loop_max_search_m);
  c.yaw_range_deg = std::min(3.0 * s_yaw, 30.0);
  return c;
}

/// A candidate by descriptor: the two levelled frames (R_level_sensor of the older keyframe and
/// of the newer) turned by the match's yaw, at one place.
LoopCandidate descriptor_candidate(const BackendConfig& b, std::size_t keyframe, bool stored, const PlaceIndex::Candidate& m,
                                   const Eigen::Matrix3d& level_old, const Eigen::Matrix3d& level_new, std::size_t sectors, double s,
                                   double s_yaw) {
  LoopCandidate c;
  c.keyframe = keyframe;
  c.stored = stored;
  c.from_descriptor = true;
  c.descriptor_distance = m.match.distance;
  c.guess.linear() = level_old.transpose() * Eigen::AngleAxisd(match_yaw_rad(m.match, sectors), Eigen::Vector3d::UnitZ()) * level_new;
  c.sigma_m = s;
  c.sigma_yaw_deg = s_yaw;
  c.radius_m = std::min(kDescriptorSearch_m, b.loop_max_search_m);
  c.yaw_range_deg = kDescriptorYawRange_deg;
  return c;
}

}  // namespace

const char* to_string(LoopRejection r) {
  switch (r) {
    case LoopRejection::fit: return "fit";
    case LoopRejection::inconsistent: return "inconsistent";
  }
  return "?";
}

LoopDetector::LoopDetector(const BackendConfig& backend, const MappingConfig& mapping, const ScanContextConfig& descriptor)
    : config_(backend), mapping_(mapping), descriptor_(descriptor) {}

void LoopDetector::add(std::size_t id, std::int64_t stamp_ns, double travelled_m, double sigma_m, const std::vector<Eigen::Vector3f>& points,
                       const Eigen::Vector3d& up) {
  Keyframe k;
  k.id = id;
  k.stamp_ns = stamp_ns;
  k.travelled_m = travelled_m;
  k.sigma_m = sigma_m;
  k.points = pack(voxel_filter(points, mapping_.voxel_m));
  last_descriptor_ = levelled_descriptor(k.points, up, k.level);
  index_.add(id, last_descriptor_);
  bytes_ += k.points.size() * sizeof(Packed) + last_descriptor_.bytes();
  keyframes_.push_back(std::move(k));
  // Over the budget: the oldest let their points and their descriptors go (the last one always
  // stays), down to 95 % of it, so that the index is built again once per such step, not at
  // every keyframe.
  // The stored keyframes' share (add_stored) is the run's no more.
  const auto whole = static_cast<std::size_t>(config_.loop_memory_mb * 1e6);
  const std::size_t budget = whole - std::min(whole, stored_bytes_);
  if (bytes_ <= budget) return;
  const std::size_t first = forgotten_;
  while (bytes_ > budget - budget / 20 && forgotten_ + 1 < keyframes_.size()) {
    std::vector<Packed>& old = keyframes_[forgotten_++].points;
    bytes_ -= old.size() * sizeof(Packed) + last_descriptor_.bytes();
    std::vector<Packed>().swap(old);
  }
  index_.forget_oldest(forgotten_ - first);
}

ScanContext LoopDetector::levelled_descriptor(const std::vector<Packed>& points, const Eigen::Vector3d& up, Eigen::Matrix3d& level) const {
  level = Eigen::Quaterniond::FromTwoVectors(up.normalized(), Eigen::Vector3d::UnitZ()).toRotationMatrix();
  std::vector<Eigen::Vector3f> levelled = unpack(points);
  const Eigen::Matrix3f r = level.cast<float>();
  for (auto& p : levelled) p = r * p;
  return ScanContext(levelled, descriptor_);
}

bool LoopDetector::add_stored(KeptKeyframe keyframe, const Eigen::Vector3d& up_in_map) {
  Stored k;
  ScanContext descriptor = levelled_descriptor(keyframe.points, keyframe.pose.linear().transpose() * up_in_map, k.level);
  // At most half of BackendConfig::loop_memory_mb: its points and its descriptor.
  const std::size_t size = keyframe.points.size() * sizeof(Packed) + descriptor.bytes();
  if (static_cast<double>(stored_bytes_ + size) > 0.5e6 * config_.loop_memory_mb) return false;
  stored_bytes_ += size;
  k.keyframe = std::move(keyframe);
  stored_index_.add(stored_.size(), std::move(descriptor));
  stored_.push_back(std::move(k));
  return true;
}

bool LoopDetector::near_stored(const Eigen::Vector3d& p, double radius_m) const {
  return std::any_of(stored_.begin(), stored_.end(), [&](const Stored& k) { return (k.keyframe.pose.translation() - p).norm() <= radius_m; });
}

std::vector<LoopDetector::Packed> LoopDetector::pack(const std::vector<Eigen::Vector3f>& points) {
  std::vector<Packed> out;
  out.reserve(points.size());
  for (const auto& p : points) {
    const Eigen::Vector3f cm = (p * 100.0F).array().round();
    if (cm.cwiseAbs().maxCoeff() <= 32767.0F) out.push_back(cm.cast<std::int16_t>());
  }
  return out;
}

std::vector<Eigen::Vector3f> LoopDetector::unpack(const std::vector<Packed>& points) {
  std::vector<Eigen::Vector3f> out;
  out.reserve(points.size());
  for (const auto& p : points) out.push_back(p.cast<float>() * 0.01F);
  return out;
}

void LoopDetector::closed(std::size_t from, std::size_t to) {
  auto position = [&](std::size_t id) {
    const auto it = std::lower_bound(keyframes_.begin(), keyframes_.end(), id, [](const Keyframe& k, std::size_t i) { return k.id < i; });
    return static_cast<std::size_t>(std::distance(keyframes_.begin(), it));
  };
  closures_.emplace_back(position(from), position(to));
  if (closures_.size() > kClosuresKept) closures_.erase(closures_.begin());
}

const LoopDetector::Keyframe& LoopDetector::entry(std::size_t id) const {
  const auto it = std::lower_bound(keyframes_.begin(), keyframes_.end(), id, [](const Keyframe& k, std::size_t i) { return k.id < i; });
  return *it;
}

std::pair<double, double> LoopDetector::drift_sigma(double d) const {
  // The odometry's drift over that travel, as the back end's edges model it (BackendConfig).
  const double s = std::hypot(0.5, config_.across_drift_m(d), config_.up_drift_m(d));
  const double yaw = std::max(1.0, std::hypot(config_.drift_floor_deg, config_.heading_sigma_rad(d) / kDeg));
  return {s, yaw};
}

std::pair<double, double> LoopDetector::sigma(const Keyframe& a, const Keyframe& b, bool through_closures) const {
  // The travel between the two along the graph: directly, or through a closure near both.
  double d = std::abs(b.travelled_m - a.travelled_m);
  for (std::size_t i = 0; through_closures && i < closures_.size(); ++i) {
    const auto [f, t] = closures_[i];
    const double via = std::abs(b.travelled_m - keyframes_[t].travelled_m) + std::abs(a.travelled_m - keyframes_[f].travelled_m);
    const double via_reversed = std::abs(b.travelled_m - keyframes_[f].travelled_m) + std::abs(a.travelled_m - keyframes_[t].travelled_m);
    d = std::min({d, via, via_reversed});
  }
  auto [s, yaw] = drift_sigma(d);
  // Both on the Earth by the fixes: at most the two positions' own uncertainty.
  if (std::isfinite(a.sigma_m) && std::isfinite(b.sigma_m)) s = std::min(s, std::hypot(0.5, a.sigma_m, b.sigma_m));
  return {s, yaw};
}

std::size_t LoopDetector::recent() const {
  if (keyframes_.empty()) return 0;
  const Keyframe& q = keyframes_.back();
  std::size_t n = 0;
  for (auto it = keyframes_.rbegin(); it != keyframes_.rend(); ++it, ++n) {
    const bool old = static_cast<double>(q.stamp_ns - it->stamp_ns) * 1e-9 >= config_.loop_min_age_s;
    const bool far = q.travelled_m - it->travelled_m >= config_.loop_min_travel_m;
    if (old && far) break;
  }
  return n;
}

std::vector<LoopCandidate> LoopDetector::candidates(const PoseGraph& graph) const {
  std::vector<LoopCandidate> out;
  if (keyframes_.size() < 2) return out;
  const Keyframe& q = keyframes_.back();
  const Pose T_q = graph.keyframe(q.id);
  const std::size_t searchable = keyframes_.size() - recent();
  // By position: the nearest keyframe within the radius plus 3 sigma of the two's uncertainty,
  // horizontally (the height drifts most, and a street is seen again at any height error).
  std::optional<std::size_t> near;
  double near_score = std::numeric_limits<double>::infinity();
  for (std::size_t i = forgotten_; i < searchable; ++i) {
    const Keyframe& k = keyframes_[i];
    const double dist = (graph.keyframe(k.id).translation() - T_q.translation()).head<2>().norm();
    if (dist > config_.loop_radius_m + 3.0 * sigma(k, q, false).first) continue;  // beyond even the direct travel's reach
    const double reach = config_.loop_radius_m + 3.0 * sigma(k, q).first;
    if (dist <= reach && dist / reach < near_score) {
      near = i;
      near_score = dist / reach;
    }
  }
  if (near) {
    const Keyframe& k = keyframes_[*near];
    const auto [s, s_yaw] = sigma(k, q);
    out.push_back(near_candidate(config_, k.id, false, graph.keyframe(k.id).inverse() * T_q, s, s_yaw));
  }
  // By descriptor: the best match, unless it is where the position's candidate is.
  if (const auto m = index_.query(last_descriptor_, keyframes_.size() - searchable, 10, config_.loop_descriptor_distance)) {
    const Keyframe& k = entry(m->id);
    const bool same = near && std::abs(keyframes_[*near].travelled_m - k.travelled_m) <= config_.loop_submap_m;
    if (!same) {
      const auto [s, s_yaw] = sigma(k, q);
      out.push_back(descriptor_candidate(config_, k.id, false, *m, k.level, q.level, descriptor_.sectors, s, s_yaw));
    }
  }
  return out;
}

std::vector<LoopCandidate> LoopDetector::stored_candidates(const PoseGraph& graph, double since_tie_m) const {
  std::vector<LoopCandidate> out;
  if (keyframes_.empty() || stored_.empty()) return out;
  const Keyframe& q = keyframes_.back();
  const Pose T_q = graph.keyframe(q.id);
  const auto [s, s_yaw] = drift_sigma(since_tie_m);
  // By position: the nearest stored keyframe within the radius plus 3 sigma, horizontally.
  std::optional<std::size_t> near;
  double near_dist = config_.loop_radius_m + 3.0 * s;
  for (std::size_t i = 0; i < stored_.size(); ++i) {
    const double dist = (stored_[i].keyframe.pose.translation() - T_q.translation()).head<2>().norm();
    if (dist <= near_dist) {
      near = i;
      near_dist = dist;
    }
  }
  if (near) out.push_back(near_candidate(config_, *near, true, stored_[*near].keyframe.pose.inverse() * T_q, s, s_yaw));
  // By descriptor: the best match, unless it is near the position's candidate.
  if (const auto m = stored_index_.query(last_descriptor_, 0, 10, config_.loop_descriptor_distance)) {
    const Stored& k = stored_[m->id];
    const bool same = near && (k.keyframe.pose.translation() - stored_[*near].keyframe.pose.translation()).norm() <= config_.loop_submap_m;
    if (!same) out.push_back(descriptor_candidate(config_, m->id, true, *m, k.level, q.level, descriptor_.sectors, s, s_yaw));
  }
  return out;
}

std::variant<LoopClosure, LoopRejection> LoopDetector::verify(const LoopCandidate& c, const PoseGraph& graph) const {
  std::vector<Eigen::Vector3f> map;
  const auto add = [&map](const Pose& T, const std::vector<Packed>& points) {
    const Eigen::Matrix3f r = T.linear().cast<float>();
    const Eigen::Vector3f t = T.translation().cast<float>();
    for (const auto& p : points) map.push_back(r * (p.cast<float>() * 0.01F) + t);
  };
  if (c.stored) {
    // The stored keyframes within loop_submap_m of it, in its frame where the map has them.
    const Pose T_map_c = stored_[c.keyframe].keyframe.pose;
    for (const Stored& k : stored_) {
      if ((k.keyframe.pose.translation() - T_map_c.translation()).norm() > config_.loop_submap_m) continue;
      add(T_map_c.inverse() * k.keyframe.pose, k.keyframe.points);
    }
    auto verdict = fit(c, T_map_c, std::move(map), graph);
    if (auto* l = std::get_if<LoopClosure>(&verdict)) {
      l->from = c.keyframe;
      l->stored = true;
      l->T_map_from = T_map_c;
    }
    return verdict;
  }
  const auto centre = std::lower_bound(keyframes_.begin(), keyframes_.end(), c.keyframe, [](const Keyframe& k, std::size_t i) { return k.id < i; });
  const std::size_t searchable = keyframes_.size() - recent();
  // The candidate's map: the kept keyframes within loop_submap_m of travel of it (a stretch of
  // the older drive), put in its frame where the graph has them.
  const Pose T_map_c = graph.keyframe(centre->id);
  for (std::size_t i = forgotten_; i < searchable; ++i) {
    const Keyframe& k = keyframes_[i];
    if (std::abs(k.travelled_m - centre->travelled_m) > config_.loop_submap_m) continue;
    add(T_map_c.inverse() * graph.keyframe(k.id), k.points);
  }
  auto verdict = fit(c, T_map_c, std::move(map), graph);
  if (auto* l = std::get_if<LoopClosure>(&verdict)) l->from = centre->id;
  return verdict;
}

std::variant<LoopClosure, LoopRejection> LoopDetector::fit(const LoopCandidate& c, const Pose& T_map_c, std::vector<Eigen::Vector3f> map,
                                                           const PoseGraph& graph) const {
  const Keyframe& q = keyframes_.back();
  MapSnapshot snap;
  snap.base = std::make_shared<const KdTree>(voxel_filter(map, mapping_.voxel_m));
  PoseSearch search;
  search.radius_m = c.radius_m;
  search.step_m = 2.0;
  search.yaw_range_deg = c.yaw_range_deg;
  search.yaw_step_deg = 10.0;
  // The odometry drifts most in height (a common elevation error of the lasers): the guess's
  // height is taken from the ground, the map's lowest points under it against the scan's.
  search.height_from_ground = true;
  // On this thread alone: the back end's search must not take the pipeline's workers.
  tbb::task_arena arena(1);
  PoseSearchResult found;
  const std::vector<Eigen::Vector3f> points = unpack(q.points);
  arena.execute([&] { found = search_pose(points, snap, c.guess, search, mapping_); });
  const IcpResult& icp = found.best;
  const double overlap = found.near_fraction;
  if (!icp.pose.matrix().allFinite() || !icp.converged || overlap < config_.loop_min_overlap ||
      icp.mean_error > config_.loop_max_residual_m) {
    return LoopRejection::fit;
  }
  // Where the graph has the newer keyframe from the older, against the fit.
  const Pose graph_rel = T_map_c.inverse() * graph.keyframe(q.id);
  const Pose delta = graph_rel.inverse() * icp.pose;
  LoopClosure out;
  out.to = q.id;
  out.T_from_to = icp.pose;
  out.overlap = overlap;
  out.residual_m = icp.mean_error;
  out.offset_m = delta.translation().norm();
  if (out.offset_m > 3.0 * c.sigma_m + mapping_.voxel_m || yaw_deg(delta.linear()) > 3.0 * c.sigma_yaw_deg + 2.0) return LoopRejection::inconsistent;
  // ICP's covariance (sigma^2 times the inverse normal matrix, in the older keyframe's axes,
  // rotation about the newer's origin), as the closure's residual has it: the rotation in the
  // newer keyframe's axes, the translation in the older's; plus loop_sigma_m.
  const double s2 = config_.icp_sigma_m * config_.icp_sigma_m, cap2 = config_.max_icp_sigma_m * config_.max_icp_sigma_m;
  Eigen::SelfAdjointEigenSolver<Matrix6d> es(icp.information);
  Vector6d var;
  for (int i = 0; i < 6; ++i) {
    const double lambda = es.eigenvalues()[i];
    var[i] = lambda > s2 / cap2 ? s2 / lambda : cap2;
  }
  Matrix6d cov = es.eigenvectors() * var.asDiagonal() * es.eigenvectors().transpose();
  Matrix6d R = Matrix6d::Identity();
  R.topLeftCorner<3, 3>() = icp.pose.linear().transpose();
  cov = R * cov * R.transpose();
  const double floor = config_.loop_sigma_m * config_.loop_sigma_m;
  cov.diagonal() += (Vector6d() << Eigen::Vector3d::Constant(floor / 400.0), Eigen::Vector3d::Constant(floor)).finished();
  const Matrix6d info = cov.inverse();
  out.information = 0.5 * (info + info.transpose());
  return out;
}

}  // namespace pceslam::pipeline
