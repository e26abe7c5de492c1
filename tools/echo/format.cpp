#include "format.hpp"

#include <cinttypes>
#include <cmath>
#include <cstdarg>
#include <cstdio>

namespace pceslam::echo {
namespace {

[[gnu::format(printf, 1, 2)]] std::string printf_string(const char* fmt, ...) {
  va_list args;
  va_start(args, fmt);
  va_list measure;
  va_copy(measure, args);
  const int n = std::vsnprintf(nullptr, 0, fmt, measure);
  va_end(measure);
  std::string out(n > 0 ? static_cast<std::size_t>(n) : 0, '\0');
  // size() + 1: vsnprintf's terminating '\0' lands on the string's own terminator.
  if (n > 0) std::vsnprintf(out.data(), out.size() + 1, fmt, args);
  va_end(args);
  return out;
}

}  // namespace

std::string pose_line(const transport::PoseSample& p) {
  return printf_string("sweep=%" PRIu64 " t=%s x=%.6f y=%.6f z=%.6f qx=%.9f qy=%.9f qz=%.9f qw=%.9f flags=%" PRIu32,
                       p.sweep, format_seconds(p.stamp_ns).c_str(), p.position[0], p.position[1], p.position[2],
                       p.orientation[0], p.orientation[1], p.orientation[2], p.orientation[3], p.flags);
}

std::string status_line(const transport::StatusSample& s) {
  std::string drops;
  for (const auto& d : s.drops) {
    if (!drops.empty()) drops += ',';
    drops.append(d.reason).append(1, ':').append(std::to_string(d.count));
  }
  return printf_string(
             "t=%s state=%s uptime_s=%.1f sweeps=%" PRIu64 " sweeps_per_s=%.2f latency_p50_ms=%.2f latency_p99_ms=%.2f "
             "rpm=%.1f sensor=%s return_mode=%s gps=%s satellites=%" PRIu32 " map=%s map_unsaved=%" PRIu64 " shm=%d drops=%s",
             format_seconds(s.stamp_ns).c_str(), s.state.c_str(), s.uptime_s, s.sweeps, s.sweeps_per_s, s.latency_p50_ms,
             s.latency_p99_ms, s.rpm, s.sensor_model.c_str(), s.return_mode.c_str(), s.gps_state.c_str(), s.satellites,
             s.map_state.empty() ? "-" : s.map_state.c_str(), s.map_unsaved_tiles, s.shared_memory ? 1 : 0, drops.empty() ? "-" : drops.c_str());
}

std::string tum_line(const transport::PoseSample& p) {
  return printf_string("%s %.9f %.9f %.9f %.9f %.9f %.9f %.9f", format_seconds(p.stamp_ns).c_str(), p.position[0],
                       p.position[1], p.position[2], p.orientation[0], p.orientation[1], p.orientation[2],
                       p.orientation[3]);
}

std::string map_tile_line(const transport::MapTileSample& t) {
  return printf_string("tile=%" PRId32 ",%" PRId32 " version=%" PRIu64 " points=%zu bytes=%zu t=%s", t.x, t.y,
                       t.version, t.intensity.size(), transport::serialized_size_bytes(t),
                       format_seconds(t.stamp_ns).c_str());
}

std::string fix_line(const transport::FixSample& f) {
  return printf_string("t=%s lat=%.9f lon=%.9f alt=%.3f status=%d service=%u sigma_e=%.3f sigma_n=%.3f sigma_u=%.3f covariance_type=%u",
                       format_seconds(f.stamp_ns).c_str(), f.latitude_deg, f.longitude_deg, f.altitude_m, static_cast<int>(f.status),
                       static_cast<unsigned>(f.service), std::sqrt(f.covariance[0]), std::sqrt(f.covariance[4]), std::sqrt(f.covariance[8]),
                       static_cast<unsigned>(f.covariance_type));
}

std::string transform_line(const transport::TransformSample& t) {
  return printf_string("t=%s frame=%s child=%s x=%.6f y=%.6f z=%.6f qx=%.9f qy=%.9f qz=%.9f qw=%.9f", format_seconds(t.stamp_ns).c_str(),
                       t.frame_id.c_str(), t.child_frame_id.c_str(), t.translation[0], t.translation[1], t.translation[2], t.rotation[0],
                       t.rotation[1], t.rotation[2], t.rotation[3]);
}

std::string map_cloud_line(const transport::MapCloudSample& c) {
  return printf_string("t=%s frame=%s points=%zu", format_seconds(c.stamp_ns).c_str(), c.frame_id.c_str(), c.points.size());
}

}  // namespace pceslam::echo
