#include "pceslam/eval/trajectory.hpp"

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include "pceslam/drivers/tum.hpp"

namespace pceslam::eval {

Trajectory read_trajectory(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path.string() + ": cannot be read");
  Trajectory out;
  std::string line;
  std::size_t lineno = 0;
  bool csv = false;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty() || line[0] == '#') continue;
    if (out.empty() && !csv && line.rfind("time_s,x_m,y_m,z_m", 0) == 0) {
      csv = true;  // the simulator's position files (groundtruth_antenna.csv): positions alone
      continue;
    }
    if (csv) {
      std::istringstream cs(line);
      std::string field;
      double v[4];
      for (double& d : v) {
        char* end = nullptr;
        if (!std::getline(cs, field, ',') || (d = std::strtod(field.c_str(), &end), end == field.c_str()) || !std::isfinite(d)) {
          throw std::runtime_error(path.string() + ":" + std::to_string(lineno) + ": expected time_s,x_m,y_m,z_m numbers");
        }
      }
      Stamped s;
      s.t = v[0];
      s.pose.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
      out.push_back(s);
      continue;
    }
    std::istringstream ss(line);
    std::vector<double> v;
    double x = 0;
    while (ss >> x) v.push_back(x);
    if (!ss.eof()) throw std::runtime_error(path.string() + ":" + std::to_string(lineno) + ": not a number");
    for (double d : v) {
      if (!std::isfinite(d)) throw std::runtime_error(path.string() + ":" + std::to_string(lineno) + ": not finite");
    }
    Stamped s;
    if (v.size() == 8) {
      s.t = v[0];
      Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
      if (q.norm() < 1e-6) throw std::runtime_error(path.string() + ":" + std::to_string(lineno) + ": zero quaternion");
      s.pose.linear() = q.normalized().toRotationMatrix();
      s.pose.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    } else if (v.size() == 12) {
      s.t = static_cast<double>(out.size());
      Eigen::Matrix3d r;
      r << v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10];
      // Re-orthonormalise (files carry 6-9 digits).
      const Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
      s.pose.linear() = svd.matrixU() * svd.matrixV().transpose();
      s.pose.translation() = Eigen::Vector3d(v[3], v[7], v[11]);
    } else {
      throw std::runtime_error(path.string() + ":" + std::to_string(lineno) + ": expected 8 (TUM) or 12 (KITTI) numbers, got " +
                               std::to_string(v.size()));
    }
    out.push_back(s);
  }
  return out;
}

void write_tum(const std::filesystem::path& path, const Trajectory& t) {
  std::ofstream out(path);
  for (const auto& s : t) {
    const Eigen::Quaterniond q(s.pose.linear());
    const Eigen::Vector3d p = s.pose.translation();
    // Whole seconds and their fraction apart: t * 1e9 would round to 256 ns at today's epoch.
    const double whole = std::floor(s.t);
    const std::int64_t ns = static_cast<std::int64_t>(whole) * 1'000'000'000 + std::llround((s.t - whole) * 1e9);
    out << drivers::tum_line(ns, {p.x(), p.y(), p.z()}, {q.x(), q.y(), q.z(), q.w()});
  }
  if (!out) throw std::runtime_error(path.string() + ": write failed");
}

void write_kitti(const std::filesystem::path& path, const Trajectory& t) {
  std::ofstream out(path);
  out << std::setprecision(9);
  for (const auto& s : t) {
    const auto& m = s.pose.matrix();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) out << m(r, c) << ((r == 2 && c == 3) ? '\n' : ' ');
    }
  }
  if (!out) throw std::runtime_error(path.string() + ": write failed");
}

Eigen::Isometry3d read_kitti_calib(const std::filesystem::path& path, const std::string& sequence) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path.string() + ": cannot be read");
  std::string line;
  while (std::getline(in, line)) {
    std::string values;
    if (!sequence.empty()) {
      if (line.rfind(sequence + " ", 0) != 0) continue;
      values = line.substr(sequence.size() + 1);
    } else {
      if (line.rfind("Tr:", 0) != 0 && line.rfind("Tr_velo_to_cam:", 0) != 0) continue;
      values = line.substr(line.find(':') + 1);
    }
    std::istringstream ss(values);
    std::vector<double> v;
    double x = 0;
    while (ss >> x) v.push_back(x);
    if (v.size() != 12) throw std::runtime_error(path.string() + ": the Tr line needs 12 numbers");
    Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
    Eigen::Matrix3d r;
    r << v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10];
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
    t.linear() = svd.matrixU() * svd.matrixV().transpose();
    t.translation() = Eigen::Vector3d(v[3], v[7], v[11]);
    return t;
  }
  throw std::runtime_error(path.string() + (sequence.empty() ? ": no \"Tr:\" line" : ": no line for sequence " + sequence));
}

Trajectory camera_to_velodyne(const Trajectory& cam, const Eigen::Isometry3d& tr) {
  Trajectory out = cam;
  const Eigen::Isometry3d inv = tr.inverse();
  for (auto& s : out) s.pose = inv * s.pose * tr;
  return out;
}

