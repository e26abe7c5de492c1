#include "pceslam/pipeline/registration.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>

namespace pceslam::pipeline {
namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

/// Keeps the step only along the well-constrained directions of H (Zhang, Kaess and Singh,
/// "On degeneracy of optimization-based state estimation problems", ICRA 2016).
int project_degenerate(const Matrix6d& h, double threshold, Vector6d& delta, Vector6d* eigenvalues = nullptr) {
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

/// One linearised correspondence: residual r ~ a^T (x - c) for the point at sweep fraction s.
struct Pair {
  Eigen::Vector3d p;  ///< measured (sensor frame at its time)
  double s;
  Eigen::Vector3d a;  ///< unit: plane normal, or the perpendicular to the line
  Eigen::Vector3d c;  ///< a point of the plane or line
  Eigen::Vector3d line = Eigen::Vector3d::Zero();  ///< line direction (zero for planes)
};

double cauchy(double r, double k) { return 1.0 / (1.0 + (r / k) * (r / k)); }

/// PCA of up to 5 neighbours: mean, eigenvalues ascending, eigenvectors.
bool fit(const KdTree& tree, const Eigen::Vector3d& x, double max_dist, Eigen::Vector3d& mean,
         Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>& es) {
  std::size_t idx[5];
  float d2[5];
  const std::size_t n = tree.knn(x.cast<float>(), 5, idx, d2);
  if (n < 5 || static_cast<double>(d2[4]) > max_dist * max_dist) return false;
  mean.setZero();
  for (std::size_t i = 0; i < n; ++i) mean += tree.points()[idx[i]].cast<double>();
  mean /= static_cast<double>(n);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = tree.points()[idx[i]].cast<double>() - mean;
    cov += d * d.transpose();
  }
  es.computeDirect(cov / static_cast<double>(n));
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
  Vector6d xi;
  xi.head<3>() = log_so3(initial.linear());
  xi.tail<3>() = initial.translation();
  const Vector6d xi0 = xi;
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
      Pose mm = Pose::Identity();
      mm.linear() = exp_so3(xi.head<3>());
      mm.translation() = xi.tail<3>();
      mm = apply_left(delta, mm);
      Vector6d cand;
      cand.head<3>() = log_so3(mm.linear());
      cand.tail<3>() = mm.translation();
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
  (void)xi0;
  out.motion = Pose::Identity();
  out.motion.linear() = exp_so3(xi.head<3>());
  out.motion.translation() = xi.tail<3>();
  return out;
}

namespace {

/// The plane (or steep line) of the k map points nearest to x (LOAM's mapping step).
bool local_fit(const MapSnapshot& tree, const Eigen::Vector3d& x, const MappingConfig& cfg, double reach, VoxelShape& shape,
               Eigen::Vector3d& c, Eigen::Vector3d& dir) {
  std::size_t idx[8];
  float d2[8];
  // The nearest map point within `reach`; the farthest neighbour within twice the correspondence
  // limit (plus the widening while the prediction is uncertain): a compact neighbourhood.
  // The search stops at `far`: a neighbourhood with fewer than k points within it is no fit.
  const std::size_t want = std::min<std::size_t>(cfg.normal_neighbours, 8);
  const double far = 2.0 * cfg.max_correspondence_m + std::max(0.0, reach - cfg.max_correspondence_m);
  const std::size_t k = tree.knn(x.cast<float>(), want, idx, d2, static_cast<float>(far * far));
  if (k < std::min(want, tree.size()) || k < 4 || static_cast<double>(d2[0]) > reach * reach) return false;
  c.setZero();
  for (std::size_t q = 0; q < k; ++q) c += tree.point(idx[q]).cast<double>();
  c /= static_cast<double>(k);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t q = 0; q < k; ++q) {
    const Eigen::Vector3d dq = tree.point(idx[q]).cast<double>() - c;
    cov += dq * dq.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(cov / static_cast<double>(k));
  const Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);
  const double rms = cfg.max_plane_rms_m;
  // A plane needs spread in two directions (one ring's points lie on a line); a line is kept
  // only when steep (poles, corners): a ring's arc on the ground is horizontal and says nothing
  // about the surface across it.
  if (ev(0) < rms * rms && ev(1) > 4.0 * ev(0) && ev(1) > 0.0025) {
    shape = VoxelShape::plane;
    dir = es.eigenvectors().col(0).normalized();
    return true;
  }
  if (ev(2) > 9.0 * ev(1) && std::abs(es.eigenvectors().col(2).normalized().z()) > 0.8) {
    shape = VoxelShape::line;
    dir = es.eigenvectors().col(2).normalized();
    return true;
  }
  return false;
}

struct Normal {
  Matrix6d h = Matrix6d::Zero();
  Vector6d g = Vector6d::Zero();
  double err = 0.0;
  std::size_t n = 0;
};

}  // namespace

