#pragma once
// The text pceslam-echo prints: one line per sample (poses, status, map tiles, map clouds), and
// TUM trajectory lines.
#include <cstdint>
#include <string>

#include "pceslam/drivers/tum.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::echo {

/// stamp_ns as seconds with 9 decimals, exact (no double rounding): "1700000000.123456789".
using drivers::format_seconds;
/// "sweep=12 t=1700000000.123456789 x=.. y=.. z=.. qx=.. qy=.. qz=.. qw=.. flags=5" (m, 6 decimals).
std::string pose_line(const transport::PoseSample& pose);
/// "t=.. state=running uptime_s=.. sweeps=.. sweeps_per_s=.. latency_p50_ms=.. latency_p99_ms=..
///  rpm=.. sensor=.. return_mode=.. gps=.. satellites=.. map=.. map_unsaved=.. shm=0|1 drops=reason:count,..".
std::string status_line(const transport::StatusSample& status);
/// TUM: "t x y z qx qy qz qw", t in seconds with 9 decimals.
std::string tum_line(const transport::PoseSample& pose);
/// "tile=3,-2 version=5 points=1234 bytes=8700 t=1700000000.123456789": the tile's key, version,
/// point count and serialised size on the wire (transport::serialized_size_bytes).
std::string map_tile_line(const transport::MapTileSample& tile);
/// "t=1700000000.123456789 frame=map points=1234".
std::string map_cloud_line(const transport::MapCloudSample& cloud);
/// One rt/pceslam/fix sample: time, latitude, longitude, height, status and the sigmas (m, east north up).
std::string fix_line(const transport::FixSample& fix);
/// One rt/tf or rt/tf_static transform: time, parent and child frames, translation, quaternion.
std::string transform_line(const transport::TransformSample& transform);

}  // namespace pceslam::echo
