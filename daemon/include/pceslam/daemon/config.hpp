#pragma once
/// pceslamd's configuration: one YAML file grouped by module, checked against a schema.
///
/// Every key has a type, a default, a range or a set of choices, and a description (the table in
/// config.cpp; `pceslamd --print-config` prints it). A file or a `--set` that names an unknown
/// key, gives a wrong type or an out-of-range value is rejected with a ConfigError naming the
/// file, the line and the reason. Deployment scripts rely on these keys, which never change:
/// source.type, source.udp.bind, source.udp.data_port, source.udp.position_port,
/// source.pcap.path, source.pcap.rate, dds.domain_id, map.directory, map.mode.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "pceslam/drivers/sensor_model.hpp"
#include "pceslam/drivers/sweep_assembler.hpp"
#include "pceslam/pipeline/config.hpp"
#include "pceslam/settings/table.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::daemon {

/// Where a bad value came from: "FILE:LINE:COLUMN: key: reason" or "--set key=value: reason".
using ConfigError = settings::ConfigError;

/// Where the data comes from.
enum class SourceType : std::uint8_t {
  udp,   ///< live from the sensor
  pcap,  ///< a capture replayed
};
/// What pceslamd does with a stored map.
enum class MapMode : std::uint8_t {
  map,       ///< load it and extend it
  localize,  ///< localise in it, never change it
};
/// Where the vehicle starts in a stored map.
enum class InitialPose : std::uint8_t {
  config,  ///< at map.initial_*
  gps,     ///< at a GPS fix, in a map that GPS placed on the Earth
};
[[nodiscard]] const char* to_string(SourceType t);

/// Scheduling of one real-time thread: -1 / 0 leave it as the kernel has it.
struct ThreadConfig {
  int cpu = -1;       ///< pin to this CPU (0-based); -1: any
  int priority = 0;   ///< SCHED_FIFO priority 1..99; 0: the normal scheduler
};

struct SourceConfig {
  SourceType type = SourceType::udp;
  /// Seconds without a data packet before the sensor is said to be silent (a warning, the status
  /// state no_data); a VLP-16 sends 754 a second, so one second is ten sweeps.
  double silence_warn_s = 1.0;
  struct Udp {
    std::string bind = "0.0.0.0";
    std::uint16_t data_port = 2368;
    std::uint16_t position_port = 8308;
    int receive_buffer_bytes = 16 << 20;
    /// Sweeps that may wait for the pipeline. When it falls further behind (a slow sweep, the
    /// CPU taken by another program, more data than it can do) the older ones are dropped,
    /// counted as "sweep_behind", and it goes on with the newest: the poses stay fresh instead
    /// of coming late in a burst, and the odometry bridges the dropped sweeps as a gap.
    /// 16 (the sweep queue's size) never drops: after a slow sweep the queued ones come out late
    /// in a burst (at 30x the rate, ATE 48 m over the drive against 0.06-5.5 m with 1). Once a
    /// gap started a pose search, shedding fed itself (the search dropped sweeps, a new gap, a new
    /// search); since ICP runs from the prediction across a gap first, it does not (BENCHMARK.md
    /// "Overload").
    std::size_t max_waiting_sweeps = 1;
  } udp;
  struct Pcap {
    std::filesystem::path path;
    double rate = 1.0;  ///< 1 = as recorded, N = N times faster, 0 = as fast as possible
    bool loop = false;
  } pcap;
  ThreadConfig grabber;  ///< the thread that reads the socket or the file
};

