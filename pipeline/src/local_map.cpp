#include "pceslam/pipeline/local_map.hpp"

#include <Eigen/Eigenvalues>

#include <chrono>
#include <cmath>

namespace pceslam::pipeline {

VoxelMap::VoxelMap(double voxel_m) : voxel_(voxel_m) {}

std::array<std::int32_t, 3> VoxelMap::key(const Eigen::Vector3d& p) const {
  return {static_cast<std::int32_t>(std::floor(p.x() / voxel_)), static_cast<std::int32_t>(std::floor(p.y() / voxel_)),
          static_cast<std::int32_t>(std::floor(p.z() / voxel_))};
}

std::pair<VoxelShape, Eigen::Vector3d> VoxelMap::classify(const Moments& m) {
  if (m.count < 3) return {VoxelShape::unknown, Eigen::Vector3d::UnitZ()};
  const Eigen::Vector3d mean = m.sum / m.count;
  const Eigen::Matrix3d cov = m.outer / m.count - mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(cov);
  const Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);  // ascending
  // Thin in one direction and spread in two: a plane (its normal). Thin in two: a line (its
  // direction), kept only when it is steep: a single ring crossing a flat voxel also looks like
  // a line, a horizontal one, while poles and building corners are vertical.
  if (ev(0) < 0.05 * ev(1) && ev(1) > 1e-3) return {VoxelShape::plane, es.eigenvectors().col(0).normalized()};
  if (ev(1) < 0.05 * ev(2) && ev(2) > 1e-3 && std::abs(es.eigenvectors().col(2).normalized().z()) > 0.7) {
    return {VoxelShape::line, es.eigenvectors().col(2).normalized()};
  }
  return {VoxelShape::unknown, Eigen::Vector3d::UnitZ()};
}

std::pair<VoxelShape, Eigen::Vector3f> VoxelMap::shape_at(const Eigen::Vector3f& p) const {
  const auto it = voxels_.find(key(p.cast<double>()));
  if (it == voxels_.end()) return {VoxelShape::unknown, Eigen::Vector3f::UnitZ()};
  const auto [shape, dir] = classify(it->second);
  return {shape, dir.cast<float>()};
}

void VoxelMap::insert(const std::vector<Eigen::Vector3f>& points) {
  for (const auto& pf : points) {
    const Eigen::Vector3d p = pf.cast<double>();
    Moments& m = voxels_[key(p)];
    if (m.count == 0) m.origin = p;
    if (m.count >= 200) continue;  // enough: keeps old voxels from dominating forever
    const Eigen::Vector3d d = p - m.origin;
    m.sum += d;
    m.outer += d * d.transpose();
    ++m.count;
  }
}

std::uint64_t PointMap::key(const Eigen::Vector3f& p) const {
  // 21 bits per axis: +-1M voxels (400 km at 0.4 m) around the origin.
  auto q = [&](float v) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(static_cast<double>(v) / voxel_)) + (1 << 20)) & 0x1FFFFFU;
  };
  return (q(p.x()) << 42) | (q(p.y()) << 21) | q(p.z());
}

PointMap::PointMap(double voxel_m) : voxel_(voxel_m) {}

std::size_t PointMap::insert(const std::vector<Eigen::Vector3f>& points) {
  std::size_t added = 0;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    const auto [it, fresh] = occupied_.try_emplace(key(p), static_cast<std::uint32_t>(points_.size()));
    if (!fresh) continue;
    points_.push_back(p);
    ++added;
  }
  return added;
}

std::size_t PointMap::crop(const Eigen::Vector3d& centre, double radius) {
  const Eigen::Vector3f c = centre.cast<float>();
  const auto r2 = static_cast<float>(radius * radius);
  std::vector<Eigen::Vector3f> kept;
  kept.reserve(points_.size());
  for (const auto& p : points_) {
    if ((p - c).squaredNorm() <= r2) kept.push_back(p);
  }
  const std::size_t removed = points_.size() - kept.size();
  if (removed == 0) return 0;
  points_ = std::move(kept);
  occupied_.clear();
  for (std::size_t i = 0; i < points_.size(); ++i) occupied_.emplace(key(points_[i]), static_cast<std::uint32_t>(i));
  return removed;
}

std::shared_ptr<MapSnapshot> PointMap::snapshot(const Eigen::Vector3d& centre, double radius) const {
  const auto t0 = std::chrono::steady_clock::now();
  auto snap = std::make_shared<MapSnapshot>();
  snap->centre = centre;
  const Eigen::Vector3f c = centre.cast<float>();
  const auto r2 = static_cast<float>(radius * radius);
  std::vector<Eigen::Vector3f> pts;
  pts.reserve(points_.size());
  for (const auto& p : points_) {
    if ((p - c).squaredNorm() <= r2) pts.push_back(p);
  }
  snap->tree = KdTree(std::move(pts));
  snap->build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return snap;
}

MapSearch::MapSearch(const PointMap& map, double radius, bool async) : map_(map), radius_(radius), async_(async) {
  if (async_) worker_ = std::jthread([this](std::stop_token st) { run(st); });
}

MapSearch::~MapSearch() {
  if (worker_.joinable()) {
    worker_.request_stop();
    cv_.notify_all();
  }
}

void MapSearch::request(const Eigen::Vector3d& centre) {
  if (!async_) {
    result_ = map_.snapshot(centre, radius_);
    return;
  }
  {
    const std::lock_guard lock(mutex_);
    pending_ = centre;
    busy_ = true;
  }
  cv_.notify_all();
}

std::shared_ptr<MapSnapshot> MapSearch::take(double* waited_ms) {
  const auto t0 = std::chrono::steady_clock::now();
  std::shared_ptr<MapSnapshot> out;
  if (!async_) {
    out = result_;
  } else {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return !busy_; });
    out = result_;
  }
  if (waited_ms) *waited_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

void MapSearch::run(std::stop_token stop) {
  std::unique_lock lock(mutex_);
  while (!stop.stop_requested()) {
    cv_.wait(lock, stop, [&] { return pending_.has_value(); });
    if (stop.stop_requested()) break;
    const Eigen::Vector3d centre = *pending_;
    pending_.reset();
    lock.unlock();
    auto snap = map_.snapshot(centre, radius_);
    lock.lock();
    result_ = std::move(snap);
    if (!pending_) busy_ = false;
    cv_.notify_all();
  }
}

}  // namespace pceslam::pipeline
