// The pipeline thread: fixes and sweeps from the driver through the odometry, the pose out as
// soon as it is known, then the back end and the map's placement on the Earth.
#include <cmath>
#include <thread>

#include "daemon_impl.hpp"
#include "pceslam/daemon/pose_message.hpp"
#include "pceslam/daemon/startup.hpp"
#include "pceslam/daemon/threads.hpp"
#include "pceslam/drivers/udp_source.hpp"

namespace pceslam::daemon {

void Daemon::Impl::make_odometry(std::size_t rings, const std::optional<drv::GpsFix>& fix, std::int64_t sweep_end_ns) {
  odometry = std::make_unique<pipeline::Odometry>(cfg.pipeline, rings, map.get());
  {
    const std::lock_guard lock(stamps_mutex);
    first_sweep = map->info().sweeps;
  }
  odometry->number_sweeps_from(first_sweep);
  if (!map->had_map()) return;
  if (!fix && start_from_gps()) {
    log.logger().warn("map: no GPS fix within map.gps_wait_s ({:.0f} s): starting from the configured pose", cfg.map.gps_wait_s);
  }
  const StartPose start = start_pose(cfg.map, map->origin(), fix, sweep_end_ns);
  odometry->start_at(start.pose, start.search);
  const Eigen::Vector3d at = start.pose.translation();
  log.logger().info("map: {} from {}, ({:.2f}, {:.2f}, {:.2f}) m, heading {:.1f} deg{}", cfg.map.mode == MapMode::localize ? "localising" : "continuing",
                    start.from, at.x(), at.y(), at.z(), start.yaw_deg,
                    start.search ? fmt::format(", searching {:.1f} m and {:.0f} deg around it", start.search->radius_m, start.search->yaw_range_deg)
                                 : "");
}

void Daemon::Impl::publish_frames(const pipeline::SweepResult& r, const pipeline::Correction& c) {
  const pipeline::Pose T_odom_vehicle = r.pose * T_sensor_vehicle;
  out.tf.push(transform_sample(r.stamp_ns, cfg.dds.map_frame_id, cfg.dds.frame_id, c.T_fused_odometry));
  out.tf.push(transform_sample(r.stamp_ns, cfg.dds.frame_id, cfg.dds.child_frame_id, T_odom_vehicle));
  if (!c.placement) return;
  if (!placed_said) {
    placed_said = true;
    const pipeline::GeoFrame g = c.placement->geo_frame();
    log.logger().info("gps: the back end placed the map on the Earth: origin {:.7f}, {:.7f}, {:.2f} m, x axis {:.2f} deg from east; "
                      "fused positions on rt/pceslam/fix",
                      g.lat_deg, g.lon_deg, g.alt_m, g.heading_deg);
  }
  out.fixes.push(fix_sample(r.stamp_ns, *c.placement, c.T_fused_odometry * T_odom_vehicle, c.sigma_m));
}

void Daemon::Impl::take_fixes() {
  drv::GpsFix fix;
  while (driver->next_fix(fix)) {
    if (backend) backend->add_fix(fix);
    if (georeference) georeference->add_fix(fix);
    if (!odometry && start_from_gps()) start_fixes.add(fix);
    std::lock_guard lock(mutex);
    last_fix = fix;
    last_fix_wall_ns = realtime_ns();
  }
}

void Daemon::Impl::process(const drv::Sweep& s, bool behind, std::size_t& loops_seen) {
  const bool live = cfg.source.type == SourceType::udp;
  const auto t0 = Clock::now();
  if (faults.slow_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(faults.slow_ms));
  std::optional<std::jthread> pinger;
  if (!odometry) {
    std::optional<drv::GpsFix> start_fix;
    if (start_from_gps() && !start_fixes.ready(s, start_fix)) {
      waiting_for_gps.fetch_add(1);
      notifier.watchdog();  // waiting, not stalled
      return;
    }
    make_odometry(drv::laser_table(s.model).lasers, start_fix, s.end_ns);
    start_fixes.clear();
    // The first sweep in a stored map may search for itself for seconds.
    if (map->had_map()) pinger = watchdog_pinger(notifier);
  }
  // The pose goes to the publisher as soon as it is known, before the map update. Live, the
  // latency is from the kernel's receive time of the packet that completed the sweep to
  // then; replay: the time in the pipeline (capture times are not this host's clock).
  double latency_ms = 0.0;
  const auto publish = [&](const pipeline::SweepResult& r) {
    // Numbered before its points reach the map (the map thread may hand them over at once).
    if (r.map_sweep != pipeline::kNoSweep && r.map_sweep - first_sweep == sweep_stamps.size()) {
      {
        const std::lock_guard lock(stamps_mutex);
        sweep_stamps.push_back(r.stamp_ns);
        sweep_positions.push_back(r.pose.translation().cast<float>());
      }
      map->note_sweeps(r.map_sweep + 1);
    }
    // Over the interval the motion spans: since the last sweep's end, a gap included.
    const double interval_s = static_cast<double>(s.end_ns - s.start_ns) * 1e-9 + r.gap_s;
    tr::PoseSample p = pose_message(r, T_sensor_vehicle, interval_s);
    const pipeline::Correction c = backend ? backend->correction() : pipeline::Correction{};
    if (c.basis == pipeline::Basis::gps) p.flags |= tr::pose_flags::gps;  // map -> odom rests on fixes used lately
    if (c.loop_closures > loops_seen) p.flags |= tr::pose_flags::loop_closed;  // map -> odom took a closure since the last pose
    loops_seen = c.loop_closures;
    out.poses.push(p);
    publish_frames(r, c);
    latency_ms = live && s.completed_receive_ns > 0 ? static_cast<double>(realtime_ns() - s.completed_receive_ns) * 1e-6
                                                    : std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  };
  odometry->set_behind(behind);
  const pipeline::SweepResult r = odometry->process(s, publish);
  pinger.reset();
  if (backend) backend->add_sweep(r);
  if (georeference) georeference->add_sweep(r);
  const double took_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  log_sweep(log.logger(), r, track_lost.load(), cfg.source.silence_warn_s, took_ms, static_cast<double>(s.end_ns - s.start_ns) * 1e-6,
            driver->queued_sweeps());
  if (r.track == pipeline::Track::lost) lost_sweeps.fetch_add(1);
  track_lost = r.track == pipeline::Track::lost;
  {
    std::lock_guard lock(mutex);
    recent.add(latency_ms, Clock::now());
  }
  sweeps.fetch_add(1);
}

void Daemon::Impl::pipeline_thread() {
  setup_thread("pceslam-slam", cfg.pipeline_thread, log.logger());
  // Sweeps since the tiles were last handed over: a source that falls silent has its last
  // tiles saved and published after a second, not only at the next sweeps.
  std::uint64_t unflushed = 0;
  std::size_t loops_seen = 0;  // the back end's closures as of the last pose (pose_flags::loop_closed)
  auto idle_since = Clock::now();
  while (!stop.load()) {
    take_fixes();
    drv::Sweep s;
    if (!driver->next_sweep(s, std::chrono::milliseconds(100))) {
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
    if (cfg.source.type == SourceType::udp) {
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
    try {
      process(s, behind, loops_seen);
    } catch (const std::exception& e) {
      log.logger().error("sweep {}: {}", s.index, e.what());
      std::lock_guard lock(mutex);
      last_error = e.what();
    }
    // Keeping up: at most a couple of sweeps waiting. A stalled or overloaded pipeline stops
    // the pings, and systemd restarts the service.
    if (driver->queued_sweeps() <= 2) notifier.watchdog();
  }
  // The graph as it stands places the map a last time; moved to it, the map needs all of it.
  if (backend && corrects_map_at_stop()) {
    const auto t0 = Clock::now();
    backend->finish();
    log.logger().info("back end: what was queued worked off and the whole graph solved for the map, in {:.2f} s",
                      std::chrono::duration<double>(Clock::now() - t0).count());
  } else if (backend) {
    backend->stop();
  }
  if (georeference) georeference->finish();
  pipeline_done = true;
}

}  // namespace pceslam::daemon