struct MapConfig {
  /// The tiled map's directory; empty: systemd's $STATE_DIRECTORY/map when set, else RAM only.
  std::filesystem::path directory;
  MapMode mode = MapMode::map;
  double save_period_s = 10.0;            ///< changed tiles are written this often
  /// When a run that began the map stops cleanly, the stored map is moved sweep by sweep to the
  /// back end's estimate (loops closed, GPS fused): the map that localisation then uses.
  bool correct_at_stop = true;
  /// Meanwhile the back end's estimate is kept with the map at the first save after each loop
  /// closure and at most this often otherwise (s; 0: never): a run killed before its stop has
  /// its map moved to it at the next start.
  double keep_corrections_s = 30.0;
  /// ... and only when it moves some sweep this much from the one kept before (m).
  double keep_corrections_m = 0.05;
  bool publish_tiles = true;              ///< pceslam/map_tile
  double publish_period_s = 2.0;          ///< changed tiles are published at most this often
  double cloud_period_s = 0.0;            ///< rt/pceslam/map (PointCloud2 of the tiles in RAM) this often; 0: off
  /// Where the vehicle starts in a stored map (map frame: x, y, z in m, yaw in degrees).
  double initial_x_m = 0.0, initial_y_m = 0.0, initial_z_m = 0.0, initial_yaw_deg = 0.0;
  double initial_search_radius_m = 0.0;  ///< > 0: the first sweep searches this far around the initial position
  double initial_search_yaw_deg = 0.0;   ///< > 0: ... and this far either way around the initial heading (180: all)
  /// config: the initial_* keys; gps: from the first GPS fix in a map that GPS placed on the Earth
  InitialPose initial_pose = InitialPose::config;
  double gps_wait_s = 30.0;               ///< initial_pose gps: how long to wait for a fix while moving (then any fix, else the config pose)
  double gps_sigma_m = 1.5;               ///< horizontal error of a fix per axis (1 sigma): the search covers 3 sigma of two such errors
  std::filesystem::path save_pcd;         ///< written at shutdown (empty: not saved)
  std::filesystem::path trajectory_tum;   ///< every pose appended as it is published (empty: none)
};

struct GpsConfig {
  double max_fix_age_s = 2.0;  ///< a fix older than this makes the GPS state "stale"
  /// While mapping a map not yet placed: fit the fixes to the trajectory and store the result.
  bool georeference = true;
};

/// DDS: the transport's own settings (domain, partition, interface, peers, shared memory, the
/// Cyclone XML; its frame_id is the odometry's frame, child_frame_id the vehicle's), and the
/// frames the daemon adds, as in ROS REP 105: map -> odom (the back end's correction) ->
/// base_link (the odometry's vehicle pose) -> velodyne (the sensor's mount).
/// Mind the names: the inherited frame_id is the odometry's frame (key dds.odom_frame_id), and
/// map_frame_id is key dds.frame_id, the names deployment files already use.
struct DdsSettings : transport::DdsConfig {
  std::string map_frame_id = "map";         ///< the fused, GPS-corrected frame: rt/tf's root
  std::string sensor_frame_id = "velodyne"; ///< the sensor, on the vehicle by pipeline.sensor.mount_* (rt/tf_static)
};

struct LoggingConfig {
  std::string level = "info";  ///< trace, debug, info, warn, error
  std::filesystem::path file;  ///< rotating log file (empty: stderr only)
  std::size_t file_max_bytes = 10 << 20;
  std::size_t file_count = 3;
  double status_interval_s = 10.0;
};

struct DaemonConfig {
  SourceConfig source;
  drivers::AssemblerConfig sensor;  ///< the sensor's keys: the assembler's and its decoder's own config
  pipeline::PipelineConfig pipeline;
  ThreadConfig pipeline_thread;  ///< pipeline.cpu, pipeline.priority
  MapConfig map;
  GpsConfig gps;
  DdsSettings dds;
  LoggingConfig logging;
};

/// One key of the schema.
using KeyInfo = settings::KeyInfo;
[[nodiscard]] const std::vector<KeyInfo>& schema();

/// The defaults, then `file` (if not empty), then each "KEY=VALUE" of `overrides`, then the
/// checks that involve several keys (a pcap source needs a path, ...). Throws ConfigError.
[[nodiscard]] DaemonConfig load_config(const std::filesystem::path& file, const std::vector<std::string>& overrides);
/// Sets one key from text, as --set does. Throws ConfigError (prefixed with `where`).
void set_key(DaemonConfig& config, const std::string& key, const std::string& value, const std::string& where);
/// The value of one key as YAML text.
[[nodiscard]] std::string get_key(const DaemonConfig& config, const std::string& key);
/// The whole effective configuration as YAML, each key with its description.
[[nodiscard]] std::string to_yaml(const DaemonConfig& config);
/// Every key as a JSON Schema of the YAML file (pceslamd --print-schema).
[[nodiscard]] std::string json_schema();

}  // namespace pceslam::daemon
