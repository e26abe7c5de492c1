#include "pceslam/pipeline/geometry.hpp"

#include <nanoflann.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>

#include "pceslam/pipeline/parallel.hpp"

namespace pceslam::pipeline {

Eigen::Matrix3d exp_so3(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

Eigen::Vector3d log_so3(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.axis() * aa.angle();
}

Pose apply_left(const Eigen::Matrix<double, 6, 1>& delta, const Pose& t) {
  Pose d = Pose::Identity();
  d.linear() = exp_so3(delta.head<3>());
  d.translation() = delta.tail<3>();
  return d * t;
}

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

Pose scale_motion(const Pose& m, double s) {
  Pose out = Pose::Identity();
  out.linear() = exp_so3(s * log_so3(m.linear()));
  out.translation() = s * m.translation();
  return out;
}

void deskew(const std::vector<Eigen::Vector3f>& raw, const std::vector<float>& times, const std::vector<SweepMotion>& motions,
            const std::vector<std::uint8_t>& batch, std::vector<Eigen::Vector3f>& out) {
  out.resize(raw.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, raw.size(), 512), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      const SweepMotion& m = motions[batch.empty() ? 0 : batch[i]];
      out[i] = m.to_end(times[i], raw[i].cast<double>()).cast<float>();
    }
  });
}

namespace {

struct CloudAdaptor {
  const std::vector<Eigen::Vector3f>* pts;
  [[nodiscard]] std::size_t kdtree_get_point_count() const { return pts->size(); }
  [[nodiscard]] float kdtree_get_pt(std::size_t i, std::size_t d) const { return (*pts)[i][static_cast<Eigen::Index>(d)]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, CloudAdaptor>, CloudAdaptor, 3, std::uint32_t>;

/// nanoflann's result-set interface for the k nearest within a squared distance: until k are
/// found, the bound prunes the search as the k-th distance would.
class BoundedKnn {
 public:
  using DistanceType = float;
  using IndexType = std::uint32_t;
  BoundedKnn(std::size_t k, float max_sq_dist, std::uint32_t* indices, float* dists)
      : indices_(indices), dists_(dists), k_(k), bound_(max_sq_dist) {}
  [[nodiscard]] std::size_t size() const noexcept { return count_; }
  [[nodiscard]] bool full() const noexcept { return count_ == k_; }
  [[nodiscard]] float worstDist() const noexcept { return full() ? dists_[k_ - 1] : bound_; }
  bool addPoint(float dist, std::uint32_t index) noexcept {
    if (dist >= worstDist()) return true;
    std::size_t i = count_ < k_ ? count_++ : k_ - 1;
    for (; i > 0 && dists_[i - 1] > dist; --i) {
      dists_[i] = dists_[i - 1];
      indices_[i] = indices_[i - 1];
    }
    dists_[i] = dist;
    indices_[i] = index;
    return true;
  }

 private:
  std::uint32_t* indices_;
  float* dists_;
  std::size_t k_;
  std::size_t count_ = 0;
  float bound_;
};

}  // namespace

struct KdTree::Index {
  CloudAdaptor adaptor;
  Tree tree;
  explicit Index(const std::vector<Eigen::Vector3f>* p)
      : adaptor{p}, tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(16)) {
    tree.buildIndex();
  }
};

KdTree::KdTree() = default;
KdTree::KdTree(std::vector<Eigen::Vector3f> points) : points_(std::move(points)) {
  if (!points_.empty()) index_ = std::make_unique<Index>(&points_);
}
KdTree::~KdTree() = default;
KdTree::KdTree(KdTree&& o) noexcept : points_(std::move(o.points_)), index_(std::move(o.index_)) {
  if (index_) index_->adaptor.pts = &points_;
}
KdTree& KdTree::operator=(KdTree&& o) noexcept {
  points_ = std::move(o.points_);
  index_ = std::move(o.index_);
  if (index_) index_->adaptor.pts = &points_;
  return *this;
}

std::size_t KdTree::knn(const Eigen::Vector3f& q, std::size_t k, std::size_t* indices, float* sq_dists, float max_sq_dist) const {
  if (!index_ || k == 0) return 0;
  std::uint32_t idx[64];
  k = std::min<std::size_t>(k, 64);
  BoundedKnn rs(k, max_sq_dist, idx, sq_dists);
  index_->tree.findNeighbors(rs, q.data(), nanoflann::SearchParams(32, 0.0F, true));
  const std::size_t n = rs.size();
  for (std::size_t i = 0; i < n; ++i) indices[i] = idx[i];
  return n;
}

void KdTree::radius(const Eigen::Vector3f& q, float radius, std::vector<std::pair<std::uint32_t, float>>& out) const {
  out.clear();
  if (!index_) return;
  index_->tree.radiusSearch(q.data(), radius * radius, out, nanoflann::SearchParams(32, 0.0F, true));
}

}  // namespace pceslam::pipeline
