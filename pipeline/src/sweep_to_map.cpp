#include "pceslam/pipeline/sweep_to_map.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>

#include "least_squares.hpp"
#include "pceslam/pipeline/parallel.hpp"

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

/// The normal equations of one ICP step. With deskew the unknowns are the steps of the sweep's
/// end pose e and of its start pose b (each on the right, in its own frame: rotation, then
/// translation), as in CT-ICP (Dellenbach et al., ICRA 2022): a point measured at sweep fraction
/// s has the Jacobian [s J_e, (1 - s) J_b], J_e and J_b its pose Jacobians in the end and the
/// start frame. `pose` is the information of the end pose alone with all points at the end (the
/// start tied to it): the covariance and the degeneracy test.
struct Normal {
  Matrix6d pose = Matrix6d::Zero(), ee = Matrix6d::Zero(), eb = Matrix6d::Zero(), bb = Matrix6d::Zero();
  Vector6d g = Vector6d::Zero(), ge = Vector6d::Zero(), gb = Vector6d::Zero();
  double err = 0.0;
  std::size_t n = 0;
  Normal& operator+=(const Normal& o) {
    pose += o.pose;
    ee += o.ee;
    eb += o.eb;
    bb += o.bb;
    g += o.g;
    ge += o.ge;
    gb += o.gb;
    err += o.err;
    n += o.n;
    return *this;
  }
};

/// T * exp(step) for a step (rotation, translation) in T's own frame.
Pose right_step(const Pose& t, const Vector6d& step) {
  Pose out = t;
  out.translation() += t.linear() * step.tail<3>();
  out.linear() = t.linear() * exp_so3(step.head<3>());
  return out;
}

/// The adjoint of T for twists (rotation, translation): T exp(x) = exp(Ad x) T.
Matrix6d adjoint(const Pose& t) {
  Matrix6d a = Matrix6d::Zero();
  a.topLeftCorner<3, 3>() = t.linear();
  a.bottomRightCorner<3, 3>() = t.linear();
  a.bottomLeftCorner<3, 3>() = detail::skew(t.translation()) * t.linear();
  return a;
}

/// Information of a prior with standard deviations sigma_rad (rotation) and sigma_m.
Matrix6d prior_information(double sigma_rad, double sigma_m) {
  Vector6d d;
  const double r = 1.0 / std::max(1e-12, sigma_rad * sigma_rad), t = 1.0 / std::max(1e-12, sigma_m * sigma_m);
  d << r, r, r, t, t, t;
  return d.asDiagonal();
}

/// A pose's step in a point's residual: [q x a, a] for the point q and the direction a, both
/// in the pose's frame.
Vector6d pose_jacobian(const Eigen::Vector3d& q, const Eigen::Vector3d& a) {
  Vector6d j;
  j.head<3>() = q.cross(a);
  j.tail<3>() = a;
  return j;
}

}  // namespace

