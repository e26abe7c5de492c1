#pragma once
// pceslamd's state and threads, shared by daemon.cpp (the wiring and run()) and
// pipeline_thread.cpp (the pipeline thread). Private to the daemon part.
#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "pceslam/daemon/daemon.hpp"
#include "pceslam/daemon/georeference.hpp"
#include "pceslam/daemon/map_service.hpp"
#include "pceslam/daemon/publishing.hpp"
#include "pceslam/daemon/silence_watch.hpp"
#include "pceslam/daemon/start_pose.hpp"
#include "pceslam/daemon/status_window.hpp"
#include "pceslam/drivers/sensor_driver.hpp"
#include "pceslam/drivers/udp_source.hpp"
#include "pceslam/pipeline/backend.hpp"
#include "pceslam/pipeline/odometry.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::daemon {

// The short names of both halves of Impl (this header is theirs alone).
using Clock = std::chrono::steady_clock;
namespace drv = pceslam::drivers;
namespace tr = pceslam::transport;
using drivers::realtime_ns;

struct Daemon::Impl {
  DaemonConfig cfg;
  Log& log;
  Notifier& notifier;
  FaultInjection faults = FaultInjection::from_environment();

  std::unique_ptr<drivers::SensorDriver> driver;
  std::unique_ptr<transport::Publisher> publisher;
  std::unique_ptr<transport::MapPublisher> map_publisher;  // null when neither tiles nor the cloud are published
  PoseQueues out;
  /// The GPS fusion and loop closure, on a thread of its own: the poses published are the
  /// odometry's, map -> odom on rt/tf its correction, the fused position on rt/pceslam/fix.
  std::unique_ptr<pipeline::Backend> backend;
  pipeline::Pose T_sensor_vehicle = pipeline::Pose::Identity();
  bool placed_said = false;
  std::unique_ptr<MapService> map;               // before odometry: its backend
  std::unique_ptr<pipeline::Odometry> odometry;  // owned by the pipeline thread until it ends
  std::unique_ptr<MapGeoreference> georeference;  // pipeline thread: a new map placed on the Earth while mapping
  StartFixes start_fixes{cfg.map.gps_wait_s};    // pipeline thread, until the odometry starts
  /// The end stamp of each sweep this run numbered, from the map's MapInfo::sweeps on
  /// (SweepResult::map_sweep): the back end's correction of each is looked up by it when the map
  /// is moved to its estimate at the stop (correct_map()). Pipeline thread, then run().
  std::vector<std::int64_t> sweep_stamps;
  std::vector<Eigen::Vector3f> sweep_positions;  ///< the odometry's sensor position of each of them
  std::uint32_t first_sweep = 0;
  /// sweep_stamps, sweep_positions and first_sweep while the map's writer reads them (keep_corrections()).
  std::mutex stamps_mutex;

  std::atomic<bool> stop{false};
  std::atomic<bool> signalled{false};  // SIGTERM or SIGINT (else the capture ended)
  std::atomic<bool> pipeline_done{false};
  std::atomic<bool> roudi_gone{false};  // shared memory was in use and its RouDi died
  std::atomic<bool> track_lost{false};  ///< the last sweep's track was lost
  std::atomic<double> silent_s{0.0};    ///< seconds without a data packet, once a silence (else 0)
  std::string source_name;              ///< where the data comes from, for the log
  std::atomic<std::uint64_t> lost_sweeps{0};
  std::atomic<std::uint64_t> behind_sweeps{0};  // live: dropped for newer ones while the pipeline was behind
  std::atomic<bool> map_flushed{false};         // the last tiles are handed over: publish them and end
  std::atomic<std::uint64_t> sweeps{0};
  std::atomic<std::uint64_t> published{0};
  std::atomic<std::uint64_t> publish_errors{0};
  std::atomic<std::uint64_t> waiting_for_gps{0};  // sweeps dropped before the first fix (map.initial_pose gps)

