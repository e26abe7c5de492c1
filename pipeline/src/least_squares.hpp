#pragma once
/// What the two solvers (sweep_to_sweep.cpp, sweep_to_map.cpp) share: the robust weight, the
/// degeneracy projection of a step, and the PCA of a neighbourhood of points.
#include <cstddef>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "pceslam/pipeline/geometry.hpp"

namespace pceslam::pipeline::detail {

[[nodiscard]] inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

/// Cauchy's robust weight of residual r at scale k.
[[nodiscard]] inline double cauchy(double r, double k) { return 1.0 / (1.0 + (r / k) * (r / k)); }

/// Keeps the step only along the well-constrained directions of H (Zhang, Kaess and Singh,
/// "On degeneracy of optimization-based state estimation problems", ICRA 2016): the directions
/// whose eigenvalue is below `threshold` keep the initial guess. Returns their number.
inline int project_degenerate(const Matrix6d& h, double threshold, Vector6d& delta, Vector6d* eigenvalues = nullptr) {
  const Eigen::SelfAdjointEigenSolver<Matrix6d> es(h);
  if (eigenvalues) *eigenvalues = es.eigenvalues();
  int degenerate = 0;
  Vector6d kept = Vector6d::Zero();
  for (int i = 0; i < 6; ++i) {
    if (es.eigenvalues()(i) < threshold) {
      ++degenerate;
      continue;
    }
    const Vector6d v = es.eigenvectors().col(i);
    kept += v * v.dot(delta);
  }
  if (degenerate > 0) delta = kept;
  return degenerate;
}

/// The mean and the covariance's eigen-decomposition (eigenvalues ascending) of the `k` points
/// `point_at(0) .. point_at(k - 1)`: the shape of a neighbourhood (line, plane, neither).
template <class PointAt>
void neighbourhood_pca(std::size_t k, const PointAt& point_at, Eigen::Vector3d& mean,
                       Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>& es) {
  mean.setZero();
  for (std::size_t i = 0; i < k; ++i) mean += point_at(i).template cast<double>();
  mean /= static_cast<double>(k);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < k; ++i) {
    const Eigen::Vector3d d = point_at(i).template cast<double>() - mean;
    cov += d * d.transpose();
  }
  es.computeDirect(cov / static_cast<double>(k));
}

}  // namespace pceslam::pipeline::detail
