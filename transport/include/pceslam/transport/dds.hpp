#pragma once
// pceslam's DDS interface: poses (fixed-size, shared memory where possible), ROS 2 odometry, a
// status topic and the map (keyed tiles and a ROS 2 point cloud), on Cyclone DDS. No DDS header
// leaks from here; the C API stays in transport/src.
#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace pceslam::transport {

/// Where and how to talk DDS. Owned by the transport layer; the daemon fills it from its YAML.
struct DdsConfig {
  std::uint32_t domain_id = 0;      ///< DDS domain (0..230: the RTPS port mapping's range)
  std::string partition;            ///< empty: the default partition (the only one ROS 2 nodes see)
  std::string network_interface;    ///< interface name or address to pin (e.g. "lo"); empty: Cyclone's choice
  std::vector<std::string> peers;   ///< unicast peers (addresses); empty: multicast discovery
  /// iceoryx through RouDi on this host; not used (see warning()) when RouDi is not running or
  /// a partition is set (Cyclone 0.10.2's shared memory ignores partitions)
  bool shared_memory = false;
  std::string config_file;          ///< optional extra Cyclone XML file, applied after ours
  std::string frame_id = "odom";             ///< odometry header.frame_id
  std::string child_frame_id = "base_link";  ///< odometry child_frame_id; rt/pceslam/fix header.frame_id (the vehicle)
};

/// One pose, T_odom_vehicle (the odometry's pose of the vehicle), as published on pceslam/pose
/// and rt/pceslam/odometry.
struct PoseSample {
  std::int64_t stamp_ns = 0;                  ///< ns since the Unix epoch (UTC)
  std::uint64_t sweep = 0;                    ///< sweep index since start
  std::array<double, 3> position{};           ///< x y z, metres, the odometry's frame
  std::array<double, 4> orientation{0, 0, 0, 1};  ///< quaternion x y z w
  std::array<double, 36> covariance{};        ///< row-major 6x6, order x y z roll pitch yaw (as ROS), the odometry's axes
  std::array<double, 3> linear_velocity{};    ///< m/s, vehicle frame (the child frame, as ROS)
  std::array<double, 3> angular_velocity{};   ///< rad/s, vehicle frame
  std::uint32_t flags = 0;                    ///< pose_flags bits (not carried by odometry)
};

namespace pose_flags {
constexpr std::uint32_t converged = 1;   ///< registration converged
constexpr std::uint32_t degenerate = 2;  ///< the geometry constrains some direction poorly
constexpr std::uint32_t gps = 4;         ///< map -> odom (rt/tf) rests on GPS fixes the back end used lately
constexpr std::uint32_t lost = 8;        ///< track lost: the pose is the prediction (dead reckoning), not registered
constexpr std::uint32_t relocalised = 16;  ///< found again by a pose search: the pose may jump from the last one
/// Lost beyond the search's reach: the map continues from this dead-reckoned pose, so poses (and
/// the map) from here on are offset from the earlier ones by its error.
constexpr std::uint32_t restarted = 32;
/// Standing still: the registration shows no motion from where the sensor came to rest, so the
/// pose is that resting pose and the velocity zero (standstill.hpp).
constexpr std::uint32_t still = 64;
/// map -> odom (rt/tf) took a loop closure since the last pose: it moved by the closure's
/// correction, which the vehicle's pose in `map` shows as a step (the pose in `odom` does not).
constexpr std::uint32_t loop_closed = 128;
}  // namespace pose_flags

