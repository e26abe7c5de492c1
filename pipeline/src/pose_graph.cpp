#include "pceslam/pipeline/pose_graph.hpp"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <chrono>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/Geometry>

namespace pceslam::pipeline {
namespace {

template <typename T>
using Quat = Eigen::Quaternion<T>;
template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;

/// The error of the estimated T_a^-1 T_b against an expected motion, as the rotation vector of
/// (expected^-1 estimated) (twice its quaternion's vector part, to first order) and the
/// translation difference, whitened by `sqrt_info`: an edge's and a loop closure's residual.
template <typename T>
void relative_error(const T* qa, const T* ta, const T* qb, const T* tb, const Quat<T>& q_expected, const Vec3<T>& t_expected,
                    const Matrix6d& sqrt_info, T* out) {
  const Eigen::Map<const Quat<T>> q_a(qa), q_b(qb);
  const Eigen::Map<const Vec3<T>> t_a(ta), t_b(tb);
  const Quat<T> qa_inv = q_a.conjugate();
  const Quat<T> dq = q_expected.conjugate() * (qa_inv * q_b);
  Eigen::Matrix<T, 6, 1> e;
  e.template head<3>() = T(2.0) * dq.vec();
  e.template tail<3>() = qa_inv * (t_b - t_a) - t_expected;
  Eigen::Map<Eigen::Matrix<T, 6, 1>> r(out);
  r = sqrt_info.template cast<T>() * e;
}

/// An odometry edge: the measured motion followed by the systematic tilt over its travel
/// (PoseGraph::set_tilt_rate_prior) is what T_a^-1 T_b is expected to be.
struct EdgeCost {
  EdgeCost(const Pose& measured, const Matrix6d& sqrt_information)
      : q_(measured.linear()), t_(measured.translation()), sqrt_info_(sqrt_information),
        across_(Eigen::Vector3d::UnitZ().cross(measured.translation())) {}

  template <typename T>
  bool operator()(const T* qa, const T* ta, const T* qb, const T* tb, const T* rate, T* out) const {
    const Vec3<T> tilt = across_.template cast<T>() * rate[0] + t_.template cast<T>() * rate[1];
    T tq[4];
    const T aa[3] = {tilt[0], tilt[1], tilt[2]};
    ceres::AngleAxisToQuaternion(aa, tq);  // w x y z
    const Quat<T> q_tilt(tq[0], tq[1], tq[2], tq[3]);
    relative_error(qa, ta, qb, tb, Quat<T>(q_.template cast<T>() * q_tilt), Vec3<T>(t_.template cast<T>()), sqrt_info_, out);
    return true;
  }

  Eigen::Quaterniond q_;
  Eigen::Vector3d t_;
  Matrix6d sqrt_info_;
  Eigen::Vector3d across_;  ///< z x t: the axis a cone's tilt turns about
};

/// A loop closure: the measured relative pose itself (no tilt rate: the closure measures it
/// directly).
struct LoopCost {
  LoopCost(const Pose& measured, const Matrix6d& sqrt_information) : q_(measured.linear()), t_(measured.translation()), sqrt_info_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* qa, const T* ta, const T* qb, const T* tb, T* out) const {
    relative_error(qa, ta, qb, tb, Quat<T>(q_.template cast<T>()), Vec3<T>(t_.template cast<T>()), sqrt_info_, out);
    return true;
  }

  Eigen::Quaterniond q_;
  Eigen::Vector3d t_;
  Matrix6d sqrt_info_;
};

/// The tilt rates' zero-mean prior.
struct TiltRatePriorCost {
  explicit TiltRatePriorCost(double inv_sigma) : inv_sigma_(inv_sigma) {}
  template <typename T>
  bool operator()(const T* rate, T* out) const {
    out[0] = rate[0] * T(inv_sigma_);
    out[1] = rate[1] * T(inv_sigma_);
    return true;
  }
  double inv_sigma_;
};

/// A fix: placement * keyframe * lever + bias against the measured ENU position.
struct FixCost {
  FixCost(const Eigen::Vector3d& lever, const Eigen::Vector3d& enu, const Eigen::Vector3d& inv_sigma)
      : lever_(lever), enu_(enu), inv_sigma_(inv_sigma) {}

  template <typename T>
  bool operator()(const T* qk, const T* tk, const T* qp, const T* tp, const T* b, T* out) const {
    const Eigen::Map<const Quat<T>> q_k(qk), q_p(qp);
    const Eigen::Map<const Vec3<T>> t_k(tk), t_p(tp), bias(b);
    const Vec3<T> antenna_map = q_k * lever_.template cast<T>() + t_k;
    const Vec3<T> predicted = q_p * antenna_map + t_p + bias;
    for (int i = 0; i < 3; ++i) out[i] = (predicted[i] - T(enu_[i])) * T(inv_sigma_[i]);
    return true;
  }

