#include "daemon_impl.hpp"

#include <chrono>
#include <cstdlib>
#include <thread>

#include "pceslam/daemon/pose_message.hpp"
#include "pceslam/daemon/startup.hpp"
#include "pceslam/daemon/status.hpp"
#include "pceslam/daemon/threads.hpp"
#include "pceslam/store/tile_store.hpp"

namespace pceslam::daemon {

FaultInjection FaultInjection::from_environment() {
  FaultInjection f;
  if (const char* v = std::getenv("PCESLAMD_FAULT_STALL_AFTER")) f.stall_after_sweeps = std::strtoull(v, nullptr, 10);
  if (const char* v = std::getenv("PCESLAMD_FAULT_SLOW_MS")) f.slow_ms = std::strtoull(v, nullptr, 10);
  return f;
}

void Daemon::Impl::watch_roudi() {
  if (roudi_gone.load() || !publisher || !publisher->shared_memory() || tr::roudi_running()) return;
  roudi_gone = true;
  log.logger().warn("dds: the iceoryx RouDi is gone: poses go on over the network only, and shared memory comes back only when "
                    "pceslamd restarts (iceoryx cannot take up a new RouDi in a running process; until then it prints a "
                    "keep-alive error every 0.3 s)");
}

void Daemon::Impl::watch_silence(SilenceWatch& watch, Clock::time_point now) {
  const auto change = watch.sample(driver->stats().data_packets, now);
  using Kind = SilenceWatch::Change::Kind;
  if (change.kind == Kind::silent && change.first) {
    log.logger().warn("source: no data packet in the first {:.1f} s from {}: is the sensor on, and sending to this address and port?",
                      change.seconds, source_name);
  } else if (change.kind == Kind::silent) {
    log.logger().warn("source: no data packet for {:.1f} s from {}: no poses until the sensor sends again", change.seconds, source_name);
  } else if (change.kind == Kind::resumed && change.first) {
    log.logger().info("source: first data packet after {:.1f} s", change.seconds);
  } else if (change.kind == Kind::resumed) {
    log.logger().info("source: data again after {:.1f} s without", change.seconds);
  }
  silent_s = watch.silent_s(now);
}

tr::StatusSample Daemon::Impl::status_sample() {
  StatusInputs in;
  in.stamp_ns = realtime_ns();
  in.uptime_s = std::chrono::duration<double>(Clock::now() - started).count();
  in.sweeps = sweeps.load();
  {
    std::lock_guard lock(mutex);
    in.recent = recent.summary(Clock::now(), std::chrono::duration<double>(in.uptime_s));
    in.gps_state = gps_state(last_fix, static_cast<double>(realtime_ns() - last_fix_wall_ns) * 1e-9, cfg.gps.max_fix_age_s, &in.satellites);
  }
  in.driver = driver->stats();
  in.pose_queue_full = out.poses.dropped();
  in.dds_write_failed = publish_errors.load();
  in.waiting_for_gps = waiting_for_gps.load();
  in.sweep_not_registered = lost_sweeps.load();
  in.sweep_behind = behind_sweeps.load();
  in.stopping = signalled.load();
  in.finished = pipeline_done.load();
  in.silent_s = silent_s.load();
  in.track_lost = track_lost.load();
  in.shared_memory = publisher && publisher->shared_memory() && !roudi_gone.load();
  if (map && map->persistent()) {
    in.map = map->stats();
    in.map_read_only = map->read_only();
  }
  return daemon::status_sample(in);
}

std::string Daemon::Impl::summary() {
  return status_line(status_sample(), silent_s.load(), source_name, roudi_gone.load(), map ? std::optional(map->stats()) : std::nullopt);
}

void Daemon::Impl::open() {
  auto& l = log.logger();
  try {
    drv::SensorDriverConfig dc;
    dc.assembler = cfg.sensor;
    dc.policy = cfg.source.type == SourceType::pcap ? drv::OverflowPolicy::block : drv::OverflowPolicy::drop_newest;
    dc.on_grabber_start = [this] { setup_thread("pceslam-grab", cfg.source.grabber, log.logger()); };
    dc.on_assembler_start = [this] { setup_thread("pceslam-asm", ThreadConfig{}, log.logger()); };
    driver = std::make_unique<drv::SensorDriver>(open_source(cfg.source, l, source_name), dc);
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("cannot open the ") + to_string(cfg.source.type) + " source: " + e.what());
  }
  const tr::DdsConfig& dds = cfg.dds;
  try {
    publisher = std::make_unique<tr::Publisher>(dds);
    if (!publisher->warning().empty()) l.warn("dds: {}", publisher->warning());
    l.info("dds: domain {}{}, shared memory {}", dds.domain_id, dds.partition.empty() ? "" : ", partition " + dds.partition,
           publisher->shared_memory() ? "in use" : "off");
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("cannot start DDS: ") + e.what());
  }
  // The map: a damaged index stops the start (the map is never overwritten by a new one).
  try {
    const MapServiceConfig mc = map_service_config(cfg);
    if (mc.read_only && mc.directory.empty()) throw std::runtime_error("map.mode is localize but there is no map.directory");
    map = std::make_unique<MapService>(mc, l);
    if (mc.read_only && !map->had_map()) throw std::runtime_error(mc.directory.string() + ": the map is empty, nothing to localise in");
    apply_pending_correction();
    cfg.pipeline.mapping.update_map = !mc.read_only;
    if (cfg.map.initial_pose == InitialPose::gps && map->had_map() && !map->origin()) {
      throw std::runtime_error(mc.directory.string() + ": map.initial_pose is gps, but GPS never placed this map on the Earth "
                               "(its index has \"origin none\": mapped without fixes)");
    }
    if (cfg.map.publish_tiles || cfg.map.cloud_period_s > 0) map_publisher = std::make_unique<tr::MapPublisher>(dds);
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("cannot open the map: ") + e.what());
  }
  T_sensor_vehicle = pipeline::mount_pose(cfg.pipeline.mount).inverse();
  if (cfg.pipeline.gps.fusion || cfg.pipeline.backend.loop_closure) {
    // A map continued: its keyframes stored by the runs before, for closures against them.
    std::vector<pipeline::KeptKeyframe> stored;
    if (cfg.pipeline.backend.loop_closure && !map->read_only() && map->had_map()) {
      stored = map->stored_keyframes();
      stored_keyframes = stored.size();
      if (!stored.empty()) l.info("map: {} keyframes stored with it: this run closes loops against them too", stored.size());
    }
    backend = std::make_unique<pipeline::Backend>(cfg.pipeline, true, std::move(stored));
  }
  keep_corrections();
  keep_keyframes();
  if (!map->read_only() && map->persistent() && !map->origin() && cfg.gps.georeference) {
    georeference = std::make_unique<MapGeoreference>(*map, backend.get(), l);
  }
}