  // Shared between the pipeline thread (writes) and the others (read): under `mutex`.
  std::mutex mutex;
  StatusWindow recent;  // the last seconds' sweeps: latency and rate
  std::optional<drivers::GpsFix> last_fix;
  std::int64_t last_fix_wall_ns = 0;
  std::string last_error;

  const std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();

  Impl(DaemonConfig c, Log& l, Notifier& n) : cfg(std::move(c)), log(l), notifier(n) {}
  /// The map's writer may still save (its destructor does) after the members its source reads.
  ~Impl() {
    if (map) {
      map->keep_corrections_from({});
      map->keep_keyframes_from({});
    }
  }

  /// Whether the first sweep must wait for a GPS fix (map.initial_pose gps in a placed map).
  [[nodiscard]] bool start_from_gps() const { return cfg.map.initial_pose == InitialPose::gps && map->had_map() && map->origin().has_value(); }

  /// The odometry for the sensor's ring count; in a stored map it starts at the configured pose,
  /// or with `fix` at the fix's place in the map (GPS placed the map on the Earth).
  void make_odometry(std::size_t rings, const std::optional<drivers::GpsFix>& fix, std::int64_t sweep_end_ns);
  /// The frames for sweep `r` on rt/tf, as ROS REP 105: map -> odom (the back end's latest
  /// correction; without the back end, the identity) and odom -> vehicle (the odometry's), so that
  /// map -> vehicle is the fused pose; and the vehicle's fused position on rt/pceslam/fix once
  /// the back end has placed the map on the Earth.
  void publish_frames(const pipeline::SweepResult& r, const pipeline::Correction& c);
  void take_fixes();
  /// One sweep through the odometry: the pose out as soon as it is known, then the back end, the
  /// map's placement, the log and the status's counters.
  void process(const drivers::Sweep& s, bool behind, std::size_t& loops_seen);
  void pipeline_thread();
  /// After a clean stop, with every tile saved: a map this run began (map.correct_at_stop) is
  /// moved sweep by sweep to the back end's estimate, so that the map on disk has its loops
  /// closed (and, with GPS, lies where the fused poses do). Logged; a failure leaves the map as
  /// the odometry built it.
  void correct_map();
  /// At start, in a map a run that did not stop left with its back end's estimate pending: the
  /// map moved to it first (MapService::apply_pending), logged.
  void apply_pending_correction();
  /// From a run that began the map on (map.keep_corrections_s): what the map's writer keeps of the
  /// back end's estimate at each save (MapService::keep_corrections_from).
  void keep_corrections();
  /// With loop closure and a map on disk: the keyframes the back end keeps for loops stored with
  /// the map (MapService::keep_keyframes_from), for a later run continuing it.
  void keep_keyframes();
  std::size_t stored_keyframes = 0;  ///< stored with the map this run continues, given to the back end
  /// Where the back end puts the map frame on the Earth, as the map's origin: its placement, with
  /// what only the map's origin knows (the fit's residual and the course's offset). None without one.
  [[nodiscard]] std::optional<pipeline::GeoFrame> corrected_origin(const std::optional<pipeline::Placement>& placement) const;
  /// Whether correct_map() will move the map: the back end then works off what is queued and
  /// solves the whole graph once more at the end (Backend::finish), not only stop().
  [[nodiscard]] bool corrects_map_at_stop() const;
  /// Once a second while shared memory is in use: a RouDi that died is said once. The poses go
  /// on over the network (Cyclone falls back by itself); iceoryx 2.0 cannot register with a new
  /// RouDi in a running process, so shared memory comes back only with a restart.
  void watch_roudi();
  /// Each pass of the main loop: a sensor that stops sending is said once, and again when it
  /// sends again; meanwhile the status says no_data.
  void watch_silence(SilenceWatch& watch, std::chrono::steady_clock::time_point now);
  [[nodiscard]] transport::StatusSample status_sample();
  [[nodiscard]] std::string summary();
  /// The source (a port in use or an unreadable capture is the common start failure), DDS and
  /// the map; std::runtime_error saying which could not be opened and why.
  void open();
};

}  // namespace pceslam::daemon