/// The vehicle's fused position on the Earth, as published on rt/pceslam/fix (ROS 2
/// sensor_msgs/NavSatFix), once GPS has placed the map.
struct FixSample {
  std::int64_t stamp_ns = 0;                ///< the pose's time, ns since the Unix epoch (UTC)
  double latitude_deg = 0, longitude_deg = 0;
  double altitude_m = 0;                    ///< above the WGS-84 ellipsoid
  std::array<double, 9> covariance{};       ///< row-major 3x3, m^2, east north up
  std::uint8_t covariance_type = 1;         ///< NavSatFix: 0 unknown, 1 approximated, 2 diagonal known, 3 known
  std::int8_t status = 0;                   ///< NavSatStatus: -1 no fix, 0 fix, 1 SBAS, 2 GBAS
  std::uint16_t service = 1;                ///< NavSatStatus service bits: 1 GPS
};

/// One transform, T_frame_child, as published on rt/tf and rt/tf_static (ROS 2
/// tf2_msgs/TFMessage, one TransformStamped per message).
struct TransformSample {
  std::int64_t stamp_ns = 0;                      ///< ns since the Unix epoch (UTC)
  std::string frame_id;                           ///< the parent frame (e.g. "map")
  std::string child_frame_id;                     ///< the child frame (e.g. "base_link")
  std::array<double, 3> translation{};            ///< the child's origin in the parent, metres
  std::array<double, 4> rotation{0, 0, 0, 1};     ///< quaternion x y z w
};

/// A drop counter: why samples or packets were dropped, and how many since start.
struct DropCount {
  std::string reason;       ///< e.g. "queue_full"
  std::uint64_t count = 0;  ///< since start
};

/// The daemon's health, published at 1 Hz on pceslam/status.
struct StatusSample {
  std::int64_t stamp_ns = 0;    ///< ns since the Unix epoch (UTC)
  double uptime_s = 0;          ///< seconds since start
  std::uint64_t sweeps = 0;     ///< total since start
  double sweeps_per_s = 0;      ///< over the last second
  double latency_p50_ms = 0;    ///< sweep end to pose published, median of the last 10 s
  double latency_p99_ms = 0;    ///< the same, 99th percentile
  std::vector<DropCount> drops; ///< every drop counter by reason
  std::string sensor_model;     ///< e.g. "vlp16"
  std::string return_mode;      ///< e.g. "strongest"
  double rpm = 0;               ///< measured rotation rate
  std::string gps_state;        ///< e.g. "locked", "none"
  std::uint32_t satellites = 0; ///< from GPGGA
  std::string state;            ///< e.g. "running"
  std::string map_state;        ///< "ram", "saving", "read_only" or "not_saving" (writes fail: a full disk)
  std::uint64_t map_unsaved_tiles = 0; ///< changed tiles not yet on disk
  bool shared_memory = false;   ///< poses also go through iceoryx shared memory (false: network only, or RouDi is gone)
};

/// One map tile as published on pceslam/map_tile: the points of grid cell (x, y), quantised.
/// Point i is at world x * tile_m + xyz[3i] * quantum_m, y * tile_m + xyz[3i+1] * quantum_m,
/// (z_base + xyz[3i+2]) * quantum_m (metres, map frame).
struct MapTileSample {
  std::int32_t x = 0;                  ///< grid column: the tile covers [x, x + 1) * tile_m east
  std::int32_t y = 0;                  ///< grid row: [y, y + 1) * tile_m north
  std::uint64_t version = 0;           ///< grows with every change of the tile (1: new)
  std::int64_t stamp_ns = 0;           ///< last change, ns since the Unix epoch (UTC)
  double tile_m = 0;                   ///< edge of the grid's square tiles, metres
  double quantum_m = 0.01;             ///< unit of xyz, metres
  std::int32_t z_base = 0;             ///< height of xyz's z = 0, in quanta
  std::vector<std::uint16_t> xyz;      ///< qx qy qz per point, quanta from the tile's south-west corner and z_base
  std::vector<std::uint8_t> intensity; ///< one per point (the sensor's reflectivity)
};

/// The serialised size of a tile on the wire (XCDR1 with its 4-byte encapsulation header, before
/// RTPS headers and fragmentation): what one tile costs the network.
std::size_t serialized_size_bytes(const MapTileSample& tile);