Daemon::Daemon(DaemonConfig config, Log& log, Notifier& notifier)
    : impl_(std::make_unique<Impl>(std::move(config), log, notifier)) {}

Daemon::~Daemon() = default;

int Daemon::run() {
  Impl& d = *impl_;
  auto& log = d.log.logger();
  if (d.faults.stall_after_sweeps > 0) log.warn("fault injection on: PCESLAMD_FAULT_STALL_AFTER={}", d.faults.stall_after_sweeps);
  if (d.faults.slow_ms > 0) log.warn("fault injection on: PCESLAMD_FAULT_SLOW_MS={}", d.faults.slow_ms);
  try {
    d.open();
  } catch (const std::exception& e) {
    log.error("{}", e.what());
    if (d.driver) d.driver->stop();
    return kExitStartFailed;
  }

  std::jthread pipeline([&d] { d.pipeline_thread(); });
  std::jthread map_publisher;
  if (d.map_publisher) {
    map_publisher = std::jthread([&d] {
      setup_thread("pceslam-map", ThreadConfig{}, d.log.logger());
      DdsGuard guarded(d.log.logger(), d.publish_errors);
      // The tiles are built from the odometry's poses: the cloud is in its frame.
      publish_map(d.cfg.map, d.cfg.dds.frame_id, *d.map, *d.map_publisher, d.map_flushed, guarded, d.log.logger());
    });
  }
  std::jthread publisher([&d] {
    setup_thread("pceslam-pub", ThreadConfig{}, d.log.logger());
    DdsGuard guarded(d.log.logger(), d.publish_errors);
    const tr::TransformSample mount =
        transform_sample(realtime_ns(), d.cfg.dds.child_frame_id, d.cfg.dds.sensor_frame_id, d.T_sensor_vehicle.inverse());
    publish_poses(d.out, *d.publisher, d.cfg.map, mount, [&d] { return d.status_sample(); }, d.pipeline_done, d.published, guarded,
                  d.log.logger());
  });
  // The line before the notification: whoever waits for READY=1 finds it written.
  log.info("ready ({} source{})", to_string(d.cfg.source.type), d.cfg.source.type == SourceType::pcap ? ": " + d.cfg.source.pcap.path.string() : std::string());
  d.notifier.ready(d.summary());

  const sigset_t set = daemon_signals();
  const auto line_period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(d.cfg.logging.status_interval_s));
  auto next_line = Clock::now() + line_period;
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
      next_line = now + line_period;
    }
  }
  d.notifier.stopping();
  // Stop: the source and the driver threads, then the pipeline (after its current sweep), then
  // the publisher (after the poses already made).
  d.stop = true;
  d.driver->stop();
  // The back end's last solve and the map moved to it may take longer than TimeoutStopSec.
  std::optional<std::jthread> extender;
  if (d.corrects_map_at_stop()) extender = timeout_extender(d.notifier, std::chrono::minutes(2));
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
    log_backend(log, d.backend->stats());
  }
  // From here the map is moved to the back end's estimate, or stays: nothing more to keep.
  d.map->keep_corrections_from({});
  d.map->keep_keyframes_from({});
  d.correct_map();
  extender.reset();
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