IcpResult register_to_map(const std::vector<Eigen::Vector3f>& points, const MapSnapshot& map, const Pose& prediction,
                          const MappingConfig& cfg, const IcpDeskew* deskew, double prediction_sigma_m) {
  IcpResult out;
  out.pose = prediction;
  if (map.size() == 0 || points.empty()) return out;
  if (deskew && deskew->times.size() != points.size()) return out;
  const std::size_t n = points.size();
  // How far a map neighbourhood may be: wider when the prediction is uncertain (the first sweeps).
  const double reach = std::max(cfg.max_correspondence_m, 3.0 * prediction_sigma_m);
  const double reassoc_rad = cfg.reassociate_deg * 3.14159265358979 / 180.0;
  constexpr std::uint32_t kNone = 0xFFFFFFFFU;
  // The association of each point: the map's plane or line near it, found at `assoc_pose` and
  // kept while the estimate stays within reassociate_m / reassociate_deg of that pose.
  struct Assoc {
    VoxelShape shape = VoxelShape::unknown;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    Eigen::Vector3d dir = Eigen::Vector3d::UnitZ();
  };
  std::vector<Assoc> assoc(n);
  // In the end frame, deskewed again at each association; the caller's points deskewed at the
  // prediction stand for the first deskew.
  const bool given = deskew && deskew->at_prediction && deskew->at_prediction->size() == n;
  std::vector<Eigen::Vector3f> pts = given ? *deskew->at_prediction : points;
  std::vector<std::uint32_t> nearest;
  Pose assoc_pose = prediction;
  bool need_assoc = true;
  // Coarse to fine: until the estimate first settles, only every `stride`-th point is searched
  // and used (the searches are most of ICP's time, and the far-off first steps need few
  // points); from then on all of them.
  std::size_t stride = std::max<std::size_t>(1, cfg.coarse_stride);
  double last_error = 1e9;
  bool settled_once = false;
  std::size_t deskews = 0;
  Pose deskew_pose = prediction;  // the pose the points were last deskewed with
  // At the switch to all points: the coarse stage's points keep the neighbourhoods it found when
  // the estimate has moved less than a tenth of the re-association distance since it searched
  // and deskewed (a search there would find the same ones); then this is their stride, else 0.
  // A fifth (as for convergence) cost the 1 km urban loop 3 % of its ATE; a tenth nothing.
  std::size_t keep_stride = 0;
  auto associate = [&](const Pose& pose, bool redeskew) {
    if (given && redeskew && deskews == 0) {
      ++deskews;  // the first deskew, at the prediction, is the caller's (pts holds it)
    } else if (deskew && redeskew) {
      ++deskews;
      deskew_pose = pose;
      const SweepMotion motion(deskew->start.inverse() * pose);
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 512), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) {
          pts[i] = motion.to_end(deskew->times[i], points[i].cast<double>()).cast<float>();
        }
      });
    }
    if (cfg.cached_fits) {
      // The nearest map point of each point (in parallel), then the fits of the map points not
      // seen yet (serially: the cache is shared by the registrations of one local map).
      if (map.fits.size() != map.size()) {
        map.fits.assign(map.size(), {});
        map.fitted.assign(map.size(), 0);
      }
      nearest.assign(n, kNone);
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 256), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) {
          std::size_t idx = 0;
          float d2 = 0;
          const Eigen::Vector3f x = (pose * pts[i].cast<double>()).cast<float>();
          if (map.knn(x, 1, &idx, &d2, static_cast<float>(reach * reach)) == 1) {
            nearest[i] = static_cast<std::uint32_t>(idx);
          }
        }
      });
      for (std::size_t i = 0; i < n; ++i) {
        const std::uint32_t m = nearest[i];
        assoc[i] = {};
        if (m == kNone) continue;
        if (!map.fitted[m]) {
          map.fitted[m] = 1;
          VoxelShape shape = VoxelShape::unknown;
          Eigen::Vector3d c, dir;
          if (local_fit(map, map.point(m).cast<double>(), cfg, cfg.max_correspondence_m, shape, c, dir)) {
            map.fits[m] = {static_cast<std::uint8_t>(shape), c.cast<float>(), dir.cast<float>()};
          }
        }
        const MapSnapshot::Fit& f = map.fits[m];
        assoc[i] = {static_cast<VoxelShape>(f.shape), f.centroid.cast<double>(), f.dir.cast<double>()};
      }
      return;
    }
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 128), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i < r.end(); ++i) {
        if (keep_stride > 0 && i % keep_stride == 0) continue;
        Assoc a;
        if (i % stride != 0 || !local_fit(map, pose * pts[i].cast<double>(), cfg, reach, a.shape, a.c, a.dir)) a.shape = VoxelShape::unknown;
        assoc[i] = a;
      }
    });
  };
  for (std::size_t it = 0; it < cfg.max_iterations; ++it) {
    const bool fresh = need_assoc;
    if (need_assoc) {
      // The points are deskewed again only at the first association and once the estimate has
      // settled (up to deskew_passes): the fixed point of deskewing with the motion from the
      // previous pose carries that pose's error into this one with the opposite sign.
      associate(out.pose, it == 0 || (settled_once && deskews < cfg.deskew_passes));
      out.searched_points += (n + stride - 1) / stride - (keep_stride > 0 ? (n + keep_stride - 1) / keep_stride : 0);
      keep_stride = 0;
      settled_once = false;
      assoc_pose = out.pose;
      need_assoc = false;
      ++out.associations;
    }
    const Pose pose = out.pose;
    const Eigen::Vector3d centre = pose.translation();
    // The robust kernel's scale: three times the mean residual, within [5 cm, 30 cm]; while the
    // prediction is more uncertain than that (the first sweeps), as wide as its uncertainty at
    // first, so that the points saying where the prediction is wrong keep their weight.
    const double k_robust = std::clamp(3.0 * (last_error < 1e8 ? last_error : std::max(0.1, prediction_sigma_m / 3.0)), 0.05,
                                       std::max(0.3, std::min(prediction_sigma_m, reach)));
    // The normal equations, split over the cores; deterministic, so a run gives the same
    // trajectory every time (the order of floating-point sums is fixed).
    const Normal sum = tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(0, n, 256), Normal{},
        [&](const tbb::blocked_range<std::size_t>& r, Normal acc) {
          for (std::size_t i = r.begin(); i < r.end(); ++i) {
            const Assoc& m = assoc[i];
            if (m.shape == VoxelShape::unknown) continue;
            const Eigen::Vector3d x = pose * pts[i].cast<double>();
            Eigen::Vector3d a;
            double res = 0.0;
            if (m.shape == VoxelShape::plane) {
              a = m.dir;
              res = a.dot(x - m.c);
            } else {
              const Eigen::Vector3d y = x - m.c;
              const Eigen::Vector3d perp = y - m.dir * m.dir.dot(y);
              res = perp.norm();
              if (res < 1e-9) continue;
              a = perp / res;
            }
            if (std::abs(res) > reach) continue;
            // Rotation about the sensor, not the world origin: H stays well conditioned far
            // from the origin, and its eigenvalues mean the same everywhere (degeneracy test).
            Eigen::Matrix<double, 1, 6> j;
            j.head<3>() = (x - centre).cross(a).transpose();
            j.tail<3>() = a.transpose();
            const double w = cauchy(res, k_robust);
            acc.h.noalias() += w * j.transpose() * j;
            acc.g.noalias() += w * j.transpose() * res;
            acc.err += std::abs(res);
            ++acc.n;
          }
          return acc;
        },
        [](Normal a, const Normal& b) {
          a.h += b.h;
          a.g += b.g;
          a.err += b.err;
          a.n += b.n;
          return a;
        });
    out.correspondences = sum.n;
    if (sum.n < 30) break;
    out.information = sum.h;
    Vector6d delta = sum.h.ldlt().solve(-sum.g);
    out.degenerate = project_degenerate(sum.h, cfg.degeneracy_eigenvalue, delta, &out.eigenvalues);
    out.pose.linear() = exp_so3(delta.head<3>()) * out.pose.linear();
    out.pose.translation() += delta.tail<3>();
    out.iterations = it + 1;
    const double mean = sum.err / static_cast<double>(sum.n);
    out.mean_error = mean;
    // Converged: small enough, or no longer changing (relative), or the step itself is
    // negligible; with reused associations this only holds once confirmed by fresh ones.
    const bool tiny_step = delta.head<3>().norm() < 1e-6 && delta.tail<3>().norm() < 1e-5;
    const bool settled = mean < cfg.error_threshold_m || std::abs(last_error - mean) < cfg.min_error_change * mean || tiny_step;
    last_error = mean;
    // How far the estimate has gone from a pose (the last search's, the last deskew's), against
    // a fraction of the re-association distance: all of it (beyond) or part of it (within).
    const auto beyond = [&](const Pose& from, double f) {
      const Pose d = from.inverse() * out.pose;
      return d.translation().norm() > f * cfg.reassociate_m || Eigen::AngleAxisd(d.linear()).angle() > f * reassoc_rad;
    };
    const auto within = [&](const Pose& from, double f) {
      const Pose d = from.inverse() * out.pose;
      return d.translation().norm() < f * cfg.reassociate_m && Eigen::AngleAxisd(d.linear()).angle() < f * reassoc_rad;
    };
    if (settled && stride > 1) {
      // The coarse estimate is there: deskewed again with it (as after any settled estimate),
      // and every point from now on, searched afresh (the coarse stage's own points only when
      // the estimate has moved since they were searched: keep_stride). But when it is far from
      // the pose of the last deskew (a prediction off in a sharp turn), deskewing again moves
      // the points enough that a full search there would be followed by another one: then the
      // coarse stage settles once more on the points deskewed again first.
      const bool redeskew_coarse = deskew && deskews < cfg.deskew_passes && beyond(deskew_pose, 1.0);
      if (!redeskew_coarse) {
        if (!cfg.cached_fits && within(assoc_pose, 0.1) && within(deskew_pose, 0.1)) keep_stride = stride;
        stride = 1;
      }
      settled_once = true;
      need_assoc = true;
      continue;
    }
    if (settled) {
      settled_once = true;
      const bool deskewed = !deskew || deskews >= cfg.deskew_passes;
      // Settled on associations made within a fifth of the re-association distance: a new
      // search would find the same neighbourhoods.
      const bool near = within(assoc_pose, 0.2);
      if (deskewed && (fresh || near)) {
        out.converged = true;
        break;
      }
      need_assoc = true;
      continue;
    }
    if (beyond(assoc_pose, 1.0)) need_assoc = true;
  }
  return out;
}

}  // namespace pceslam::pipeline
