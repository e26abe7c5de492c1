#include "pceslam/pipeline/geo.hpp"

#include <GeographicLib/LocalCartesian.hpp>

#include <cmath>
#include <numbers>

namespace pceslam::pipeline {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr std::int64_t kMaxPoseGap_ns = 1'000'000'000;
constexpr std::int64_t kKeepPoses_ns = 10'000'000'000;

double yaw_of(const Pose& T) { return std::atan2(T.linear()(1, 0), T.linear()(0, 0)); }

double wrap_deg(double a) { return std::remainder(a, 360.0); }

struct Fit2d {
  double theta = 0.0;                         ///< rotation map -> ENU
  Eigen::Vector2d t = Eigen::Vector2d::Zero();  ///< ENU of the map's origin
  double rms = 0.0;
};

/// Least-squares rotation and translation taking m to e (2-D Kabsch), over `use`.
Fit2d fit(const std::vector<Eigen::Vector2d>& m, const std::vector<Eigen::Vector2d>& e, const std::vector<bool>& use) {
  Eigen::Vector2d mc = Eigen::Vector2d::Zero(), ec = Eigen::Vector2d::Zero();
  double n = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (!use[i]) continue;
    mc += m[i];
    ec += e[i];
    n += 1;
  }
  mc /= n;
  ec /= n;
  double sxx = 0, sxy = 0;  // sum of dot and cross products of the centred pairs
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (!use[i]) continue;
    const Eigen::Vector2d a = m[i] - mc, b = e[i] - ec;
    sxx += a.dot(b);
    sxy += a.x() * b.y() - a.y() * b.x();
  }
  Fit2d f;
  f.theta = std::atan2(sxy, sxx);
  const Eigen::Matrix2d R = Eigen::Rotation2Dd(f.theta).toRotationMatrix();
  f.t = ec - R * mc;
  double ss = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (use[i]) ss += (R * m[i] + f.t - e[i]).squaredNorm();
  }
  f.rms = std::sqrt(ss / n);
  return f;
}

}  // namespace

Geodetic to_geodetic(const GeoFrame& frame, const Eigen::Vector3d& map_xyz) {
  const GeographicLib::LocalCartesian enu(frame.lat_deg, frame.lon_deg, frame.alt_m);
  const Eigen::Vector2d h = Eigen::Rotation2Dd(frame.heading_deg * kDeg) * map_xyz.head<2>();
  Geodetic g;
  enu.Reverse(h.x(), h.y(), map_xyz.z(), g.lat_deg, g.lon_deg, g.alt_m);
  return g;
}

Eigen::Vector3d to_map(const GeoFrame& frame, const Geodetic& g) {
  const GeographicLib::LocalCartesian enu(frame.lat_deg, frame.lon_deg, frame.alt_m);
  double x = 0, y = 0, z = 0;
  enu.Forward(g.lat_deg, g.lon_deg, g.alt_m, x, y, z);
  const Eigen::Vector2d m = Eigen::Rotation2Dd(-frame.heading_deg * kDeg) * Eigen::Vector2d(x, y);
  return {m.x(), m.y(), z};
}

void GeoFit::add_pose(std::int64_t stamp_ns, const Pose& T_map_sensor) {
  if (!poses_.empty() && stamp_ns <= poses_.back().first) return;  // out of order: ignored
  poses_.emplace_back(stamp_ns, T_map_sensor);
  match();
  while (poses_.size() > 2 && poses_.back().first - poses_.front().first > kKeepPoses_ns) poses_.pop_front();
}

void GeoFit::add_fix(std::int64_t time_ns, const Geodetic& fix, bool has_altitude, std::optional<double> speed_mps,
                     std::optional<double> course_deg) {
  if (!std::isfinite(fix.lat_deg) || !std::isfinite(fix.lon_deg) || std::abs(fix.lat_deg) > 90.0 || std::abs(fix.lon_deg) > 180.0) return;
  // A VLP-16's position packets repeat the last sentence until the next: one fix per time and
  // kind (GGA has the height, RMC the course).
  std::optional<std::int64_t>& last = last_fix_ns_[has_altitude ? 1 : 0];
  if (last == time_ns) return;
  last = time_ns;
  Pending p{time_ns, fix, has_altitude && std::isfinite(fix.alt_m), std::nullopt};
  // A course means something only when moving (RMC's is the direction of travel).
  if (speed_mps && course_deg && *speed_mps >= 3.0 && std::isfinite(*course_deg)) p.course_enu_deg = wrap_deg(90.0 - *course_deg);
  pending_.push_back(p);
  match();
}

