#include "pceslam/pipeline/standstill.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>

namespace pceslam::pipeline {

StandstillTest standstill_test(const Pose& reference, const IcpResult& icp) {
  // IcpResult::information is in world axes: rotation about the sensor, then translation.
  const Eigen::AngleAxisd turn(icp.pose.linear() * reference.linear().transpose());
  Vector6d d;
  d.head<3>() = turn.angle() * turn.axis();
  d.tail<3>() = icp.pose.translation() - reference.translation();
  const double sigma = std::max(1e-4, icp.mean_error * std::sqrt(M_PI / 2.0));
  const Matrix6d info = icp.information / (sigma * sigma);
  StandstillTest t;
  t.d2 = d.dot(info * d);
  // The marginal covariances (a direction without information: practically infinite).
  const Matrix6d cov = (info + 1e-9 * Matrix6d::Identity()).ldlt().solve(Matrix6d::Identity());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> rot(cov.topLeftCorner<3, 3>(), Eigen::EigenvaluesOnly);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> tra(cov.bottomRightCorner<3, 3>(), Eigen::EigenvaluesOnly);
  t.worst_sigma_deg = std::sqrt(std::max(0.0, rot.eigenvalues()(2))) * 180.0 / M_PI;
  t.worst_sigma_m = std::sqrt(std::max(0.0, tra.eigenvalues()(2)));
  return t;
}

}  // namespace pceslam::pipeline
