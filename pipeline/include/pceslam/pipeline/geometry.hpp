#pragma once
/// Rigid motions: small-angle updates, interpolation along a motion, and a KD-tree over points.
#include <cmath>
#include <cstdint>
#include <memory>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "pceslam/pipeline/voxels.hpp"

namespace pceslam::pipeline {

using Pose = Eigen::Isometry3d;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;  ///< a twist: rotation vector, then translation

/// so(3) exponential (Rodrigues) of a rotation vector.
[[nodiscard]] Eigen::Matrix3d exp_so3(const Eigen::Vector3d& w);
/// Rotation vector of a rotation matrix.
[[nodiscard]] Eigen::Vector3d log_so3(const Eigen::Matrix3d& r);
/// exp of a twist (rotation vector, translation) applied as a left update: [exp(w) | v] * T.
[[nodiscard]] Pose apply_left(const Eigen::Matrix<double, 6, 1>& delta, const Pose& t);
/// A motion as the rotation vector and the translation (not SE(3)'s log: the translation as
/// it is), and back: the parameters LOAM's interpolation and the motion priors use.
[[nodiscard]] Vector6d twist(const Pose& m);
[[nodiscard]] Pose from_twist(const Vector6d& x);
/// The pose a fraction `s` along the motion `m` (rotation vector scaled, translation scaled): the
/// constant-velocity interpolation LOAM uses for points inside a sweep.
[[nodiscard]] Pose scale_motion(const Pose& m, double s);

/// A motion over a sweep prepared for interpolation at many sweep fractions (the rotation's
/// logarithm taken once): to_end() puts a point measured at fraction s into the end frame.
class SweepMotion {
 public:
  explicit SweepMotion(const Pose& m) : t_(m.translation()), inv_(m.inverse()) {
    const Eigen::Vector3d w = log_so3(m.linear());
    angle_ = w.norm();
    axis_ = angle_ > 1e-12 ? Eigen::Vector3d(w / angle_) : Eigen::Vector3d::UnitZ();
  }
  /// Rodrigues' formula on the point; the sine and cosine of the sweep's small angles by their
  /// series (to 1e-9 below 0.5 rad): the deskew inside ICP runs over every point at every step.
  [[nodiscard]] Eigen::Vector3d to_end(double s, const Eigen::Vector3d& p) const {
    const double a = s * angle_;
    double sn = 0.0, cs = 1.0;
    if (angle_ < 0.5) {
      const double a2 = a * a;
      sn = a * (1.0 - a2 / 6.0 * (1.0 - a2 / 20.0 * (1.0 - a2 / 42.0)));
      cs = 1.0 - a2 / 2.0 * (1.0 - a2 / 12.0 * (1.0 - a2 / 30.0 * (1.0 - a2 / 56.0)));
    } else {
      sn = std::sin(a);
      cs = std::cos(a);
    }
    const Eigen::Vector3d rotated = p * cs + axis_.cross(p) * sn + axis_ * (axis_.dot(p) * (1.0 - cs));
    return inv_ * (rotated + s * t_);
  }

 private:
  Eigen::Vector3d axis_, t_;
  double angle_ = 0.0;
  Pose inv_;
};

/// Motion correction (deskew): puts the points `raw`, measured at sweep fractions `times`, into
/// the sweep's end frame, each with `motions[batch[i]]` (with `motions[0]` when `batch` is
/// empty), in parallel. The one deskew of the pipeline: before ICP, inside it, and after it.
void deskew(const std::vector<Eigen::Vector3f>& raw, const std::vector<float>& times, const std::vector<SweepMotion>& motions,
            const std::vector<std::uint8_t>& batch, std::vector<Eigen::Vector3f>& out);

/// A KD-tree (nanoflann) over a fixed set of float points; radius and k-nearest queries.
class KdTree {
 public:
  KdTree();
  explicit KdTree(std::vector<Eigen::Vector3f> points);
  ~KdTree();
  KdTree(KdTree&&) noexcept;
  KdTree& operator=(KdTree&&) noexcept;
  [[nodiscard]] const std::vector<Eigen::Vector3f>& points() const noexcept { return points_; }
  [[nodiscard]] std::size_t size() const noexcept { return points_.size(); }
  /// Up to k (at most 64) nearest closer than sqrt(max_sq_dist): indices and squared
  /// distances, nearest first. The bound prunes the search: what it leaves out a caller would
  /// reject anyway.
  std::size_t knn(const Eigen::Vector3f& q, std::size_t k, std::size_t* indices, float* sq_dists,
                  float max_sq_dist = std::numeric_limits<float>::max()) const;
  /// All points within `radius`, (index, squared distance) sorted by distance.
  void radius(const Eigen::Vector3f& q, float radius, std::vector<std::pair<std::uint32_t, float>>& out) const;

 private:
  struct Index;
  std::vector<Eigen::Vector3f> points_;
  std::unique_ptr<Index> index_;
};

}  // namespace pceslam::pipeline