void GeoFit::match() {
  while (!pending_.empty() && !poses_.empty()) {
    const Pending& f = pending_.front();
    if (f.time_ns > poses_.back().first) return;  // the pose after it has not come yet
    // The two poses around the fix's time.
    std::size_t k = 1;
    while (k < poses_.size() && poses_[k].first < f.time_ns) ++k;
    if (f.time_ns >= poses_.front().first && k < poses_.size() && poses_[k].first - poses_[k - 1].first <= kMaxPoseGap_ns) {
      const auto& [t0, T0] = poses_[k - 1];
      const auto& [t1, T1] = poses_[k];
      const double a = static_cast<double>(f.time_ns - t0) / static_cast<double>(t1 - t0);
      Pair pair;
      pair.fix = f.fix;
      pair.has_altitude = f.has_altitude;
      pair.map = (1.0 - a) * T0.translation() + a * T1.translation();
      if (f.course_enu_deg) {
        const double yaw = yaw_of(T0) + a * std::remainder(yaw_of(T1) - yaw_of(T0), 2.0 * std::numbers::pi);
        pair.sensor_yaw_minus_course_in_map = wrap_deg(yaw / kDeg - *f.course_enu_deg);
      }
      pairs_.push_back(pair);
      min_ = min_.cwiseMin(pair.map.head<2>());
      max_ = max_.cwiseMax(pair.map.head<2>());
      span_m_ = (max_ - min_).norm();
    }
    pending_.pop_front();
  }
}

std::optional<GeoFrame> GeoFit::solve(std::size_t min_pairs, double min_span_m, double min_outlier_m, double max_sigma_m) const {
  if (pairs_.size() < std::max<std::size_t>(min_pairs, 3) || span_m_ < min_span_m) return std::nullopt;
  const Geodetic& t0 = pairs_.front().fix;
  const GeographicLib::LocalCartesian tangent(t0.lat_deg, t0.lon_deg, pairs_.front().has_altitude ? t0.alt_m : 0.0);
  std::vector<Eigen::Vector2d> m, e;
  std::vector<double> up;
  for (const Pair& p : pairs_) {
    double x = 0, y = 0, z = 0;
    tangent.Forward(p.fix.lat_deg, p.fix.lon_deg, p.has_altitude ? p.fix.alt_m : 0.0, x, y, z);
    m.push_back(p.map.head<2>());
    e.emplace_back(x, y);
    up.push_back(z);
  }
  std::vector<bool> use(pairs_.size(), true);
  Fit2d f = fit(m, e, use);
  // Outliers (a multipath jump, a bad fix) out, once.
  const double limit = std::max(min_outlier_m, 3.0 * f.rms);
  const Eigen::Matrix2d R = Eigen::Rotation2Dd(f.theta).toRotationMatrix();
  std::size_t kept = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    use[i] = (R * m[i] + f.t - e[i]).norm() <= limit;
    if (use[i]) ++kept;
  }
  if (kept < 3) return std::nullopt;
  if (kept < m.size()) f = fit(m, e, use);
  if (f.rms > max_sigma_m) return std::nullopt;
  // Height: the mean of fix height minus map height over the fixes that have one.
  double dz = 0, nz = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (!use[i] || !pairs_[i].has_altitude) continue;
    dz += up[i] - pairs_[i].map.z();
    nz += 1;
  }
  GeoFrame out;
  tangent.Reverse(f.t.x(), f.t.y(), nz > 0 ? dz / nz : 0.0, out.lat_deg, out.lon_deg, out.alt_m);
  out.heading_deg = wrap_deg(f.theta / kDeg);
  out.sigma_m = f.rms;
  // The sensor's yaw against the course, both in ENU: a circular mean.
  double c = 0, s = 0;
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (!use[i] || !pairs_[i].sensor_yaw_minus_course_in_map) continue;
    c += std::cos(*pairs_[i].sensor_yaw_minus_course_in_map * kDeg);
    s += std::sin(*pairs_[i].sensor_yaw_minus_course_in_map * kDeg);
  }
  if (c != 0 || s != 0) out.course_to_sensor_yaw_deg = wrap_deg(std::atan2(s, c) / kDeg + out.heading_deg);
  return out;
}

}  // namespace pceslam::pipeline
