#pragma once
/// Where the odometry starts in a stored map (map.initial_pose): the configured pose, or with
/// `gps` the place of a GPS fix in a map that GPS placed on the Earth, with the search around it
/// that the fix's and the placement's errors call for.
#include <cstdint>
#include <deque>
#include <optional>
#include <string>

#include "pceslam/daemon/config.hpp"
#include "pceslam/drivers/sweep.hpp"
#include "pceslam/pipeline/geo.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/relocalise.hpp"

namespace pceslam::daemon {

struct StartPose {
  pipeline::Pose pose = pipeline::Pose::Identity();  ///< T_map_sensor
  double yaw_deg = 0.0;                              ///< its heading as given (for the log: 270 stays 270)
  std::optional<pipeline::PoseSearch> search;        ///< none: ICP from the pose alone
  std::string from = "the configured pose";          ///< for the log: "the GPS fix", "the GPS fix and course"
};

/// Fast enough (3 m/s) for RMC's course to be the direction of travel.
[[nodiscard]] bool moving(const drivers::GpsFix& fix);

/// The start in a stored map: map.initial_* and their search; with `fix` and the map's `origin`,
/// the fix's place in the map (carried along the course to `sweep_end_ns` when moving), searched
/// over 3 sigma of two map.gps_sigma_m errors (at most 15 m), the height from the ground, and
/// every heading, or 30 degrees around the course's once the map knows how the sensor sits
/// against it.
[[nodiscard]] StartPose start_pose(const MapConfig& map, const std::optional<pipeline::GeoFrame>& origin,
                                   const std::optional<drivers::GpsFix>& fix, std::int64_t sweep_end_ns);

/// The fixes of the last 10 s before the odometry starts, to start from the one of the first
/// sweep's time. A replay's reader runs ahead of the pipeline, so the last fix read may be
/// seconds newer than the sweep (and how much newer depends on the machine's load).
class StartFixes {
 public:
  /// `wait_s`: map.gps_wait_s.
  explicit StartFixes(double wait_s) : wait_s_(wait_s) {}
  void add(const drivers::GpsFix& fix);
  /// Whether sweep `s` may start the odometry, and `fix`, the fix to start from: the last one at
  /// the sweep's end in the sensor's time, within 2 s (fixes come at 1-10 Hz), as a live sensor
  /// would have given and the same on every replay. A fix while moving gives the heading too: it
  /// is waited for up to `wait_s` of sweeps (false meanwhile); then any fix is taken, else none.
  [[nodiscard]] bool ready(const drivers::Sweep& s, std::optional<drivers::GpsFix>& fix);
  void clear() { fixes_.clear(); }

 private:
  double wait_s_;
  std::deque<drivers::GpsFix> fixes_;
  std::int64_t first_sweep_ns_ = 0;  ///< the first sweep's start
};

}  // namespace pceslam::daemon