  Eigen::Vector3d lever_, enu_, inv_sigma_;  ///< inv_sigma 0: the axis is not measured
};

/// The bias's step from one fix to the next: b - phi b_prev, with the Gauss-Markov process's
/// innovation sigma.
struct BiasStepCost {
  BiasStepCost(double phi, const Eigen::Vector3d& inv_sigma) : phi_(phi), inv_sigma_(inv_sigma) {}
  template <typename T>
  bool operator()(const T* prev, const T* b, T* out) const {
    for (int i = 0; i < 3; ++i) out[i] = (b[i] - T(phi_) * prev[i]) * T(inv_sigma_[i]);
    return true;
  }
  double phi_;
  Eigen::Vector3d inv_sigma_;
};

/// The first fix's bias (and one after an uncorrelated gap) in its stationary distribution.
struct BiasPriorCost {
  explicit BiasPriorCost(const Eigen::Vector3d& inv_sigma) : inv_sigma_(inv_sigma) {}
  template <typename T>
  bool operator()(const T* b, T* out) const {
    for (int i = 0; i < 3; ++i) out[i] = b[i] * T(inv_sigma_[i]);
    return true;
  }
  Eigen::Vector3d inv_sigma_;
};

/// Up (ENU's z) in the map frame near where it is expected: the difference's map x and y over
/// the tilt's sigma (free of the placement's heading).
struct TiltCost {
  TiltCost(const Eigen::Vector3d& up_in_map, double inv_sigma) : up_(up_in_map), inv_sigma_(inv_sigma) {}
  template <typename T>
  bool operator()(const T* qp, T* out) const {
    const Eigen::Map<const Quat<T>> q(qp);
    const Vec3<T> up = q.conjugate() * Vec3<T>(T(0), T(0), T(1));
    out[0] = (up.x() - T(up_.x())) * T(inv_sigma_);
    out[1] = (up.y() - T(up_.y())) * T(inv_sigma_);
    return true;
  }
  Eigen::Vector3d up_;
  double inv_sigma_;
};

Eigen::Vector3d inverse(const Eigen::Vector3d& sigma) {
  Eigen::Vector3d out;
  for (int i = 0; i < 3; ++i) out[i] = sigma[i] > 0.0 ? 1.0 / sigma[i] : 0.0;
  return out;
}

}  // namespace

PoseGraph::State PoseGraph::to_state(const Pose& p) {
  const Eigen::Quaterniond q(p.linear());
  return State{{q.x(), q.y(), q.z(), q.w()}, {p.translation().x(), p.translation().y(), p.translation().z()}};
}

Pose PoseGraph::to_pose(const State& s) {
  Pose p = Pose::Identity();
  p.linear() = Eigen::Quaterniond(s.q[3], s.q[0], s.q[1], s.q[2]).normalized().toRotationMatrix();
  p.translation() = Eigen::Vector3d(s.t[0], s.t[1], s.t[2]);
  return p;
}

std::size_t PoseGraph::add_keyframe(const Pose& initial) { return add_keyframe(initial, Edge{}); }

std::size_t PoseGraph::add_keyframe(const Pose& initial, const Edge& from_previous) {
  poses_.push_back(to_state(initial));
  edges_.push_back(from_previous);
  return poses_.size() - 1;
}

std::size_t PoseGraph::add_fix(const Fix& fix) {
  fixes_.push_back(fix);
  biases_.push_back({0.0, 0.0, 0.0});
  if (fixes_.size() > 1) {
    // The bias as the process predicts it from the previous fix's.
    const auto& prev = biases_[biases_.size() - 2];
    for (int i = 0; i < 3; ++i) biases_.back()[static_cast<std::size_t>(i)] = fix.phi * prev[static_cast<std::size_t>(i)];
  }
  return fixes_.size() - 1;
}

std::size_t PoseGraph::add_loop(const Loop& loop) {
  loops_.push_back(loop);
  return loops_.size() - 1;
}

std::size_t PoseGraph::add_tie(const Tie& tie) {
  ties_.push_back(tie);
  tie_ends_.push_back(to_state(tie.T_map_stored));
  return ties_.size() - 1;
}

void PoseGraph::relax(std::size_t first, std::size_t last, double sigma_m) {
  last = std::min(last, edges_.size() - 1);
  if (last <= first) return;
  const double n = static_cast<double>(last - first);
  const double var = sigma_m * sigma_m / n;
  for (std::size_t i = first + 1; i <= last; ++i) {
    Matrix6d cov = edges_[i].information.inverse();
    cov.diagonal() += (Vector6d() << Eigen::Vector3d::Constant(var / 400.0), Eigen::Vector3d::Constant(var)).finished();
    const Matrix6d info = cov.inverse();
    edges_[i].information = 0.5 * (info + info.transpose());
  }
}

