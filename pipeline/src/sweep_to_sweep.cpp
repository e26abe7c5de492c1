#include "pceslam/pipeline/sweep_to_sweep.hpp"

#include <tbb/task_group.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "least_squares.hpp"
#include "pceslam/pipeline/parallel.hpp"

namespace pceslam::pipeline {
namespace {

using detail::cauchy;
using detail::skew;

constexpr double kRadPerDeg = 3.14159265358979 / 180.0;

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

/// A point measured at fraction s of the motion x (twist), in the start frame: exp(s w) p + s t.
Eigen::Vector3d apply_motion(const Vector6d& x, double s, const Eigen::Vector3d& p) {
  return exp_so3(s * x.head<3>()) * p + s * x.tail<3>();
}

/// d exp(w + dw) = exp(Jl(w) dw) exp(w): SO(3)'s left Jacobian (Barfoot, "State Estimation for
/// Robotics", eq. 7.77a); the identity to a few per cent at a sweep's few degrees.
Eigen::Matrix3d left_jacobian_so3(const Eigen::Vector3d& w) {
  const double a = w.norm();
  const Eigen::Matrix3d k = skew(w);
  if (a < 1e-8) return Eigen::Matrix3d::Identity() + 0.5 * k;
  return Eigen::Matrix3d::Identity() + (1.0 - std::cos(a)) / (a * a) * k + (a - std::sin(a)) / (a * a * a) * k * k;
}

}  // namespace

SweepModel make_sweep_model(const std::vector<Eigen::Vector3f>& edges, const std::vector<Eigen::Vector3f>& planes) {
  return {KdTree(edges), KdTree(planes)};
}

MotionPrior constant_velocity_prior(const Pose& motion, double ratio, const SweepToSweepConfig& cfg) {
  const double grow = std::max(1.0, ratio * ratio);
  const double tilt = grow * cfg.prior_sigma_deg * kRadPerDeg;
  const double yaw = grow * cfg.prior_sigma_yaw_deg * kRadPerDeg;
  const double metres = grow * cfg.prior_sigma_m;
  MotionPrior prior;
  prior.motion = motion;
  prior.information.diagonal() << 1.0 / (tilt * tilt), 1.0 / (tilt * tilt), 1.0 / (yaw * yaw),
      Eigen::Vector3d::Constant(1.0 / (metres * metres));
  return prior;
}

MotionEstimate estimate_sweep_motion(const std::vector<FeaturePoint>& edges, const std::vector<FeaturePoint>& planes,
                                     const SweepModel& model, const MotionPrior& prior, const SweepToSweepConfig& cfg) {
  MotionEstimate out;
  // The unknown is the twist x of the motion; steps are added to x, so the Jacobian below is of
  // exp(s w) p + s t itself (a left update of the whole motion would move the translation by the
  // rotation step, which that Jacobian does not know).
  const Vector6d x0 = twist(prior.motion);
  Vector6d xi = x0;
  const double point_info = 1.0 / (cfg.residual_sigma_m * cfg.residual_sigma_m);
  double lambda = cfg.lambda0;
  std::vector<Pair> pairs;
  auto residual = [](const Pair& q, const Vector6d& x) {
    const Eigen::Vector3d y = apply_motion(x, q.s, q.p) - q.c;
    if (q.line.isZero()) return q.a.dot(y);
    return (y - q.line * q.line.dot(y)).norm();
  };
  auto prior_cost = [&](const Vector6d& x) { return (x - x0).dot(prior.information * (x - x0)); };
  for (std::size_t it = 0; it < cfg.max_iterations; ++it) {
    // Correspondences at the current estimate (LOAM: lines from 5 edge neighbours, planes from 5 planar ones).
    pairs.clear();
    Eigen::Vector3d mean;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
    for (const auto& f : edges) {
      const Eigen::Vector3d p = f.p.cast<double>();
      if (!fit(model.edges, apply_motion(xi, f.time, p), cfg.max_correspondence_m, mean, es)) continue;
      if (es.eigenvalues()(2) < 3.0 * es.eigenvalues()(1)) continue;  // not a line
      pairs.push_back({p, f.time, Eigen::Vector3d::Zero(), mean, es.eigenvectors().col(2).normalized()});
    }
    for (const auto& f : planes) {
      const Eigen::Vector3d p = f.p.cast<double>();
      if (!fit(model.planes, apply_motion(xi, f.time, p), cfg.max_correspondence_m, mean, es)) continue;
      // Not a plane: too thick, thin in two directions (one ring), or mixing two surfaces.
      if (std::sqrt(std::max(0.0, es.eigenvalues()(0))) > 0.05 || es.eigenvalues()(1) < 1e-3 ||
          es.eigenvalues()(0) > 0.02 * es.eigenvalues()(1)) {
        continue;
      }
      pairs.push_back({p, f.time, es.eigenvectors().col(0).normalized(), mean, Eigen::Vector3d::Zero()});
    }
    out.correspondences = pairs.size();
    if (pairs.size() < cfg.min_correspondences) break;
    // Linearise: r(x + d) ~ r + J d with J = a^T [-s [exp(s w) p]x Jl(s w), s I], each pair
    // weighted by the robust kernel and the residual's information; the prior adds its own.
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
      j.head<3>() = -q.s * q.a.transpose() * skew(xr) * left_jacobian_so3(q.s * xi.head<3>());
      j.tail<3>() = q.s * q.a.transpose();
      const double w = cauchy(r, cfg.kernel_m) * point_info;
      h += w * j.transpose() * j;
      g += w * j.transpose() * r;
      cost += w * r * r;
    }
    h += prior.information;
    g += prior.information * (xi - x0);
    cost += prior_cost(xi);
    out.information = h;
    // Levenberg-Marquardt: damp until the step lowers the cost of these correspondences.
    bool accepted = false;
    for (int tries = 0; tries < 6 && !accepted; ++tries) {
      Matrix6d a = h;
      a.diagonal() += lambda * h.diagonal().cwiseMax(1e-6);
      const Vector6d delta = a.ldlt().solve(-g);
      const Vector6d cand = xi + delta;
      double new_cost = prior_cost(cand);
      for (const auto& q : pairs) {
        const double r = residual(q, cand);
        new_cost += cauchy(r, cfg.kernel_m) * point_info * r * r;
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
    out.rms = std::sqrt(cost / point_info / static_cast<double>(pairs.size()));
  }
  if (out.correspondences < cfg.min_correspondences) out.information = prior.information;  // the prior alone
  out.motion = from_twist(xi);
  return out;
}

SweepToSweep estimate_sweep_to_sweep(const std::vector<FeaturePoint>& edges, const std::vector<FeaturePoint>& planes,
                                     std::size_t rings, const SweepModel& previous, const MotionPrior& prior,
                                     const SweepToSweepConfig& cfg) {
  using Clock = std::chrono::steady_clock;
  const std::size_t nb = std::max<std::size_t>(1, cfg.batches);
  SweepToSweep out;
  out.batches.resize(nb);
  out.batch_ok.assign(nb, false);
  std::vector<std::vector<FeaturePoint>> be(nb), bp(nb);
  for (const auto& p : edges) be[ring_batch(p.ring, rings, nb)].push_back(p);
  for (const auto& p : planes) bp[ring_batch(p.ring, rings, nb)].push_back(p);
  // Each batch with its share of the prior: the fusion below adds the shares back to one prior.
  MotionPrior share = prior;
  share.information /= static_cast<double>(nb);
  std::vector<double> took(nb, 0.0);
  tbb::task_group tasks;
  for (std::size_t b = 0; b < nb; ++b) {
    tasks.run([&, b] {
      const auto t0 = Clock::now();
      out.batches[b] = estimate_sweep_motion(be[b], bp[b], previous, share, cfg);
      took[b] = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    });
  }
  tasks.wait();
  // Fusion: the information-weighted mean of the prior's and the batches' twists, each batch's
  // covariance what its own information leaves open plus the error its normal matrix does not
  // show (roll and pitch, then yaw, then translation).
  Matrix6d unseen = Matrix6d::Zero();
  const double tilt = cfg.batch_sigma_deg * kRadPerDeg, yaw = cfg.batch_sigma_yaw_deg * kRadPerDeg;
  unseen.diagonal() << tilt * tilt, tilt * tilt, yaw * yaw, Eigen::Vector3d::Constant(cfg.batch_sigma_m * cfg.batch_sigma_m);
  out.information = prior.information;
  Vector6d weighted = prior.information * twist(prior.motion);
  Matrix6d data = Matrix6d::Zero();
  for (std::size_t b = 0; b < nb; ++b) {
    out.batch_max_ms = std::max(out.batch_max_ms, took[b]);
    out.batch_sum_ms += took[b];
    out.batch_ok[b] = out.batches[b].correspondences >= cfg.min_correspondences;
    if (!out.batch_ok[b]) continue;
    const Eigen::LDLT<Matrix6d> own(out.batches[b].information);
    if (own.info() != Eigen::Success) continue;
    const Matrix6d info = (unseen + own.solve(Matrix6d::Identity())).inverse();
    if (!info.allFinite()) continue;
    out.information += info;
    weighted += info * twist(out.batches[b].motion);
    data += out.batches[b].information - share.information;
  }
  const Eigen::LDLT<Matrix6d> ldlt(out.information);
  const Vector6d x = ldlt.solve(weighted);
  out.motion = ldlt.info() == Eigen::Success && x.allFinite() ? from_twist(x) : prior.motion;
  // Where the pairs together know less than the prior: eigenvalues of their information
  // whitened by the prior's below 1.
  if (prior.information.diagonal().minCoeff() > 0.0) {
    const Vector6d d = prior.information.diagonal().cwiseSqrt().cwiseInverse();
    const Eigen::SelfAdjointEigenSolver<Matrix6d> es(d.asDiagonal() * data * d.asDiagonal());
    for (int i = 0; i < 6; ++i) out.degenerate += es.eigenvalues()(i) < 1.0 ? 1 : 0;
  }
  return out;
}

}  // namespace pceslam::pipeline
