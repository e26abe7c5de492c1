#include "pceslam/pipeline/sweep_to_sweep.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>

#include "least_squares.hpp"

namespace pceslam::pipeline {
namespace {

using detail::cauchy;
using detail::project_degenerate;
using detail::skew;

/// One linearised correspondence: residual r ~ a^T (x - c) for the point at sweep fraction s.
struct Pair {
  Eigen::Vector3d p;  ///< measured (sensor frame at its time)
  double s;
  Eigen::Vector3d a;  ///< unit: plane normal, or the perpendicular to the line
  Eigen::Vector3d c;  ///< a point of the plane or line
  Eigen::Vector3d line = Eigen::Vector3d::Zero();  ///< line direction (zero for planes)
};

/// The 5 nearest of `tree` to x, all within max_dist: their mean and shape.
bool fit(const KdTree& tree, const Eigen::Vector3d& x, double max_dist, Eigen::Vector3d& mean,
         Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>& es) {
  std::size_t idx[5];
  float d2[5];
  const std::size_t n = tree.knn(x.cast<float>(), 5, idx, d2);
  if (n < 5 || static_cast<double>(d2[4]) > max_dist * max_dist) return false;
  detail::neighbourhood_pca(n, [&](std::size_t i) { return tree.points()[idx[i]]; }, mean, es);
  return true;
}

Eigen::Vector3d apply_motion(const Vector6d& xi, double s, const Eigen::Vector3d& p) {
  return exp_so3(s * xi.head<3>()) * p + s * xi.tail<3>();
}

}  // namespace

SweepModel make_sweep_model(const std::vector<Eigen::Vector3f>& edges, const std::vector<Eigen::Vector3f>& planes) {
  return {KdTree(edges), KdTree(planes)};
}

MotionEstimate estimate_sweep_motion(const std::vector<FeaturePoint>& edges, const std::vector<FeaturePoint>& planes,
                                     const SweepModel& model, const Pose& initial, const SweepToSweepConfig& cfg) {
  MotionEstimate out;
  Vector6d xi = twist(initial);
  double lambda = cfg.lambda0;
  std::vector<Pair> pairs;
  auto residual = [](const Pair& q, const Vector6d& x) {
    const Eigen::Vector3d y = apply_motion(x, q.s, q.p) - q.c;
    if (q.line.isZero()) return q.a.dot(y);
    return (y - q.line * q.line.dot(y)).norm();
  };
  constexpr double kRobust = 0.2;
  for (std::size_t it = 0; it < cfg.max_iterations; ++it) {
    // Correspondences at the current estimate (LOAM: lines from 5 edge neighbours, planes from 5 planar ones).
    pairs.clear();
    Eigen::Vector3d mean;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
    for (const auto& f : edges) {
      const Eigen::Vector3d p = f.p.cast<double>();
      const Eigen::Vector3d x = apply_motion(xi, f.time, p);
      if (!fit(model.edges, x, cfg.max_correspondence_m, mean, es)) continue;
      if (es.eigenvalues()(2) < 3.0 * es.eigenvalues()(1)) continue;  // not a line
      const Eigen::Vector3d d = es.eigenvectors().col(2).normalized();
      pairs.push_back({p, f.time, Eigen::Vector3d::Zero(), mean, d});
    }
    for (const auto& f : planes) {
      const Eigen::Vector3d p = f.p.cast<double>();
      const Eigen::Vector3d x = apply_motion(xi, f.time, p);
      if (!fit(model.planes, x, cfg.max_correspondence_m, mean, es)) continue;
      // Not a plane: too thick, thin in two directions (one ring), or mixing two surfaces.
      if (std::sqrt(std::max(0.0, es.eigenvalues()(0))) > 0.05 || es.eigenvalues()(1) < 1e-3 ||
          es.eigenvalues()(0) > 0.02 * es.eigenvalues()(1)) {
        continue;
      }
      pairs.push_back({p, f.time, es.eigenvectors().col(0).normalized(), mean, Eigen::Vector3d::Zero()});
    }
    out.correspondences = pairs.size();
    if (pairs.size() < 12) break;
    // Linearise: r(xi + d) ~ r + J d with J = a^T [-s [x]x, s I].
    Matrix6d h = Matrix6d::Zero();
    Vector6d g = Vector6d::Zero();
    double cost = 0.0;
    for (auto& q : pairs) {
      const Eigen::Vector3d xr = exp_so3(q.s * xi.head<3>()) * q.p;
      const Eigen::Vector3d y = xr + q.s * xi.tail<3>() - q.c;
      double r = 0.0;
      if (q.line.isZero()) {
        r = q.a.dot(y);
      } else {
        const Eigen::Vector3d perp = y - q.line * q.line.dot(y);
        r = perp.norm();
        q.a = r > 1e-9 ? Eigen::Vector3d(perp / r) : Eigen::Vector3d::UnitZ();
      }
      Eigen::Matrix<double, 1, 6> j;
      j.head<3>() = -q.s * q.a.transpose() * skew(xr);
      j.tail<3>() = q.s * q.a.transpose();
      const double w = cauchy(r, kRobust);
      h += w * j.transpose() * j;
      g += w * j.transpose() * r;
      cost += w * r * r;
    }
    out.information = h;
    // Levenberg-Marquardt: damp until the step lowers the cost of these correspondences.
    bool accepted = false;
    for (int tries = 0; tries < 6 && !accepted; ++tries) {
      Matrix6d a = h;
      a.diagonal() += lambda * h.diagonal().cwiseMax(1e-6);
      Vector6d delta = a.ldlt().solve(-g);
      out.degenerate = project_degenerate(h, cfg.degeneracy_eigenvalue, delta);
      // The step as a left update of the motion (the Jacobian's convention), back to a twist.
      const Vector6d cand = twist(apply_left(delta, from_twist(xi)));
      double new_cost = 0.0;
      for (const auto& q : pairs) {
        const double r = residual(q, cand);
        new_cost += cauchy(r, kRobust) * r * r;
      }
      if (new_cost <= cost) {
        xi = cand;
        lambda = std::max(lambda / 3.0, 1e-7);
        accepted = true;
        out.iterations = it + 1;
        if (delta.head<3>().norm() < 1e-6 && delta.tail<3>().norm() < 1e-5) it = cfg.max_iterations;  // converged
      } else {
        lambda *= 4.0;
      }
    }
    if (!accepted) break;
    out.rms = std::sqrt(cost / static_cast<double>(pairs.size()));
  }
  out.motion = from_twist(xi);
  return out;
}

}  // namespace pceslam::pipeline