void PoseGraph::set_placement(const Pose& T_enu_map, const Eigen::Vector3d& up_in_map, double tilt_sigma_rad) {
  placement_ = to_state(T_enu_map);
  up_in_map_ = up_in_map.normalized();
  tilt_sigma_rad_ = tilt_sigma_rad;
}

Pose PoseGraph::keyframe(std::size_t i) const { return to_pose(poses_[i]); }
Pose PoseGraph::placement() const { return to_pose(placement_); }

Eigen::Vector3d PoseGraph::antenna(std::size_t i) const {
  const Fix& f = fixes_[i];
  return placement() * (keyframe(f.keyframe) * f.lever);
}

PoseGraph::Report PoseGraph::solve(std::size_t first_keyframe, std::size_t first_fix, std::size_t max_iterations, int threads) {
  const auto t0 = std::chrono::steady_clock::now();
  Report rep;
  if (poses_.empty()) return rep;
  first_keyframe = std::max<std::size_t>(first_keyframe, 1);  // the first keyframe is the gauge
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  ceres::EigenQuaternionManifold quaternion;
  // A fix more than 3 sigma off weighs as a linear, not a quadratic, cost (a multipath jump the
  // gate let through moves the graph little).
  ceres::HuberLoss huber(3.0);

  auto add_pose_block = [&](std::size_t i) {
    problem.AddParameterBlock(poses_[i].q, 4, &quaternion);
    problem.AddParameterBlock(poses_[i].t, 3);
    if (i < first_keyframe) {
      problem.SetParameterBlockConstant(poses_[i].q);
      problem.SetParameterBlockConstant(poses_[i].t);
    }
  };
  const std::size_t from = first_keyframe - 1;  // the held keyframe the window hangs from
  for (std::size_t i = from; i < poses_.size(); ++i) add_pose_block(i);
  problem.AddParameterBlock(tilt_rate_, 2);
  const bool gated = tilt_rate_sigma_ > 0.0 && tilt_rate_gate_ > 0.0;
  if (tilt_rate_sigma_ > 0.0) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<TiltRatePriorCost, 2, 2>(new TiltRatePriorCost(1.0 / tilt_rate_sigma_)), nullptr,
                             tilt_rate_);
  }
  if (tilt_rate_sigma_ <= 0.0 || (gated && !tilt_rate_kept_)) problem.SetParameterBlockConstant(tilt_rate_);
  for (std::size_t i = from + 1; i < poses_.size(); ++i) {
    const Matrix6d L = edges_[i].information.llt().matrixU();
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<EdgeCost, 6, 4, 3, 4, 3, 2>(new EdgeCost(edges_[i].measured, L)), nullptr,
                             poses_[i - 1].q, poses_[i - 1].t, poses_[i].q, poses_[i].t, tilt_rate_);
  }
  // A closure's whitened residual beyond about 3 (its 6 degrees of freedom at 2.5 sigma) weighs
  // less and less: the Cauchy loss's influence falls back towards 0 far out.
  ceres::CauchyLoss cauchy(3.0);
  for (const Loop& l : loops_) {
    if (l.from < from || l.to < from) continue;  // hangs from a keyframe outside the window
    const Matrix6d L = l.information.llt().matrixU();
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<LoopCost, 6, 4, 3, 4, 3>(new LoopCost(l.measured, L)), &cauchy, poses_[l.from].q,
                             poses_[l.from].t, poses_[l.to].q, poses_[l.to].t);
  }
  for (std::size_t i = 0; i < ties_.size(); ++i) {
    const Tie& t = ties_[i];
    if (t.keyframe < from) continue;
    State& end = tie_ends_[i];
    problem.AddParameterBlock(end.q, 4, &quaternion);
    problem.AddParameterBlock(end.t, 3);
    problem.SetParameterBlockConstant(end.q);
    problem.SetParameterBlockConstant(end.t);
    const Matrix6d L = t.information.llt().matrixU();
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<LoopCost, 6, 4, 3, 4, 3>(new LoopCost(t.measured, L)), &cauchy, end.q, end.t,
                             poses_[t.keyframe].q, poses_[t.keyframe].t);
  }
  bool any_fix = false;
  for (std::size_t k = first_fix; k < fixes_.size(); ++k) {
    const Fix& f = fixes_[k];
    if (f.keyframe < from) continue;  // hangs from a keyframe outside the window
    if (!any_fix) {
      problem.AddParameterBlock(placement_.q, 4, &quaternion);
      problem.AddParameterBlock(placement_.t, 3);
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<TiltCost, 2, 4>(new TiltCost(up_in_map_, 1.0 / tilt_sigma_rad_)), nullptr, placement_.q);
      any_fix = true;
    }
    Eigen::Vector3d inv_white = inverse(f.white_sigma);
    if (!f.has_height) inv_white.z() = 0.0;
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<FixCost, 3, 4, 3, 4, 3, 3>(new FixCost(f.lever, f.enu, inv_white)), &huber,
                             poses_[f.keyframe].q, poses_[f.keyframe].t, placement_.q, placement_.t, biases_[k].data());
    const Eigen::Vector3d inv_bias = inverse(f.bias_sigma);
    if (k > 0 && f.phi > 0.0) {
      const Eigen::Vector3d inv_step = inv_bias / std::sqrt(std::max(1e-12, 1.0 - f.phi * f.phi));
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BiasStepCost, 3, 3, 3>(new BiasStepCost(f.phi, inv_step)), nullptr,
                               biases_[k - 1].data(), biases_[k].data());
      if (k == first_fix || fixes_[k - 1].keyframe < from) problem.SetParameterBlockConstant(biases_[k - 1].data());
    } else {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BiasPriorCost, 3, 3>(new BiasPriorCost(inv_bias)), nullptr, biases_[k].data());
    }
  }
  ceres::Solver::Options opt;
  opt.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)) opt.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
  opt.max_num_iterations = static_cast<int>(max_iterations);
  opt.num_threads = threads;
  opt.logging_type = ceres::SILENT;
  opt.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(opt, &problem, &summary);
  rep.iterations = static_cast<std::size_t>(summary.iterations.size());
  rep.initial_cost = summary.initial_cost;
  // The gate: every kTestEvery-th window solve and every solve of the whole graph, the rate's
  // test decides whether the next solves (and this one, solved again) carry it.
  constexpr std::size_t kTestEvery = 10;
  const bool whole = first_keyframe <= 1 && first_fix == 0;
  if (gated && summary.IsSolutionUsable() && (whole || ++solves_since_test_ >= kTestEvery)) {
    solves_since_test_ = 0;
    Eigen::Vector2d estimate;
    tilt_rate_chi2_ = tilt_rate_test(problem, estimate);
    const bool keep = tilt_rate_chi2_ >= tilt_rate_gate_;
    if (keep != tilt_rate_kept_) {  // solved again with the rate freed from 0, or held at 0
      tilt_rate_kept_ = keep;
      tilt_rate_[0] = keep ? estimate.x() : 0.0;
      tilt_rate_[1] = keep ? estimate.y() : 0.0;
      if (keep) {
        problem.SetParameterBlockVariable(tilt_rate_);
      } else {
        problem.SetParameterBlockConstant(tilt_rate_);
      }
      ceres::Solve(opt, &problem, &summary);
      rep.iterations += static_cast<std::size_t>(summary.iterations.size());
    }
  } else if (!gated) {
    tilt_rate_kept_ = tilt_rate_sigma_ > 0.0;
  }
  rep.final_cost = summary.final_cost;
  rep.usable = summary.IsSolutionUsable();
  rep.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

