#include "pceslam/daemon/daemon.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <mutex>
#include <optional>
#include <thread>

#include <Eigen/Dense>

#include "pceslam/drivers/pcap_source.hpp"
#include "pceslam/drivers/process.hpp"
#include "pceslam/drivers/sensor_driver.hpp"
#include "pceslam/drivers/tum.hpp"
#include "pceslam/drivers/udp_source.hpp"
#include "pceslam/daemon/map_service.hpp"
#include "pceslam/daemon/pose_message.hpp"
#include "pceslam/daemon/silence_watch.hpp"
#include "pceslam/daemon/status_window.hpp"
#include "pceslam/pipeline/backend.hpp"
#include "pceslam/pipeline/geo.hpp"
#include "pceslam/pipeline/odometry.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::daemon {

namespace {

using Clock = std::chrono::steady_clock;
namespace drv = pceslam::drivers;
namespace tr = pceslam::transport;

using drv::realtime_ns;

/// Names the calling thread, pins it and raises its priority as configured; a warning (logged)
/// when the kernel refuses, never a failure.
void setup_thread(const char* name, const ThreadConfig& t, spdlog::logger& log) {
  pthread_setname_np(pthread_self(), name);
  if (t.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<std::size_t>(t.cpu), &set);
    if (const int e = pthread_setaffinity_np(pthread_self(), sizeof(set), &set); e != 0) {
      log.warn("thread {}: cannot pin to CPU {} ({}); running on any CPU", name, t.cpu, std::strerror(e));
    }
  }
  if (t.priority > 0) {
    sched_param p{};
    p.sched_priority = t.priority;
    if (const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p); e != 0) {
      log.warn("thread {}: SCHED_FIFO priority {} not permitted ({}; needs CAP_SYS_NICE or RLIMIT_RTPRIO); normal scheduling",
               name, t.priority, std::strerror(e));
    }
  }
}

}  // namespace

FaultInjection FaultInjection::from_environment() {
  FaultInjection f;
  if (const char* v = std::getenv("PCESLAMD_FAULT_STALL_AFTER")) f.stall_after_sweeps = std::strtoull(v, nullptr, 10);
  if (const char* v = std::getenv("PCESLAMD_FAULT_SLOW_MS")) f.slow_ms = std::strtoull(v, nullptr, 10);
  return f;
}

/// The signals run() takes: SIGTERM and SIGINT stop, SIGHUP reopens the log file.
sigset_t daemon_signals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  return set;
}

