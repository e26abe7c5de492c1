#include "pceslam/pipeline/sweep_to_map.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>

#include "least_squares.hpp"

namespace pceslam::pipeline {
namespace {

using detail::cauchy;
using detail::project_degenerate;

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
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  detail::neighbourhood_pca(k, [&](std::size_t q) { return tree.point(idx[q]); }, c, es);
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
      pceslam::pipeline::deskew(points, deskew->times, {SweepMotion(deskew->start.inverse() * pose)}, {}, pts);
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
        if (within(assoc_pose, 0.1) && within(deskew_pose, 0.1)) keep_stride = stride;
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