double PoseGraph::tilt_rate_test(ceres::Problem& problem, Eigen::Vector2d& estimate) {
  // With the rate free in the problem (held at 0 when the gate had left it out): its marginal
  // covariance C and the cost's gradient g there. The others are at their optimum, so one Newton
  // step gives the free estimate, rate - C g (the rate itself when it was free: g = 0), and the
  // test is that estimate against C.
  const bool held = problem.IsParameterBlockConstant(tilt_rate_);
  if (held) problem.SetParameterBlockVariable(tilt_rate_);
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::SPARSE_QR;
  if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)) co.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
  ceres::Covariance covariance(co);
  const std::vector<std::pair<const double*, const double*>> blocks{{tilt_rate_, tilt_rate_}};
  Eigen::Matrix2d C;
  const bool have = covariance.Compute(blocks, &problem) && covariance.GetCovarianceBlock(tilt_rate_, tilt_rate_, C.data());
  Eigen::Vector2d g = Eigen::Vector2d::Zero();
  if (have && held) {
    ceres::Problem::EvaluateOptions eo;
    eo.parameter_blocks = {tilt_rate_};
    std::vector<double> gradient;
    if (problem.Evaluate(eo, nullptr, nullptr, &gradient, nullptr) && gradient.size() == 2) g = Eigen::Vector2d(gradient[0], gradient[1]);
  }
  if (held) problem.SetParameterBlockConstant(tilt_rate_);
  if (!have || !(C.determinant() > 0.0)) return -1.0;  // C symmetric: its storage order does not matter
  estimate = Eigen::Vector2d(tilt_rate_[0], tilt_rate_[1]) - C * g;
  return estimate.dot(C.ldlt().solve(estimate));
}

}  // namespace pceslam::pipeline