/// A point cloud as published on rt/pceslam/map (ROS 2 sensor_msgs/PointCloud2, fields x y z
/// intensity as float32).
struct MapCloudSample {
  std::int64_t stamp_ns = 0;                   ///< header.stamp, ns since the Unix epoch (UTC)
  std::string frame_id = "map";                ///< header.frame_id: the frame of the points
  std::vector<std::array<float, 3>> points;    ///< x y z, metres, frame_id
  std::vector<float> intensity;                ///< one per point
};

/// The Cyclone XML configuration built from cfg (for logging and tests). Domain id="any", the
/// wire domain as Discovery/ExternalDomainId, the pinned interface, unicast peers (multicast off),
/// SharedMemory/Enable. cfg.config_file is not part of it: it is applied after it.
std::string cyclone_xml(const DdsConfig& cfg);

/// True when an iceoryx RouDi daemon is reachable on this host (checked without blocking).
bool roudi_running();

/// Writes pceslam/pose, rt/pceslam/odometry, pceslam/status, rt/pceslam/fix, rt/tf and rt/tf_static. Non-copyable; the destructor
/// deletes the participant and its domain. Calls from one thread at a time (publish(status)
/// reuses a buffer).
class Publisher {
 public:
  /// Throws std::runtime_error naming what failed.
  explicit Publisher(const DdsConfig& cfg);
  ~Publisher();
  Publisher(const Publisher&) = delete;
  Publisher& operator=(const Publisher&) = delete;

