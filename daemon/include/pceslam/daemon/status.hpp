#pragma once
/// pceslam/status and the status line (systemd's STATUS=, the log's "status:"): what the
/// daemon's threads count, put together once a second.
#include <cstdint>
#include <optional>
#include <string>

#include "pceslam/daemon/map_service.hpp"
#include "pceslam/daemon/status_window.hpp"
#include "pceslam/drivers/sensor_driver.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::daemon {

/// The counters and states the status is made of, read once.
struct StatusInputs {
  std::int64_t stamp_ns = 0;
  double uptime_s = 0.0;
  std::uint64_t sweeps = 0;
  StatusWindow::Summary recent;
  drivers::DriverStats driver;
  std::uint64_t pose_queue_full = 0;       ///< poses the publisher's queue dropped
  std::uint64_t dds_write_failed = 0;
  std::uint64_t waiting_for_gps = 0;       ///< sweeps dropped before the first fix (map.initial_pose gps)
  std::uint64_t sweep_not_registered = 0;  ///< sweeps the track was lost for: their points are not in the map
  std::uint64_t sweep_behind = 0;          ///< live: dropped for newer ones while the pipeline was behind
  std::string gps_state = "none";          ///< gps_state()
  std::uint32_t satellites = 0;
  bool stopping = false;       ///< SIGTERM or SIGINT
  bool finished = false;       ///< the pipeline ended (a capture's end)
  double silent_s = 0.0;       ///< seconds without a data packet, once a silence (else 0)
  bool track_lost = false;     ///< the last sweep's track was lost
  bool shared_memory = false;  ///< iceoryx in use and its RouDi alive
  /// The map's state: none for a map in RAM only.
  std::optional<MapService::Stats> map;
  bool map_read_only = false;
};

/// "none" before any fix, "stale" when the last is older than `max_age_s` (its satellites are
/// given either way), else "fix".
[[nodiscard]] std::string gps_state(const std::optional<drivers::GpsFix>& last, double age_s, double max_age_s, std::uint32_t* satellites);

/// The pceslam/status sample: every drop counter that is not zero, by reason; the state, the
/// first of stopping, finished, no_data, lost that holds, else running; the map's state ram,
/// read_only, saving or not_saving.
[[nodiscard]] transport::StatusSample status_sample(const StatusInputs& in);

/// The one-line summary of a status sample, and what the sample has no field for: a silence of
/// the source (`silent_s` > 0, from `source_name`), a RouDi that died, the map's counters.
[[nodiscard]] std::string status_line(const transport::StatusSample& st, double silent_s, const std::string& source_name, bool roudi_gone,
                                      const std::optional<MapService::Stats>& map);

}  // namespace pceslam::daemon