std::optional<Eigen::Isometry3d> interpolate(const Trajectory& ref, double t, double max_gap) {
  if (ref.empty()) return std::nullopt;
  const auto it = std::lower_bound(ref.begin(), ref.end(), t, [](const Stamped& s, double x) { return s.t < x; });
  if (it != ref.end() && std::abs(it->t - t) < 1e-9) return it->pose;
  if (it == ref.begin() || it == ref.end()) return std::nullopt;
  const Stamped& b = *it;
  const Stamped& a = *std::prev(it);
  if (b.t - a.t > max_gap) return std::nullopt;
  const double f = (t - a.t) / (b.t - a.t);
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = Eigen::Quaterniond(a.pose.linear()).slerp(f, Eigen::Quaterniond(b.pose.linear())).toRotationMatrix();
  out.translation() = a.pose.translation() + f * (b.pose.translation() - a.pose.translation());
  return out;
}

Matched associate(const Trajectory& est, const Trajectory& ref, bool by_index) {
  Matched m;
  if (by_index) {
    const std::size_t n = std::min(est.size(), ref.size());
    m.est.assign(est.begin(), est.begin() + static_cast<std::ptrdiff_t>(n));
    m.ref.assign(ref.begin(), ref.begin() + static_cast<std::ptrdiff_t>(n));
    return m;
  }
  for (const auto& e : est) {
    if (auto r = interpolate(ref, e.t)) {
      m.est.push_back(e);
      m.ref.push_back({e.t, *r});
    }
  }
  return m;
}

Eigen::Isometry3d align(const Matched& m) {
  const std::size_t n = m.est.size();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  if (n < 3) {
    if (n > 0) t = m.ref.front().pose * m.est.front().pose.inverse();
    return t;
  }
  Eigen::Vector3d me = Eigen::Vector3d::Zero(), mr = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    me += m.est[i].pose.translation();
    mr += m.ref[i].pose.translation();
  }
  me /= static_cast<double>(n);
  mr /= static_cast<double>(n);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) cov += (m.ref[i].pose.translation() - mr) * (m.est[i].pose.translation() - me).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) s(2, 2) = -1;
  const Eigen::Matrix3d r = svd.matrixU() * s * svd.matrixV().transpose();
  // A straight path leaves rotation about it free: fall back on the first poses' orientation.
  const Eigen::Vector3d sv = svd.singularValues();
  if (sv(1) < 1e-6 * std::max(1.0, sv(0))) {
    t = m.ref.front().pose * m.est.front().pose.inverse();
    t.translation() = mr - t.linear() * me;
    return t;
  }
  t.linear() = r;
  t.translation() = mr - r * me;
  return t;
}

Metrics evaluate(const Matched& m, bool aligned) {
  Metrics out;
  const std::size_t n = m.est.size();
  out.poses = n;
  if (n == 0) return out;
  const Eigen::Isometry3d a = aligned ? align(m) : Eigen::Isometry3d::Identity();
  double sq = 0, sum = 0, mx = 0, sq_h = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = (a * m.est[i].pose).translation() - m.ref[i].pose.translation();
    const double e = d.norm();
    sq += e * e;
    sq_h += d.head<2>().squaredNorm();
    sum += e;
    mx = std::max(mx, e);
  }
  out.ate_rmse_m = std::sqrt(sq / static_cast<double>(n));
  out.ate_horizontal_rmse_m = std::sqrt(sq_h / static_cast<double>(n));
  out.ate_mean_m = sum / static_cast<double>(n);
  out.ate_max_m = mx;
  std::vector<double> dist(n, 0.0);
  double rt = 0, rr = 0;
  for (std::size_t i = 1; i < n; ++i) {
    const Eigen::Isometry3d dr = m.ref[i - 1].pose.inverse() * m.ref[i].pose;
    const Eigen::Isometry3d de = m.est[i - 1].pose.inverse() * m.est[i].pose;
    const Eigen::Isometry3d e = dr.inverse() * de;
    dist[i] = dist[i - 1] + dr.translation().norm();
    rt += e.translation().norm();
    rr += Eigen::AngleAxisd(e.linear()).angle();
  }
  out.length_m = dist.back();
  if (out.length_m > 1e-6) {
    out.rpe_trans_pct = 100.0 * rt / out.length_m;
    out.rpe_rot_deg_per_m = rr * 180.0 / 3.14159265358979 / out.length_m;
  }
  // KITTI devkit (evaluate_odometry.cpp): from every 10th frame, the first frame a segment
  // length further along the path; errors of the relative motion per length.
  if (out.length_m >= 800.0) {
    out.kitti_lengths = {100, 200, 300, 400, 500, 600, 700, 800};
  } else {
    for (int k = 1; k <= 8; ++k) out.kitti_lengths.push_back(out.length_m * 0.1 * k);
  }
  double st = 0, sr = 0;
  for (std::size_t first = 0; first < n; first += 10) {
    for (const double len : out.kitti_lengths) {
      std::size_t last = first;
      while (last < n && dist[last] < dist[first] + len) ++last;
      if (last >= n || len <= 0) continue;
      const Eigen::Isometry3d dr = m.ref[first].pose.inverse() * m.ref[last].pose;
      const Eigen::Isometry3d de = m.est[first].pose.inverse() * m.est[last].pose;
      const Eigen::Isometry3d e = dr.inverse() * de;
      st += e.translation().norm() / len;
      sr += Eigen::AngleAxisd(e.linear()).angle() / len;
      ++out.kitti_segments;
    }
  }
  if (out.kitti_segments > 0) {
    out.kitti_trans_pct = 100.0 * st / static_cast<double>(out.kitti_segments);
    out.kitti_rot_deg_per_100m = 100.0 * sr * 180.0 / 3.14159265358979 / static_cast<double>(out.kitti_segments);
  }
  return out;
}

}  // namespace pceslam::eval