IcpResult register_to_map(const std::vector<Eigen::Vector3f>& points, const MapSnapshot& map, const Pose& prediction,
                          const MappingConfig& cfg, const IcpDeskew* deskew, double prediction_sigma_m) {
  IcpResult out;
  out.pose = prediction;
  if (map.size() == 0 || points.empty()) return out;
  if (deskew && deskew->times.size() != points.size()) return out;
  const std::size_t n = points.size();
  constexpr double kDegToRad = 3.14159265358979 / 180.0;
  // How far a map neighbourhood may be: wider when the prediction is uncertain (the first sweeps).
  const double reach = std::max(cfg.max_correspondence_m, 3.0 * prediction_sigma_m);
  const double reassoc_rad = cfg.reassociate_deg * kDegToRad;
  // The association of each point: the map's plane or line near it, found at `assoc_pose` and
  // kept while the estimate stays within reassociate_m / reassociate_deg of that pose.
  struct Assoc {
    VoxelShape shape = VoxelShape::unknown;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    Eigen::Vector3d dir = Eigen::Vector3d::UnitZ();
  };
  std::vector<Assoc> assoc(n);

  // With deskew, the sweep's start pose is estimated with its end pose (the points put in the
  // end frame with the motion between them at every step), held by two priors. One is
  // continuity: the sweep starts where the last one ended (deskew->start, as exact as that pose
  // is: continuity_sigma). The other is constant velocity: the motion from start to end is the
  // last one (deskew->velocity) within what acceleration can change (deskew->motion_sigma).
  // Tying the start to the last pose exactly (deskewing with the motion from it to the estimate,
  // until 2026-12-17) carries that pose's error into this one with the opposite sign: a static
  // sensor's noise alternated and grew (0.21 degrees per sweep on the static VeloView capture;
  // with three deskew passes the track ran away, 1.6 m in 2.5 s).
  Pose start = deskew ? deskew->start : prediction;
  const Pose velocity = deskew && deskew->velocity ? *deskew->velocity : start.inverse() * prediction;
  const auto or_config = [](double given, double configured) { return given > 0.0 ? given : configured; };
  const Matrix6d continuity = deskew ? prior_information(or_config(deskew->start_sigma_deg, cfg.continuity_sigma_deg) * kDegToRad,
                                                         or_config(deskew->start_sigma_m, cfg.continuity_sigma_m))
                                     : Matrix6d::Zero();
  const Matrix6d steady = deskew ? prior_information(deskew->motion_sigma_deg * kDegToRad, deskew->motion_sigma_m) : Matrix6d::Zero();
  // The points in the end frame at the current motion; the caller's points deskewed at the
  // prediction stand for the first.
  const bool given = deskew && deskew->at_prediction && deskew->at_prediction->size() == n;
  std::vector<Eigen::Vector3f> pts = given ? *deskew->at_prediction : points;
  Pose deskewed_at = start.inverse() * prediction;  // the motion `pts` are deskewed with
  if (deskew && !given) pceslam::pipeline::deskew(points, deskew->times, {SweepMotion(deskewed_at)}, {}, pts);
  // Again only once the motion has changed by more than moves a point 1 mm (at 50 m): the
  // last steps change it by less, and a deskew of every point at every step cost 1 ms a sweep.
  const auto redeskew = [&] {
    if (!deskew) return;
    const Pose m = start.inverse() * out.pose;
    const Pose change = deskewed_at.inverse() * m;
    if (change.translation().norm() < 1e-3 && Eigen::AngleAxisd(change.linear()).angle() < 2e-5) return;
    pceslam::pipeline::deskew(points, deskew->times, {SweepMotion(m)}, {}, pts);
    deskewed_at = m;
  };

  Pose assoc_pose = prediction, assoc_start = start;
  bool need_assoc = true;
  // Coarse to fine: until the estimate first settles, only every `stride`-th point is searched
  // and used (the searches are most of ICP's time, and the far-off first steps need few
  // points); from then on all of them.
  std::size_t stride = std::max<std::size_t>(1, cfg.coarse_stride);
  double last_error = 1e9;
  // At the switch to all points: the coarse stage's points keep the neighbourhoods it found when
  // the estimate has moved less than a tenth of the re-association distance since it searched
  // (a search there would find the same ones); then this is their stride, else 0. A fifth (as
  // for convergence) cost the 1 km urban loop 3 % of its ATE; a tenth nothing.
  std::size_t keep_stride = 0;
  auto associate = [&](const Pose& pose) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 128), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i < r.end(); ++i) {
        if (keep_stride > 0 && i % keep_stride == 0) continue;
        Assoc a;
        if (i % stride != 0 || !local_fit(map, pose * pts[i].cast<double>(), cfg, reach, a.shape, a.c, a.dir)) a.shape = VoxelShape::unknown;
        assoc[i] = a;
      }
    });
  };
  // How far the estimate (its end and its start) has gone from where it was last searched,
  // against a fraction of the re-association distance: all of it (beyond) or part of it (within).
  const auto moved = [&](const Pose& from, const Pose& to, double f, bool all) {
    const Pose d = from.inverse() * to;
    const bool far_t = d.translation().norm() > f * cfg.reassociate_m, far_r = Eigen::AngleAxisd(d.linear()).angle() > f * reassoc_rad;
    return all ? far_t || far_r : !far_t && !far_r;
  };
  const auto beyond = [&](double f) { return moved(assoc_pose, out.pose, f, true) || moved(assoc_start, start, f, true); };
  const auto within = [&](double f) { return moved(assoc_pose, out.pose, f, false) && moved(assoc_start, start, f, false); };
  for (std::size_t it = 0; it < cfg.max_iterations; ++it) {
    const bool fresh = need_assoc;
    redeskew();
    if (need_assoc) {
      associate(out.pose);
      out.searched_points += (n + stride - 1) / stride - (keep_stride > 0 ? (n + keep_stride - 1) / keep_stride : 0);
      keep_stride = 0;
      assoc_pose = out.pose;
      assoc_start = start;
      need_assoc = false;
      ++out.associations;
    }
    const Pose pose = out.pose;
    const Eigen::Matrix3d rt = pose.linear().transpose(), rb = start.linear().transpose();
    const Eigen::Vector3d tb = start.translation();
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
            const Eigen::Vector3d q = pts[i].cast<double>();
            const Eigen::Vector3d x = pose * q;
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
            // In the end frame, rotation about the sensor: H stays well conditioned far from
            // the origin, and its eigenvalues mean the same everywhere (degeneracy test).
            const Vector6d j = pose_jacobian(q, rt * a);
            const double w = cauchy(res, k_robust);
            const Matrix6d jj = w * j * j.transpose();
            acc.pose.noalias() += jj;
            acc.g.noalias() += w * res * j;
            if (deskew) {
              const double se = static_cast<double>(deskew->times[i]), sb = 1.0 - se;
              const Vector6d jb = pose_jacobian(rb * (x - tb), rb * a);
              acc.ee.noalias() += se * se * jj;
              acc.eb.noalias() += se * sb * w * j * jb.transpose();
              acc.bb.noalias() += sb * sb * w * jb * jb.transpose();
              acc.ge.noalias() += se * w * res * j;
              acc.gb.noalias() += sb * w * res * jb;
            }
            acc.err += std::abs(res);
            ++acc.n;
          }
          return acc;
        },
        [](Normal a, const Normal& b) { return a += b; });
    out.correspondences = sum.n;
    if (sum.n < 30) break;
    // The points' information about the pose, in world axes (rotation about the sensor, then
    // translation): what the covariance and the degeneracy test use, the priors left out.
    Matrix6d axes = Matrix6d::Zero();
    axes.topLeftCorner<3, 3>() = pose.linear();
    axes.bottomRightCorner<3, 3>() = pose.linear();
    out.information = axes * sum.pose * axes.transpose();
    Vector6d de, db = Vector6d::Zero();
    if (deskew) {
      // The points weigh as residuals of the robust kernel's scale (a third of it: the mean
      // residual, at least 1.7 cm), the priors by their own standard deviations.
      const double v = 1.0 / ((k_robust / 3.0) * (k_robust / 3.0));
      const Pose m = start.inverse() * pose;
      const Vector6d rc = twist(deskew->start.inverse() * start);  // continuity: d/db = I
      const Vector6d rv = twist(velocity.inverse() * m);           // constant velocity: d/de = I
      const Matrix6d vb = -adjoint(m.inverse());                      // ... d/db = -Ad(m^-1)
      Eigen::Matrix<double, 12, 12> h;
      const Matrix6d eb = v * sum.eb + steady * vb;
      h << v * sum.ee + steady, eb, eb.transpose(), v * sum.bb + continuity + vb.transpose() * steady * vb;
      Eigen::Matrix<double, 12, 1> g;
      g << v * sum.ge + steady * rv, v * sum.gb + continuity * rc + vb.transpose() * steady * rv;
      const Eigen::Matrix<double, 12, 1> d = h.ldlt().solve(-g);
      de = d.head<6>();
      db = d.tail<6>();
      out.degenerate = project_degenerate(sum.pose, cfg.degeneracy_eigenvalue, de, &out.eigenvalues);
      // The start's step given the end's kept step.
      if (out.degenerate > 0) db = h.bottomRightCorner<6, 6>().ldlt().solve(-(g.tail<6>() + h.bottomLeftCorner<6, 6>() * de));
    } else {
      de = sum.pose.ldlt().solve(-sum.g);
      out.degenerate = project_degenerate(sum.pose, cfg.degeneracy_eigenvalue, de, &out.eigenvalues);
    }
    out.pose = right_step(pose, de);
    if (deskew) start = right_step(start, db);
    out.iterations = it + 1;
    const double mean = sum.err / static_cast<double>(sum.n);
    out.mean_error = mean;
    // Converged: small enough, or no longer changing (relative), or the step itself is
    // negligible; with reused associations this only holds once confirmed by fresh ones.
    const bool tiny_step = de.head<3>().norm() < 1e-6 && de.tail<3>().norm() < 1e-5 && db.head<3>().norm() < 1e-6 && db.tail<3>().norm() < 1e-5;
    const bool settled = mean < cfg.error_threshold_m || std::abs(last_error - mean) < cfg.min_error_change * mean || tiny_step;
    last_error = mean;
    if (settled && stride > 1) {
      // The coarse estimate is there: every point from now on, searched afresh (the coarse
      // stage's own points only when the estimate has moved since they were searched).
      if (within(0.1)) keep_stride = stride;
      stride = 1;
      need_assoc = true;
      continue;
    }
    if (settled) {
      // Settled on associations made within a fifth of the re-association distance: a new
      // search would find the same neighbourhoods.
      if (fresh || within(0.2)) {
        out.converged = true;
        break;
      }
      need_assoc = true;
      continue;
    }
    if (beyond(1.0)) need_assoc = true;
  }
  out.motion = start.inverse() * out.pose;
  return out;
}

}  // namespace pceslam::pipeline