  /// Writes pceslam/pose and rt/pceslam/odometry (the same data). Throws std::runtime_error.
  void publish(const PoseSample& pose);
  /// Writes pceslam/status. Throws std::runtime_error.
  void publish(const StatusSample& status);
  /// Writes rt/pceslam/fix. Throws std::runtime_error.
  void publish(const FixSample& fix);
  /// Writes the transform on rt/tf (`fixed` false: RELIABLE, VOLATILE, KEEP_LAST 100, as tf2's
  /// TransformBroadcaster) or rt/tf_static (`fixed` true: TRANSIENT_LOCAL, KEEP_LAST 1, as its
  /// StaticTransformBroadcaster: a late subscriber gets it). Throws std::runtime_error.
  void publish(const TransformSample& transform, bool fixed);
  /// True when pceslam/pose actually goes through shared memory.
  [[nodiscard]] bool shared_memory() const noexcept;
  /// Non-empty when something configured was not possible (e.g. shared memory without RouDi).
  [[nodiscard]] const std::string& warning() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Writes the map: pceslam/map_tile (one keyed instance per tile, RELIABLE, TRANSIENT_LOCAL, the
/// last version of each registered tile kept for late subscribers) and rt/pceslam/map
/// (ROS 2 sensor_msgs/PointCloud2, RELIABLE, VOLATILE: RViz's default); none of them exist until
/// one is constructed. Tiles and clouds are not fixed-size and can outgrow RouDi's chunks, so they
/// always go over the network (UDP; loopback on this host), never iceoryx: a MapPublisher is a
/// Cyclone domain of its own (its own threads and sockets) with shared memory off, whatever
/// cfg.shared_memory and cfg.config_file say, and a Publisher beside it keeps shared memory for
/// the poses. Non-copyable; calls from one thread at a time (publish(cloud) reuses a buffer).
class MapPublisher {
 public:
  /// Throws std::runtime_error naming what failed.
  explicit MapPublisher(const DdsConfig& cfg);
  ~MapPublisher();
  MapPublisher(const MapPublisher&) = delete;
  MapPublisher& operator=(const MapPublisher&) = delete;

  /// Writes the tile's new version on pceslam/map_tile. Throws std::invalid_argument when
  /// xyz.size() != 3 * intensity.size(), std::runtime_error when DDS fails.
  void publish(const MapTileSample& tile);
  /// Unregisters tile (x, y): the writer forgets its last sample once every reader has it
  /// (Cyclone drops an unregistered instance from a TRANSIENT_LOCAL writer's history), so the
  /// history holds only the registered tiles; readers keep what they have (the instance is not
  /// disposed: it becomes NOT_ALIVE_NO_WRITERS). A late subscriber gets unregistered tiles only
  /// when they are written again (see readers_matched). Throws std::runtime_error when DDS fails.
  void unregister(std::int32_t x, std::int32_t y);
  /// How many pceslam/map_tile readers have matched so far (a count that only grows): when it
  /// grows, a new subscriber has joined.
  [[nodiscard]] std::uint64_t readers_matched() const;
  /// Waits until every matched reader has acknowledged every tile written; false on timeout.
  bool wait_for_acks(std::chrono::milliseconds timeout);
  /// Writes rt/pceslam/map. Throws std::invalid_argument when intensity.size() != points.size()
  /// or the cloud is too big for a PointCloud2 (2^28 points: row_step has 32 bits),
  /// std::runtime_error when DDS fails.
  void publish(const MapCloudSample& cloud);
  /// Non-empty when something configured was not possible.
  [[nodiscard]] const std::string& warning() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// pose: pceslam/pose; odometry: rt/pceslam/odometry; status: pceslam/status;
/// map_tile: pceslam/map_tile; map_cloud: rt/pceslam/map.
enum class Topic { pose, odometry, status, map_tile, map_cloud, fix, tf, tf_static };

/// Reads one topic through a WaitSet in the caller's thread. Non-copyable. The map topics use a
/// domain with shared memory off, as MapPublisher does.
class Subscriber {
 public:
  /// Throws std::runtime_error naming what failed.
  Subscriber(const DdsConfig& cfg, Topic topic);
  ~Subscriber();
  Subscriber(const Subscriber&) = delete;
  Subscriber& operator=(const Subscriber&) = delete;

  /// Waits up to timeout for the next sample; false on timeout. Odometry is returned as a
  /// PoseSample (velocity from twist, stamp from header, sweep and flags 0).
  /// Throws std::logic_error when the topic is not pose or odometry.
  bool take(PoseSample& out, std::chrono::milliseconds timeout);
  /// The same for pceslam/status. Throws std::logic_error when the topic is not status.
  bool take(StatusSample& out, std::chrono::milliseconds timeout);
  /// The same for rt/pceslam/fix. Throws std::logic_error when the topic is not fix.
  bool take(FixSample& out, std::chrono::milliseconds timeout);
  /// The same for rt/tf or rt/tf_static: a TFMessage's first transform (a message without any
  /// is skipped). Throws std::logic_error when the topic is neither.
  bool take(TransformSample& out, std::chrono::milliseconds timeout);
  /// The same for pceslam/map_tile: the tiles' current versions first (TRANSIENT_LOCAL), then
  /// each new version; a tile updated faster than it is taken shows only its latest version.
  /// Throws std::logic_error when the topic is not map_tile, std::runtime_error (the sample is
  /// consumed) when xyz is not 3 values per intensity.
  bool take(MapTileSample& out, std::chrono::milliseconds timeout);
  /// The same for rt/pceslam/map, any PointCloud2 with float32 fields x, y, z and intensity
  /// (by name, at any offset, other fields ignored). Throws std::logic_error when the topic is
  /// not map_cloud, std::runtime_error naming the problem (the sample is consumed) when the cloud
  /// lacks one of those fields, has another type or count for one, is big-endian, or its sizes
  /// and data disagree.
  bool take(MapCloudSample& out, std::chrono::milliseconds timeout);
  /// True when the reader actually receives through shared memory.
  [[nodiscard]] bool shared_memory() const noexcept;
  /// Non-empty when something configured was not possible (e.g. shared memory without RouDi).
  [[nodiscard]] const std::string& warning() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pceslam::transport