void block_signals() {
  const sigset_t set = daemon_signals();
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

struct Daemon::Impl {
  DaemonConfig cfg;
  Log& log;
  Notifier& notifier;
  FaultInjection faults = FaultInjection::from_environment();

  std::unique_ptr<drv::SensorDriver> driver;
  std::unique_ptr<tr::Publisher> publisher;
  std::unique_ptr<tr::MapPublisher> map_publisher;  // null when neither tiles nor the cloud are published
  drv::SpscQueue<tr::PoseSample> poses{256, drv::OverflowPolicy::drop_newest};
  drv::SpscQueue<tr::FixSample> fixes_out{256, drv::OverflowPolicy::drop_newest};  ///< rt/pceslam/fix, beside the poses
  drv::SpscQueue<tr::TransformSample> tf_out{256, drv::OverflowPolicy::drop_newest};  ///< rt/tf: map -> odom -> the vehicle, per pose
  /// The GPS fusion (pipeline.gps.fusion), on a thread of its own: the poses published are the
  /// odometry's, the fused position goes out on rt/pceslam/fix once the fixes place the map.
  std::unique_ptr<pipeline::Backend> backend;
  pipeline::Pose T_sensor_vehicle = pipeline::Pose::Identity();
  bool placed_said = false;
  std::unique_ptr<MapService> map;               // before odometry: its backend
  std::unique_ptr<pipeline::Odometry> odometry;  // owned by the pipeline thread until it ends

  std::atomic<bool> stop{false};
  std::atomic<bool> signalled{false};  // SIGTERM or SIGINT (else the capture ended)
  std::atomic<bool> pipeline_done{false};
  std::atomic<bool> roudi_gone{false};  // shared memory was in use and its RouDi died
  std::atomic<bool> track_lost{false};              ///< the last sweep's track was lost
  std::atomic<double> silent_s{0.0};                ///< seconds without a data packet, once a silence (else 0)
  std::string source_name;                          ///< where the data comes from, for the log
  std::atomic<std::uint64_t> lost_sweeps{0};
  std::atomic<std::uint64_t> behind_sweeps{0};  // live: dropped for newer ones while the pipeline was behind
  std::atomic<bool> publisher_done{false};
  std::atomic<bool> map_flushed{false};  // the last tiles are handed over: publish them and end
  std::atomic<std::uint64_t> sweeps{0};
  std::atomic<std::uint64_t> published{0};
  std::atomic<std::uint64_t> publish_errors{0};
  std::atomic<std::uint64_t> waiting_for_gps{0};  // sweeps dropped before the first fix (map.initial_pose gps)
  // Owned by the pipeline thread: the fit that places a new map on the Earth while mapping.
  std::unique_ptr<pipeline::GeoFit> geo_fit;
  std::size_t geo_fitted_pairs = 0;  // in the fit stored last
  std::size_t geo_next_at = 20;      // pairs at which to solve next
  bool geo_disagrees = false;        // a fit was refused for its residual (warned once)

  // Shared between the pipeline thread (writes) and the others (read): under `mutex`.
  std::mutex mutex;
  StatusWindow recent;  // the last seconds' sweeps: latency and rate
  std::optional<drv::GpsFix> last_fix;
  std::int64_t last_fix_wall_ns = 0;
  std::int64_t first_sweep_ns = 0;  // pipeline thread: the first sweep's start (map.gps_wait_s)
  // Pipeline thread, until the odometry starts: the fixes of the last seconds, to start from the
  // one of the sweep's time. A replay's reader runs ahead of the pipeline, so the last fix read
  // may be seconds newer than the sweep (and how much newer depends on the machine's load).
  std::deque<drv::GpsFix> start_fixes;
  std::string last_error;

  const Clock::time_point started = Clock::now();

  Impl(DaemonConfig c, Log& l, Notifier& n) : cfg(std::move(c)), log(l), notifier(n) {}

  std::unique_ptr<drv::PacketSource> open_source() {
    if (cfg.source.type == "pcap") {
      drv::PcapConfig pc;
      pc.path = cfg.source.pcap.path.string();
      pc.ports = {cfg.source.udp.data_port, cfg.source.udp.position_port};
      pc.rate = cfg.source.pcap.rate;
      pc.loop = cfg.source.pcap.loop;
      source_name = "the capture " + pc.path;
      return std::make_unique<drv::PcapSource>(pc);
    }
    drv::UdpConfig uc;
    uc.bind_address = cfg.source.udp.bind;
    uc.ports = {cfg.source.udp.data_port, cfg.source.udp.position_port};
    uc.receive_buffer_bytes = cfg.source.udp.receive_buffer_bytes;
    auto udp = std::make_unique<drv::UdpSource>(uc);
    log.logger().info("listening on {} data port {} position port {} (receive buffer {} bytes)", uc.bind_address, udp->data_port(),
                      udp->position_port(), udp->receive_buffer_bytes());
    source_name = "UDP " + uc.bind_address + ":" + std::to_string(udp->data_port());
    return udp;
  }

  std::string gps_state(std::uint32_t* satellites) {
    std::lock_guard lock(mutex);
    if (!last_fix) return "none";
    if (satellites) *satellites = static_cast<std::uint32_t>(last_fix->satellites.value_or(0));
    const double age = static_cast<double>(realtime_ns() - last_fix_wall_ns) * 1e-9;
    return age > cfg.gps.max_fix_age_s ? "stale" : "fix";
  }

  /// Fast enough for RMC's course to be the direction of travel.
  static bool moving(const drv::GpsFix& f) { return f.speed_mps && f.course_deg && *f.speed_mps >= 3.0 && std::isfinite(*f.course_deg); }

  /// Whether the first sweep must wait for a GPS fix (map.initial_pose gps in a placed map).
  [[nodiscard]] bool start_from_gps() const { return cfg.map.initial_pose == "gps" && map->had_map() && map->origin().has_value(); }

  /// The odometry for the sensor's ring count; in a stored map it starts at the configured pose,
  /// or with `fix` at the fix's place in the map (GPS placed the map on the Earth).
  void make_odometry(std::size_t rings, const std::optional<drv::GpsFix>& fix, std::int64_t sweep_end_ns) {
    odometry = std::make_unique<pipeline::Odometry>(cfg.pipeline, rings, map.get());
    if (!map->had_map()) return;
    double x = cfg.map.initial_x_m, y = cfg.map.initial_y_m, z = cfg.map.initial_z_m, yaw_deg = cfg.map.initial_yaw_deg;
    std::optional<pipeline::PoseSearch> search;
    if (cfg.map.initial_search_radius_m > 0 || cfg.map.initial_search_yaw_deg > 0) {
      search = pipeline::PoseSearch{};
      search->radius_m = cfg.map.initial_search_radius_m;
      search->yaw_range_deg = cfg.map.initial_search_yaw_deg;
    }
    const auto origin = map->origin();
    std::string from = "the configured pose";
    if (fix && origin) {
      Eigen::Vector3d at = pipeline::to_map(*origin, {fix->latitude_deg, fix->longitude_deg, fix->altitude_m.value_or(origin->alt_m)});
      search = pipeline::PoseSearch{};
      // 3 sigma of two errors of about gps_sigma_m each: the fix's, and the map's placement
      // (fixes of an earlier drive); the height from the ground.
      search->radius_m = std::min(15.0, 3.0 * std::sqrt(2.0) * cfg.map.gps_sigma_m);
      search->height_from_ground = true;
      search->yaw_range_deg = 180.0;
      from = "the GPS fix";
      if (moving(*fix)) {
        // Carried along the course to the sweep's time; the course gives the heading once the
        // map knows how the sensor sits against it (learnt while mapping).
        const double course_map = (90.0 - *fix->course_deg - origin->heading_deg) * M_PI / 180.0;
        const double ahead_s = std::clamp(static_cast<double>(sweep_end_ns - fix->utc_ns.value_or(fix->stamp_ns)) * 1e-9, 0.0, 2.0);
        at += *fix->speed_mps * ahead_s * Eigen::Vector3d(std::cos(course_map), std::sin(course_map), 0.0);
        if (origin->course_to_sensor_yaw_deg) {
          yaw_deg = std::remainder(course_map * 180.0 / M_PI + *origin->course_to_sensor_yaw_deg, 360.0);
          search->yaw_range_deg = 30.0;
          from = "the GPS fix and course";
        }
      }
      x = at.x();
      y = at.y();
    } else if (start_from_gps()) {
      log.logger().warn("map: no GPS fix within map.gps_wait_s ({:.0f} s): starting from the configured pose", cfg.map.gps_wait_s);
    }
    pipeline::Pose start = pipeline::Pose::Identity();
    start.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    start.translation() = Eigen::Vector3d(x, y, z);
    odometry->start_at(start, search);
    log.logger().info("map: {} from {}, ({:.2f}, {:.2f}, {:.2f}) m, heading {:.1f} deg{}", cfg.map.mode == "localize" ? "localising" : "continuing",
                      from, x, y, z, yaw_deg,
                      search ? fmt::format(", searching {:.1f} m and {:.0f} deg around it", search->radius_m, search->yaw_range_deg) : "");
  }

  /// Whether sweep `s` may start the odometry; with map.initial_pose gps, `fix` is the fix to
  /// start from. A fix while moving gives the heading too: it is waited for up to map.gps_wait_s
  /// of sweeps (false meanwhile); then any fix is taken (all headings searched), else none.
  bool start_fix_for(const drv::Sweep& s, std::optional<drv::GpsFix>& fix) {
    if (!start_from_gps()) return true;
    // The last fix at the sweep's end in the sensor's time, within 2 s (fixes come at 1-10 Hz):
    // what a live sensor would have given, and the same on every replay (the assembler hands it
    // over before the sweep it precedes).
    std::optional<drv::GpsFix> f;
    for (const auto& c : start_fixes) {
      if (c.stamp_ns <= s.end_ns && s.end_ns - c.stamp_ns <= 2'000'000'000) f = c;
    }
    if (first_sweep_ns == 0) first_sweep_ns = s.start_ns;
    const bool waited = static_cast<double>(s.end_ns - first_sweep_ns) * 1e-9 >= cfg.map.gps_wait_s;
    if (f && (moving(*f) || waited)) fix = f;
    return fix.has_value() || waited;
  }

  /// A thread that pings the watchdog every 500 ms, for at most a minute, until it is destroyed:
  /// for work on the pipeline thread that is long but not a stall (the first sweep's search).
  std::optional<std::jthread> watchdog_pinger() {
    if (notifier.watchdog_interval().count() == 0) return std::nullopt;
    return std::jthread([this](std::stop_token st) {
      std::mutex m;
      std::condition_variable_any cv;
      std::unique_lock lock(m);
      const auto until = Clock::now() + std::chrono::minutes(1);
      while (!st.stop_requested() && Clock::now() < until) {
        notifier.watchdog();
        cv.wait_for(lock, st, std::chrono::milliseconds(500), [] { return false; });  // woken by the stop
      }
    });
  }

  /// While mapping a map not yet on the Earth: from 20 fixes paired with the trajectory, then
  /// every 30 more, and at the end (`last`), the fit is solved again and stored, until its
  /// baseline is 2 km (then the odometry's drift, not the fixes, would limit it).
  void place_map(bool last = false) {
    if (!geo_fit) return;
    if (last ? geo_fit->pairs() == geo_fitted_pairs : geo_fit->pairs() < geo_next_at) return;
    geo_next_at = geo_fit->pairs() + 30;
    auto g = geo_fit->solve(20, 50.0);
    // With the back end the map is placed by the graph's estimate of its keyframes, not by the
    // raw fixes: the lever arm, the fixes' slow bias and their heights are accounted for there.
    // The sensor's yaw against the GPS course (for a start from a fix) is the raw fixes' alone.
    const std::optional<pipeline::GeoFrame> graph = backend ? backend->map_georeference() : std::nullopt;
    if (graph) {
      const auto course = g ? g->course_to_sensor_yaw_deg : std::nullopt;
      g = graph;
      g->course_to_sensor_yaw_deg = course;
    }
    if (!g) {
      if (!geo_disagrees && geo_fit->pairs() >= 20 && geo_fit->span_m() >= 50.0) {
        geo_disagrees = true;  // said once; the next fits may agree
        log.logger().warn("map: not placed on the Earth yet: {} GPS fixes over {:.0f} m disagree with the trajectory by more than 10 m",
                          geo_fit->pairs(), geo_fit->span_m());
      }
      return;
    }
    const bool first = geo_fitted_pairs == 0;
    geo_fitted_pairs = geo_fit->pairs();
    if (!map->set_origin(*g, graph ? "pose_graph" : "fixes")) return;
    log.logger().log(first ? spdlog::level::info : spdlog::level::debug,
                     "map: placed on the Earth from {} GPS fixes over {:.0f} m{}: origin {:.7f}, {:.7f}, {:.2f} m, x axis {:.2f} deg from east, "
                     "residual {:.2f} m{}",
                     geo_fit->pairs(), geo_fit->span_m(), graph ? " (through the pose graph)" : "", g->lat_deg, g->lon_deg, g->alt_m, g->heading_deg, g->sigma_m,
                     g->course_to_sensor_yaw_deg ? fmt::format(", sensor {:.1f} deg from the course", *g->course_to_sensor_yaw_deg) : "");
    if (geo_fit->span_m() >= 2000.0) geo_fit.reset();
  }

  /// The frames for sweep `r` on rt/tf, as ROS REP 105: map -> odom (the back end's latest
  /// correction; without the back end, the identity) and odom -> vehicle (the odometry's), so that
  /// map -> vehicle is the fused pose; and the vehicle's fused position on rt/pceslam/fix once
  /// the back end has placed the map on the Earth.
  void publish_frames(const pipeline::SweepResult& r, const pipeline::Correction& c) {
    const pipeline::Pose T_odom_vehicle = r.pose * T_sensor_vehicle;
    const pipeline::Pose T_map_vehicle = c.T_fused_odometry * T_odom_vehicle;
    tf_out.push(transform_sample(r.stamp_ns, cfg.dds.frame_id, cfg.dds.odom_frame_id, c.T_fused_odometry));
    tf_out.push(transform_sample(r.stamp_ns, cfg.dds.odom_frame_id, cfg.dds.child_frame_id, T_odom_vehicle));
    if (!c.placement) return;
    if (!placed_said) {
      placed_said = true;
      const pipeline::GeoFrame g = c.placement->geo_frame();
      log.logger().info("gps: the back end placed the map on the Earth: origin {:.7f}, {:.7f}, {:.2f} m, x axis {:.2f} deg from east; "
                        "fused positions on rt/pceslam/fix",
                        g.lat_deg, g.lon_deg, g.alt_m, g.heading_deg);
    }
    const Eigen::Vector3d enu = c.placement->T_enu_map * T_map_vehicle.translation();
    const pipeline::Geodetic at = pipeline::to_geodetic(pipeline::GeoFrame{c.placement->origin.lat_deg, c.placement->origin.lon_deg,
                                                                           c.placement->origin.alt_m, 0.0, 0.0, std::nullopt},
                                                        enu);
    tr::FixSample f;
    f.stamp_ns = r.stamp_ns;
    f.latitude_deg = at.lat_deg;
    f.longitude_deg = at.lon_deg;
    f.altitude_m = at.alt_m;
    // The back end's approximate sigma, the height twice it (as the fixes'): APPROXIMATED.
    const double s2 = c.sigma_m * c.sigma_m;
    f.covariance = {s2, 0, 0, 0, s2, 0, 0, 0, 4 * s2};
    f.covariance_type = 1;
    f.status = 0;  // FIX: the map is on the Earth (through the odometry during an outage)
    f.service = 1;
    fixes_out.push(f);
  }

  void pipeline_thread() {
    setup_thread("pceslam-slam", cfg.pipeline_thread, log.logger());
    const bool live = cfg.source.type == "udp";
    const auto period_guess = std::chrono::milliseconds(100);
    // Sweeps since the tiles were last handed over: a source that falls silent has its last
    // tiles saved and published after a second, not only at the next sweeps.
    std::uint64_t unflushed = 0;
    std::size_t loops_seen = 0;  // the back end's closures as of the last pose (pose_flags::loop_closed)
    auto idle_since = Clock::now();
    while (!stop.load()) {
      drv::GpsFix fix;
      while (driver->next_fix(fix)) {
        if (backend) backend->add_fix(fix);
        if (geo_fit) {
          geo_fit->add_fix(fix.utc_ns.value_or(fix.stamp_ns), {fix.latitude_deg, fix.longitude_deg, fix.altitude_m.value_or(0.0)},
                           fix.altitude_m.has_value(), fix.speed_mps, fix.course_deg);
        }
        if (!odometry && start_from_gps()) {
          start_fixes.push_back(fix);
          while (start_fixes.size() > 1 && start_fixes.back().stamp_ns - start_fixes.front().stamp_ns > 10'000'000'000) start_fixes.pop_front();
        }
        std::lock_guard lock(mutex);
        last_fix = fix;
        last_fix_wall_ns = realtime_ns();
      }
      drv::Sweep s;
      if (!driver->next_sweep(s, period_guess)) {
        if (driver->finished()) break;
        notifier.watchdog();  // idle, not stalled: nothing to keep up with
        if (odometry && unflushed > 0 && Clock::now() - idle_since > std::chrono::seconds(1)) {
          odometry->flush_map();
          unflushed = 0;
        }
        continue;
      }
      // Live, behind: the newest sweep, the older ones dropped (a replay loses nothing: it blocks).
      bool behind = false;
      if (cfg.source.type == "udp") {
        while (driver->queued_sweeps() > cfg.source.udp.max_waiting_sweeps && driver->next_sweep(s, std::chrono::milliseconds(0))) {
          behind_sweeps.fetch_add(1);
          behind = true;
        }
        behind = behind || driver->queued_sweeps() > 0;
      }
      idle_since = Clock::now();
      ++unflushed;
      if (faults.stall_after_sweeps > 0 && sweeps.load() >= faults.stall_after_sweeps) {
        log.logger().warn("fault injection: the pipeline thread stalls after {} sweeps", faults.stall_after_sweeps);
        while (!stop.load()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
        break;
      }
      const auto t0 = Clock::now();
      if (faults.slow_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(faults.slow_ms));
      try {
        std::optional<std::jthread> pinger;
        if (!odometry) {
          std::optional<drv::GpsFix> start_fix;
          if (!start_fix_for(s, start_fix)) {
            waiting_for_gps.fetch_add(1);
            notifier.watchdog();  // waiting, not stalled
            continue;
          }
          make_odometry(drv::laser_table(s.model).lasers, start_fix, s.end_ns);
          start_fixes.clear();
          // The first sweep in a stored map may search for itself for seconds.
          if (map->had_map()) pinger = watchdog_pinger();
        }
        // The pose goes to the publisher as soon as it is known, before the map update. Live, the
        // latency is from the kernel's receive time of the packet that completed the sweep to
        // then; replay: the time in the pipeline (capture times are not this host's clock).
        double latency_ms = 0.0;
        const auto publish = [&](const pipeline::SweepResult& r) {
          // Over the interval the motion spans: since the last sweep's end, a gap included.
          const double interval_s = static_cast<double>(s.end_ns - s.start_ns) * 1e-9 + r.gap_s;
          tr::PoseSample p = pose_message(r, T_sensor_vehicle, interval_s);
          const pipeline::Correction c = backend ? backend->correction() : pipeline::Correction{};
          if (c.basis == pipeline::Basis::gps) p.flags |= tr::pose_flags::gps;  // map -> odom rests on fixes used lately
          if (c.loop_closures > loops_seen) p.flags |= tr::pose_flags::loop_closed;  // map -> odom took a closure since the last pose
          loops_seen = c.loop_closures;
          poses.push(p);
          publish_frames(r, c);
          latency_ms = live && s.completed_receive_ns > 0 ? static_cast<double>(realtime_ns() - s.completed_receive_ns) * 1e-6
                                                          : std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        };
        odometry->set_behind(behind);
        const pipeline::SweepResult r = odometry->process(s, publish);
        pinger.reset();
        if (backend) backend->add_sweep(r);
        if (geo_fit && r.track == pipeline::Track::restarted) {
          // The poses from here on are offset from those before: the fit ends with what those say.
          place_map(true);
          geo_fit.reset();
          log.logger().warn("map: the track restarted, so the map is placed on the Earth only by the GPS fixes before sweep {}", r.index);
        }
        if (geo_fit && r.registered) {  // a dead-reckoned pose says nothing of where the map is
          geo_fit->add_pose(r.stamp_ns, r.pose);
          place_map();
        }
        const Eigen::Vector3d at = r.pose.translation();
        const double yaw = std::atan2(r.pose.linear()(1, 0), r.pose.linear()(0, 0)) * 180.0 / M_PI;
        if (r.searched > 0 && r.registered) {
          log.logger().info("map: found at ({:.2f}, {:.2f}, {:.2f}) m, heading {:.1f} deg, among {} candidates ({} points paired)", at.x(),
                            at.y(), at.z(), yaw, r.searched, r.icp.correspondences);
        }
        // The track: a loss is warned once, and its end.
        const bool was_lost = track_lost.load();
        if (r.track == pipeline::Track::lost && !was_lost) {
          log.logger().warn("track lost at sweep {} ({:.2f} s without data before it, {} of {} points paired): poses are dead-reckoned "
                            "(flagged lost) until the map search finds the vehicle again",
                            r.index, r.gap_s, r.icp.correspondences, r.source_points);
        } else if (r.track == pipeline::Track::restarted) {
          log.logger().warn("track restarted at sweep {}: not found within the search's reach, the map continues from the dead-reckoned "
                            "pose ({:.2f}, {:.2f}, {:.2f}) m, heading {:.1f} deg, which may be {:.1f} m off (flagged restarted)",
                            r.index, at.x(), at.y(), at.z(), yaw, r.prediction_sigma_m);
        } else if (r.track != pipeline::Track::lost && was_lost) {
          log.logger().info("track found again at sweep {}: ({:.2f}, {:.2f}, {:.2f}) m, heading {:.1f} deg ({})", r.index, at.x(), at.y(),
                            at.z(), yaw, pipeline::to_string(r.track));
        } else if (r.track == pipeline::Track::relocalised) {
          log.logger().info("sweep {}: relocalised after {:.2f} s without data", r.index, r.gap_s);
        } else if (r.track == pipeline::Track::bridged && r.gap_s >= cfg.source.silence_warn_s) {
          log.logger().info("sweep {}: tracked across {:.2f} s without data, from the prediction", r.index, r.gap_s);
        }
        if (r.track == pipeline::Track::lost) lost_sweeps.fetch_add(1);
        track_lost = r.track == pipeline::Track::lost;
        const double took_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        const double period_ms = static_cast<double>(s.end_ns - s.start_ns) * 1e-6;
        if (took_ms > 0.5 * period_ms) {
          // Over half the sweep's period: at risk of falling behind (a warning once over all of
          // it: the next sweep waits). Stage by stage, to see which.
          log.logger().log(took_ms > period_ms ? spdlog::level::warn : spdlog::level::debug,
                           "sweep {}: {:.1f} ms for a {:.1f} ms sweep (features {:.1f}, deskew {:.1f}, map wait {:.1f}, icp {:.1f} in "
                           "{} iterations and {} searches, map update {:.1f}), {} sweeps waiting",
                           r.index, took_ms, period_ms, r.ms.features, r.ms.deskew, r.ms.map_wait, r.ms.sweep_to_map,
                           r.icp.iterations, r.icp.associations, r.ms.map_update, driver->queued_sweeps());
        }
        {
          std::lock_guard lock(mutex);
          recent.add(latency_ms, Clock::now());
        }
        sweeps.fetch_add(1);
      } catch (const std::exception& e) {
        log.logger().error("sweep {}: {}", s.index, e.what());
        std::lock_guard lock(mutex);
        last_error = e.what();
      }
      // Keeping up: at most a couple of sweeps waiting. A stalled or overloaded pipeline stops
      // the pings, and systemd restarts the service.
      if (driver->queued_sweeps() <= 2) notifier.watchdog();
    }
    if (backend) backend->stop();  // the graph as it stands places the map a last time
    place_map(true);
    pipeline_done = true;
  }

  /// Once a second while shared memory is in use: a RouDi that died is said once. The poses go
  /// on over the network (Cyclone falls back by itself); iceoryx 2.0 cannot register with a new
  /// RouDi in a running process, so shared memory comes back only with a restart.
  void watch_roudi() {
    if (roudi_gone.load() || !publisher || !publisher->shared_memory() || tr::roudi_running()) return;
    roudi_gone = true;
    log.logger().warn("dds: the iceoryx RouDi is gone: poses go on over the network only, and shared memory comes back only when "
                      "pceslamd restarts (iceoryx cannot take up a new RouDi in a running process; until then it prints a "
                      "keep-alive error every 0.3 s)");
  }

  /// Each pass of the main loop: a sensor that stops sending is said once, and again when it
  /// sends again; meanwhile the status says no_data.
  void watch_silence(SilenceWatch& watch, Clock::time_point now) {
    const auto change = watch.sample(driver->stats().data_packets, now);
    using Kind = SilenceWatch::Change::Kind;
    if (change.kind == Kind::silent && change.first) {
      log.logger().warn("source: no data packet in the first {:.1f} s from {}: is the sensor on, and sending to this address and port?",
                        change.seconds, source_name);
    } else if (change.kind == Kind::silent) {
      log.logger().warn("source: no data packet for {:.1f} s from {}: no poses until the sensor sends again", change.seconds,
                        source_name);
    } else if (change.kind == Kind::resumed && change.first) {
      log.logger().info("source: first data packet after {:.1f} s", change.seconds);
    } else if (change.kind == Kind::resumed) {
      log.logger().info("source: data again after {:.1f} s without", change.seconds);
    }
    silent_s = watch.silent_s(now);
  }

  tr::StatusSample status_sample() {
    tr::StatusSample st;
    st.stamp_ns = realtime_ns();
    st.uptime_s = std::chrono::duration<double>(Clock::now() - started).count();
    st.sweeps = sweeps.load();
    {
      std::lock_guard lock(mutex);
      const auto w = recent.summary(Clock::now(), std::chrono::duration<double>(st.uptime_s));
      st.latency_p50_ms = w.latency_p50_ms;
      st.latency_p99_ms = w.latency_p99_ms;
      st.sweeps_per_s = w.sweeps_per_s;
    }
    const drv::DriverStats ds = driver->stats();
    drv::DropCounters drops = ds.drops;
    for (std::size_t i = 0; i < drv::kDropReasonCount; ++i) {
      if (drops.by_reason[i] > 0) st.drops.push_back({std::string(drv::to_string(static_cast<drv::DropReason>(i))), drops.by_reason[i]});
    }
    if (poses.dropped() > 0) st.drops.push_back({"pose_queue_full", poses.dropped()});
    if (publish_errors.load() > 0) st.drops.push_back({"dds_write_failed", publish_errors.load()});
    if (waiting_for_gps.load() > 0) st.drops.push_back({"waiting_for_gps", waiting_for_gps.load()});
    st.sensor_model = ds.model ? std::string(drv::to_string(*ds.model)) : "unknown";
    st.return_mode = ds.return_mode ? std::string(drv::to_string(*ds.return_mode)) : "unknown";
    st.rpm = ds.rpm;
    st.gps_state = gps_state(&st.satellites);
    st.state = signalled.load()        ? "stopping"
               : pipeline_done.load()  ? "finished"
               : silent_s.load() > 0.0 ? "no_data"
               : track_lost.load()     ? "lost"
                                       : "running";
    // Sweeps the track was lost for: not registered, so their points are not in the map.
    if (lost_sweeps.load() > 0) st.drops.push_back({"sweep_not_registered", lost_sweeps.load()});
    if (behind_sweeps.load() > 0) st.drops.push_back({"sweep_behind", behind_sweeps.load()});
    st.shared_memory = publisher && publisher->shared_memory() && !roudi_gone.load();
    st.map_state = "ram";
    if (map && map->persistent()) {
      const auto ms = map->stats();
      st.map_state = map->read_only() ? "read_only" : ms.not_saving.empty() ? "saving" : "not_saving";
      st.map_unsaved_tiles = ms.tiles_pending;
    }
    return st;
  }

  /// Runs a DDS call; a failure is counted (dds_write_failed) and logged at most once a second
  /// per caller (`last_log`: each thread has its own), never fatal. True when it succeeded.
  template <typename Call>
  bool dds_guarded(Clock::time_point& last_log, Call&& call) {
    try {
      call();
      return true;
    } catch (const std::exception& e) {
      publish_errors.fetch_add(1);
      if (Clock::now() - last_log > std::chrono::seconds(1)) {
        log.logger().error("dds: {} ({} failed writes so far)", e.what(), publish_errors.load());
        last_log = Clock::now();
      }
      return false;
    }
  }

  void publisher_thread() {
    setup_thread("pceslam-pub", ThreadConfig{}, log.logger());
    std::ofstream tum;
    if (!cfg.map.trajectory_tum.empty()) {
      tum.open(cfg.map.trajectory_tum, std::ios::app);
      if (!tum) log.logger().error("cannot open {} for the trajectory", cfg.map.trajectory_tum.string());
    }
    // The sensor on the vehicle, once (rt/tf_static is TRANSIENT_LOCAL: late subscribers get it).
    {
      const tr::TransformSample mount =
          transform_sample(realtime_ns(), cfg.dds.child_frame_id, cfg.dds.sensor_frame_id, T_sensor_vehicle.inverse());
      auto once = Clock::now() - std::chrono::seconds(2);
      dds_guarded(once, [&] { publisher->publish(mount, true); });
    }
    auto next_status = Clock::now();
    auto last_error_log = Clock::now() - std::chrono::seconds(2);
    const auto guarded = [&](auto&& write) { return dds_guarded(last_error_log, write); };
    for (;;) {
      tr::PoseSample p;
      const bool got = poses.pop_wait(p, std::chrono::milliseconds(50));
      if (got) {
        if (guarded([&] { publisher->publish(p); })) published.fetch_add(1);
        if (tum) {
          tum << drv::tum_line(p.stamp_ns, p.position, p.orientation);
        }
      }
      for (tr::FixSample f; fixes_out.pop_wait(f, std::chrono::milliseconds(0));) guarded([&] { publisher->publish(f); });
      for (tr::TransformSample t; tf_out.pop_wait(t, std::chrono::milliseconds(0));) guarded([&] { publisher->publish(t, false); });
      // Status once a second, however fast the poses come.
      if (Clock::now() >= next_status) {
        guarded([&] { publisher->publish(status_sample()); });
        next_status += std::chrono::seconds(1);
        if (next_status < Clock::now()) next_status = Clock::now() + std::chrono::seconds(1);
      }
      if (!got && pipeline_done.load() && poses.size() == 0 && fixes_out.size() == 0 && tf_out.size() == 0) break;
    }
    guarded([&] { publisher->publish(status_sample()); });  // the final counters
    if (tum) tum.flush();
    publisher_done = true;
  }

  /// Publishes the changed tiles every map.publish_period_s and the cloud of the tiles in RAM
  /// every map.cloud_period_s, on its own thread: a big tile never delays a pose.
  void map_thread() {
    setup_thread("pceslam-map", ThreadConfig{}, log.logger());
    using Seconds = std::chrono::duration<double>;
    const auto tile_period = std::chrono::duration_cast<Clock::duration>(Seconds(cfg.map.publish_period_s));
    const auto cloud_period = std::chrono::duration_cast<Clock::duration>(Seconds(cfg.map.cloud_period_s));
    auto next_tiles = Clock::now(), next_cloud = Clock::now() + cloud_period;
    auto last_error_log = Clock::now() - std::chrono::seconds(2);
    const auto guarded = [&](auto&& call) { return dds_guarded(last_error_log, call); };
    std::uint64_t tiles_published = 0, readers = 0;
    std::size_t again_left = 0;
    auto publish_tiles = [&] {
      // A new subscriber has the tiles in RAM from the writer's history; the others are written
      // again for it, 100 at a time, each batch acknowledged before the next (bounded memory).
      std::uint64_t now = readers;
      guarded([&] { now = map_publisher->readers_matched(); });
      if (now > readers) {
        readers = now;
        again_left = map->republish();
        log.logger().info("map: a subscriber joined pceslam/map_tile; {} tiles not in RAM are written again for it", again_left);
      }
      const auto next = map->take_for_publishing(100);
      again_left = next.again_left;
      for (const auto& t : next.write) {
        const pipeline::QuantisedTile q = pipeline::quantise(*t, map->info().tile_m);
        tr::MapTileSample m;
        m.x = q.key.x;
        m.y = q.key.y;
        m.version = q.version;
        m.stamp_ns = realtime_ns();
        m.tile_m = q.tile_m;
        m.quantum_m = pipeline::kTileQuantum_m;
        m.z_base = q.z_base;
        m.xyz = q.xyz;
        m.intensity = q.intensity;
        if (guarded([&] { map_publisher->publish(m); })) ++tiles_published;
      }
      for (const auto& k : next.unregister) guarded([&] { map_publisher->unregister(k.x, k.y); });
      // Until the readers have them, unregistered tiles stay in the writer's history.
      bool acked = true;
      if (!next.unregister.empty()) guarded([&] { acked = map_publisher->wait_for_acks(std::chrono::seconds(2)); });
      if (!acked) log.logger().debug("map: pceslam/map_tile readers slow to acknowledge");
    };
    for (;;) {
      const bool last = map_flushed.load();
      if (cfg.map.publish_tiles && (last || again_left > 0 || Clock::now() >= next_tiles)) {
        publish_tiles();
        next_tiles = Clock::now() + tile_period;
      }
      if (cfg.map.cloud_period_s > 0 && Clock::now() >= next_cloud) {
        tr::MapCloudSample c;
        c.stamp_ns = realtime_ns();
        c.frame_id = cfg.dds.odom_frame_id;  // the tiles are built from the odometry's poses
        for (const auto& t : map->in_ram()) {
          for (std::size_t i = 0; i < t->size(); ++i) {
            c.points.push_back({t->points[i].x(), t->points[i].y(), t->points[i].z()});
            c.intensity.push_back(static_cast<float>(t->intensity[i]));
          }
        }
        guarded([&] { map_publisher->publish(c); });
        next_cloud = Clock::now() + cloud_period;
      }
      if (last) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    log.logger().debug("map: {} tile samples published", tiles_published);
  }

  std::string summary() {
    const auto st = status_sample();
    std::string drops;
    for (const auto& d : st.drops) drops += (drops.empty() ? "" : ",") + d.reason + "=" + std::to_string(d.count);
    char buf[640];
    std::snprintf(buf, sizeof(buf), "%s: %llu sweeps, %.1f sweeps/s, latency p50 %.1f ms p99 %.1f ms, drops %s, gps %s, %s %s %.0f rpm",
                  st.state.c_str(), static_cast<unsigned long long>(st.sweeps), st.sweeps_per_s, st.latency_p50_ms, st.latency_p99_ms,
                  drops.empty() ? "none" : drops.c_str(), st.gps_state.c_str(), st.sensor_model.c_str(), st.return_mode.c_str(),
                  st.rpm);
    std::string out = buf;
    if (const double s = silent_s.load(); s > 0.0) {
      std::snprintf(buf, sizeof(buf), ", NO DATA for %.0f s from %s", s, source_name.c_str());
      out += buf;
    }
    if (roudi_gone.load()) out += ", SHARED MEMORY GONE (RouDi died; network only)";
    if (map) {
      const auto ms = map->stats();
      std::snprintf(buf, sizeof(buf), ", map %zu tiles stored (%zu pending, %llu written, %llu damaged, %.1f MB)", ms.tiles_stored,
                    ms.tiles_pending, static_cast<unsigned long long>(ms.tiles_written), static_cast<unsigned long long>(ms.tiles_damaged),
                    static_cast<double>(ms.disk_bytes) * 1e-6);
      out += buf;
      if (!ms.not_saving.empty()) {
        std::snprintf(buf, sizeof(buf), ", MAP NOT SAVED: %s (next try in %.0f s)", ms.not_saving.c_str(), ms.retry_in_s);
        out += buf;
      }
    }
    return out;
  }
};

Daemon::Daemon(DaemonConfig config, Log& log, Notifier& notifier)
    : impl_(std::make_unique<Impl>(std::move(config), log, notifier)) {}

Daemon::~Daemon() = default;

int Daemon::run() {
  Impl& d = *impl_;
  auto& log = d.log.logger();
  drv::retain_freed_memory();
  if (d.faults.stall_after_sweeps > 0) log.warn("fault injection on: PCESLAMD_FAULT_STALL_AFTER={}", d.faults.stall_after_sweeps);
  if (d.faults.slow_ms > 0) log.warn("fault injection on: PCESLAMD_FAULT_SLOW_MS={}", d.faults.slow_ms);

  // Source first (a port in use or an unreadable capture is the common start failure), then DDS.
  try {
    drv::SensorDriverConfig dc;
    dc.assembler = d.cfg.assembler();
    dc.policy = d.cfg.source.type == "pcap" ? drv::OverflowPolicy::block : drv::OverflowPolicy::drop_newest;
    dc.on_grabber_start = [&d] { setup_thread("pceslam-grab", d.cfg.source.grabber, d.log.logger()); };
    dc.on_assembler_start = [&d] { setup_thread("pceslam-asm", ThreadConfig{}, d.log.logger()); };
    d.driver = std::make_unique<drv::SensorDriver>(d.open_source(), dc);
  } catch (const std::exception& e) {
    log.error("cannot open the {} source: {}", d.cfg.source.type, e.what());
    return kExitStartFailed;
  }
  tr::DdsConfig dds;
  try {
    dds.domain_id = d.cfg.dds.domain_id;
    dds.partition = d.cfg.dds.partition;
    dds.network_interface = d.cfg.dds.network_interface;
    dds.peers = d.cfg.dds.peers;
    dds.shared_memory = d.cfg.dds.shared_memory;
    dds.config_file = d.cfg.dds.config_file;
    dds.frame_id = d.cfg.dds.odom_frame_id;
    dds.child_frame_id = d.cfg.dds.child_frame_id;
    d.publisher = std::make_unique<tr::Publisher>(dds);
    if (!d.publisher->warning().empty()) log.warn("dds: {}", d.publisher->warning());
    log.info("dds: domain {}{}, shared memory {}", dds.domain_id, dds.partition.empty() ? "" : ", partition " + dds.partition,
             d.publisher->shared_memory() ? "in use" : "off");
  } catch (const std::exception& e) {
    log.error("cannot start DDS: {}", e.what());
    d.driver->stop();
    return kExitStartFailed;
  }

  // The map: a damaged index stops the start (the map is never overwritten by a new one).
  try {
    MapServiceConfig mc;
    mc.directory = d.cfg.map.directory;
    if (mc.directory.empty()) {
      if (const char* state = std::getenv("STATE_DIRECTORY"); state != nullptr && *state != '\0') {
        // systemd's StateDirectory= (the first, when it names several).
        std::string first(state);
        first = first.substr(0, first.find(':'));
        mc.directory = std::filesystem::path(first) / "map";
      }
    }
    mc.read_only = d.cfg.map.mode == "localize";
    mc.save_period_s = d.cfg.map.save_period_s;
    mc.publish = d.cfg.map.publish_tiles;
    mc.info.tile_m = d.cfg.pipeline.mapping.tile_m;
    mc.info.voxel_m = d.cfg.pipeline.mapping.voxel_m;
    mc.info.frame = d.cfg.dds.frame_id;
    if (mc.read_only && mc.directory.empty()) throw std::runtime_error("map.mode is localize but there is no map.directory");
    d.map = std::make_unique<MapService>(mc, log);
    if (mc.read_only && !d.map->had_map()) throw std::runtime_error(mc.directory.string() + ": the map is empty, nothing to localise in");
    d.cfg.pipeline.mapping.update_map = !mc.read_only;
    if (d.cfg.map.initial_pose == "gps" && d.map->had_map() && !d.map->origin()) {
      throw std::runtime_error(mc.directory.string() + ": map.initial_pose is gps, but GPS never placed this map on the Earth "
                               "(its index has \"origin none\": mapped without fixes)");
    }
    if (!mc.read_only && d.map->persistent() && !d.map->origin() && d.cfg.gps.georeference) d.geo_fit = std::make_unique<pipeline::GeoFit>();
    if (d.cfg.map.publish_tiles || d.cfg.map.cloud_period_s > 0) d.map_publisher = std::make_unique<tr::MapPublisher>(dds);
  } catch (const std::exception& e) {
    log.error("cannot open the map: {}", e.what());
    d.driver->stop();
    return kExitStartFailed;
  }

  d.T_sensor_vehicle = pipeline::mount_pose(d.cfg.pipeline.mount).inverse();
  if (d.cfg.pipeline.gps.fusion || d.cfg.pipeline.backend.loop_closure) d.backend = std::make_unique<pipeline::Backend>(d.cfg.pipeline, true);
  std::jthread pipeline([&d] { d.pipeline_thread(); });
  std::jthread map_publisher;
  if (d.map_publisher) map_publisher = std::jthread([&d] { d.map_thread(); });
  std::jthread publisher([&d] { d.publisher_thread(); });
  // The line before the notification: whoever waits for READY=1 finds it written.
  log.info("ready ({} source{})", d.cfg.source.type,
           d.cfg.source.type == "pcap" ? ": " + d.cfg.source.pcap.path.string() : std::string());
  d.notifier.ready(d.summary());

  const sigset_t set = daemon_signals();
  auto next_line = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(d.cfg.logging.status_interval_s));
  auto next_status = Clock::now() + std::chrono::seconds(1);
  SilenceWatch silence(d.cfg.source.silence_warn_s, Clock::now());
  while (!d.pipeline_done.load()) {
    timespec timeout{0, 100'000'000};
    const int sig = sigtimedwait(&set, nullptr, &timeout);
    if (sig == SIGHUP) {
      d.log.reopen();
    } else if (sig == SIGTERM || sig == SIGINT) {
      log.info("{}: finishing the current sweep and stopping", sig == SIGTERM ? "SIGTERM" : "SIGINT");
      d.signalled = true;
      break;
    }
    const auto now = Clock::now();
    d.watch_silence(silence, now);
    if (now >= next_status) {
      d.watch_roudi();
      d.notifier.status(d.summary());
      next_status = now + std::chrono::seconds(1);
    }
    if (now >= next_line) {
      log.info("status: {}", d.summary());
      next_line = now + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(d.cfg.logging.status_interval_s));
    }
  }
  d.notifier.stopping();
  // Stop: the source and the driver threads, then the pipeline (after its current sweep), then
  // the publisher (after the poses already made).
  d.stop = true;
  d.driver->stop();
  pipeline.join();
  // The tiles changed since the last hand-over, then to disk.
  if (d.odometry) d.odometry->flush_map();
  d.map_flushed = true;
  d.map->save_now();
  publisher.join();
  if (map_publisher.joinable()) map_publisher.join();
  if (!d.cfg.map.save_pcd.empty() && d.odometry) {
    try {
      // The map in RAM as one cloud, through the tile store's PCD writer (temporary file, rename).
      pipeline::Tile all;
      all.points = d.odometry->map_points();
      store::write_tile_pcd(d.cfg.map.save_pcd, all);
      log.info("map: {} points saved to {}", all.size(), d.cfg.map.save_pcd.string());
    } catch (const std::exception& e) {
      log.error("map: {}", e.what());
    }
  }
  if (d.backend) {
    d.backend->stop();
    const pipeline::BackendStats b = d.backend->stats();
    std::string rejected;
    for (std::size_t k = 0; k < b.rejected.size(); ++k) {
      if (b.rejected[k] > 0) rejected += fmt::format(" {} {}", pipeline::to_string(static_cast<pipeline::FixRejection>(k)), b.rejected[k]);
    }
    log.info("gps: {} fixes, {} used{}{}; {} keyframes, {} solves", b.fixes, b.used, rejected.empty() ? "" : ", rejected:", rejected,
             b.keyframes, b.solves);
    log.info("loops: {} candidates, {} closures, rejected: fit {} inconsistent {}", b.loop_candidates, b.loop_closures,
             b.loop_rejected[static_cast<std::size_t>(pipeline::LoopRejection::fit)],
             b.loop_rejected[static_cast<std::size_t>(pipeline::LoopRejection::inconsistent)]);
  }
  log.info("stopped: {}", d.summary());
  d.odometry.reset();
  d.map.reset();
  if (const std::string why = d.driver->source_stats().error; !why.empty()) {
    log.error("{}", why);
    return kExitStartFailed;
  }
  return kExitOk;
}

}  // namespace pceslam::daemon
