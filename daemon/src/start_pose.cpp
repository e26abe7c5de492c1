#include "pceslam/daemon/start_pose.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

namespace pceslam::daemon {

bool moving(const drivers::GpsFix& f) { return f.speed_mps && f.course_deg && *f.speed_mps >= 3.0 && std::isfinite(*f.course_deg); }

StartPose start_pose(const MapConfig& map, const std::optional<pipeline::GeoFrame>& origin, const std::optional<drivers::GpsFix>& fix,
                     std::int64_t sweep_end_ns) {
  StartPose out;
  double x = map.initial_x_m, y = map.initial_y_m, yaw_deg = map.initial_yaw_deg;
  if (map.initial_search_radius_m > 0 || map.initial_search_yaw_deg > 0) {
    out.search = pipeline::PoseSearch{};
    out.search->radius_m = map.initial_search_radius_m;
    out.search->yaw_range_deg = map.initial_search_yaw_deg;
  }
  if (fix && origin) {
    Eigen::Vector3d at = pipeline::to_map(*origin, {fix->latitude_deg, fix->longitude_deg, fix->altitude_m.value_or(origin->alt_m)});
    out.search = pipeline::PoseSearch{};
    // 3 sigma of two errors of about gps_sigma_m each: the fix's, and the map's placement
    // (fixes of an earlier drive); the height from the ground.
    out.search->radius_m = std::min(15.0, 3.0 * std::sqrt(2.0) * map.gps_sigma_m);
    out.search->height_from_ground = true;
    out.search->yaw_range_deg = 180.0;
    out.from = "the GPS fix";
    if (moving(*fix)) {
      // Carried along the course to the sweep's time; the course gives the heading once the
      // map knows how the sensor sits against it (learnt while mapping).
      const double course_map = (90.0 - *fix->course_deg - origin->heading_deg) * M_PI / 180.0;
      const double ahead_s = std::clamp(static_cast<double>(sweep_end_ns - fix->utc_ns.value_or(fix->stamp_ns)) * 1e-9, 0.0, 2.0);
      at += *fix->speed_mps * ahead_s * Eigen::Vector3d(std::cos(course_map), std::sin(course_map), 0.0);
      if (origin->course_to_sensor_yaw_deg) {
        yaw_deg = std::remainder(course_map * 180.0 / M_PI + *origin->course_to_sensor_yaw_deg, 360.0);
        out.search->yaw_range_deg = 30.0;
        out.from = "the GPS fix and course";
      }
    }
    x = at.x();
    y = at.y();
  }
  out.yaw_deg = yaw_deg;
  out.pose.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  out.pose.translation() = Eigen::Vector3d(x, y, map.initial_z_m);
  return out;
}

void StartFixes::add(const drivers::GpsFix& fix) {
  fixes_.push_back(fix);
  while (fixes_.size() > 1 && fixes_.back().stamp_ns - fixes_.front().stamp_ns > 10'000'000'000) fixes_.pop_front();
}

bool StartFixes::ready(const drivers::Sweep& s, std::optional<drivers::GpsFix>& fix) {
  std::optional<drivers::GpsFix> f;
  for (const auto& c : fixes_) {
    if (c.stamp_ns <= s.end_ns && s.end_ns - c.stamp_ns <= 2'000'000'000) f = c;
  }
  if (first_sweep_ns_ == 0) first_sweep_ns_ = s.start_ns;
  const bool waited = static_cast<double>(s.end_ns - first_sweep_ns_) * 1e-9 >= wait_s_;
  if (f && (moving(*f) || waited)) fix = f;
  return fix.has_value() || waited;
}

}  // namespace pceslam::daemon
