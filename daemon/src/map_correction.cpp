// The map on disk moved to the back end's estimate when a run that began it stops.
#include <chrono>
#include <cmath>
#include <limits>
#include <functional>
#include <string>

#include "daemon_impl.hpp"
#include "pceslam/daemon/notify.hpp"

namespace pceslam::daemon {

namespace {

/// The back end's estimate last kept with the map (keep_corrections()).
struct KeptCorrections {
  std::size_t solves = 0;
  std::size_t loop_closures = 0;
  std::chrono::steady_clock::time_point at{};
  store::SweepCorrections target;
  std::optional<pipeline::GeoFrame> origin;
};

/// How far moving the map frame on the Earth from `before` to `now` moves a point `radius_m`
/// from the frame's origin (the origin's shift plus the turn at that radius), m.
double origin_shift(const std::optional<pipeline::GeoFrame>& before, const std::optional<pipeline::GeoFrame>& now, double radius_m) {
  if (!before || !now) return before.has_value() == now.has_value() ? 0.0 : std::numeric_limits<double>::infinity();
  const double turn = std::abs(std::remainder(now->heading_deg - before->heading_deg, 360.0)) * M_PI / 180.0;
  return pipeline::to_map(*before, {now->lat_deg, now->lon_deg, now->alt_m}).norm() + turn * radius_m;
}

/// The progress of a move, logged every 5 s: "map: moving to WHAT: 12 of 340 tiles, ...".
std::function<void(std::size_t, std::size_t)> move_progress(spdlog::logger& l, std::string what) {
  const auto t0 = std::chrono::steady_clock::now();
  return [&l, what = std::move(what), t0, last_said = t0](std::size_t done, std::size_t total) mutable {
    const auto now = std::chrono::steady_clock::now();
    if (now - last_said < std::chrono::seconds(5)) return;
    last_said = now;
    const double s = std::chrono::duration<double>(now - t0).count();
    l.info("map: moving to {}: {} of {} tiles, {:.0f} tiles/s, {:.0f} s to go", what, done, total, static_cast<double>(done) / s,
           static_cast<double>(total - done) * s / static_cast<double>(std::max<std::size_t>(1, done)));
  };
}

/// "N sweeps, N points moved (at most X m), ...": what a move did, for the log.
std::string moved(const store::CorrectionReport& r, std::chrono::steady_clock::time_point t0, const std::optional<pipeline::GeoFrame>& origin) {
  std::string damaged;
  for (const auto& [key, why] : r.damaged) damaged += fmt::format("; tile ({}, {}) set aside as .damaged, out of the map: {}", key.x, key.y, why);
  return fmt::format("{} sweeps, {} points moved (at most {:.2f} m), {} dropped (their voxel held by an earlier sweep's point{}), {} tiles "
                     "written, {} left empty, in {:.2f} s{}{}",
                     r.sweeps_moved, r.points_moved, r.max_shift_m, r.points_dropped, r.damaged.empty() ? "" : ", or their tile damaged",
                     r.tiles_written, r.tiles_removed, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
                     origin ? fmt::format("; origin {:.7f}, {:.7f}, {:.2f} m, x axis {:.2f} deg from east", origin->lat_deg, origin->lon_deg,
                                          origin->alt_m, origin->heading_deg)
                            : "",
                     damaged);
}

/// Each sweep's correction (from sweep number `first` on, at the sweeps' `stamps`) by the back end's table.
store::SweepCorrections corrections_of(const pipeline::KeyframeCorrections& table, std::uint32_t first, const std::vector<std::int64_t>& stamps) {
  store::SweepCorrections c;
  c.first = first;
  c.T_corrected_odometry.reserve(stamps.size());
  for (const std::int64_t t : stamps) c.T_corrected_odometry.push_back(table.at(t));
  return c;
}

/// A map on disk that this run writes, with a back end to move it to, and the key on.
bool movable(const std::unique_ptr<pipeline::Backend>& backend, const std::unique_ptr<MapService>& map, const DaemonConfig& cfg) {
  return backend && map && map->persistent() && !map->read_only() && cfg.map.correct_at_stop;
}

}  // namespace

std::optional<pipeline::GeoFrame> Daemon::Impl::corrected_origin(const std::optional<pipeline::Placement>& placement) const {
  if (!placement) return std::nullopt;
  pipeline::GeoFrame origin = placement->geo_frame();
  if (const auto before = map->origin()) {
    origin.sigma_m = before->sigma_m;
    origin.course_to_sensor_yaw_deg = before->course_to_sensor_yaw_deg;
  }
  return origin;
}

bool Daemon::Impl::corrects_map_at_stop() const { return movable(backend, map, cfg) && (!map->had_map() || stored_keyframes > 0); }

void Daemon::Impl::correct_map() {
  auto& l = log.logger();
  const bool continued = map && map->had_map();
  if (movable(backend, map, cfg) && continued && backend->stats().map_closures == 0) {
    // The back end of a continued run that closed no loop against the stored keyframes holds its
    // own sweeps only: the stored map's frame is not in its graph, and moving the new sweeps
    // alone could set them apart from the old ones.
    l.info("map: continued{}, so its new sweeps stay where the odometry put them",
           stored_keyframes == 0 ? " without keyframes stored with it" : ", and no loop closed against its stored keyframes");
    return;
  }
  if (!corrects_map_at_stop() || sweep_stamps.empty()) return;
  if (!backend->corrects()) return;  // no fix and no closure: the map is the back end's estimate already
  // After finish(): the final estimate's table.
  const auto table = backend->keyframe_corrections();
  if (!table) return;
  const store::SweepCorrections target = corrections_of(*table, first_sweep, sweep_stamps);
  const auto t0 = std::chrono::steady_clock::now();
  // The tiles go into the back end's frame: where it put that frame on the Earth goes with them,
  // in the same index (none placed it: the origin stays).
  // A continued map's frame is the stored one, which the closures against its keyframes hold:
  // its origin stays.
  const std::optional<pipeline::GeoFrame> origin = continued ? std::nullopt : corrected_origin(backend->placement());
  const auto report = map->correct(target, origin, move_progress(l, "the back end's estimate"));
  if (!report) {
    l.error("map: not moved to the back end's estimate ({}): {}",
            map->pending() ? "the estimate kept while it ran is applied at the next start" : "it stays as the odometry built it", report.error().what);
    return;
  }
  const pipeline::BackendStats b = backend->stats();
  l.info("map: {}moved to the back end's estimate ({} loop closures, {} against the stored keyframes): {}", continued ? "the new sweeps " : "",
         b.loop_closures, b.map_closures, moved(report.value(), t0, origin));
}

void Daemon::Impl::apply_pending_correction() {
  auto& l = log.logger();
  if (const std::string why = map->pending_error(); !why.empty()) {
    l.warn("map: the back end's estimate a run that did not stop left cannot be read, so the map stays as the odometry built it: {}", why);
  }
  const auto pending = map->pending();
  if (!pending) return;
  if (map->read_only()) {
    l.warn("map: a run that did not stop left its back end's estimate of {} sweeps with the map, not applied yet: localising in the map "
           "as the odometry built it (a start in map mode moves it)",
           pending->target.size());
    return;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const auto extender = timeout_extender(notifier, std::chrono::minutes(2));
  const auto report = map->apply_pending(move_progress(l, "the back end's estimate a run that did not stop left"));
  if (!report) {
    l.error("map: not moved to the back end's estimate that a run which did not stop left (dropped; the map stays as the odometry built it): {}",
            report.error().what);
  } else if (report.value()) {
    l.info("map: moved to the back end's estimate that a run which did not stop left ({} sweeps kept): {}", pending->target.size(),
           moved(*report.value(), t0, pending->origin));
  }
}

void Daemon::Impl::keep_corrections() {
  if (!corrects_map_at_stop() || cfg.map.keep_corrections_s <= 0.0) return;
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(cfg.map.keep_corrections_s));
  // What was kept last: the writer's thread alone reads and writes it (its saves are one at a
  // time); the map service calls a copy of the function, so the state lives here.
  auto kept_ptr = std::make_shared<KeptCorrections>();
  const bool continued = map->had_map();
  map->keep_corrections_from([this, period, kept_ptr, continued]() -> std::optional<store::PendingCorrection> {
    KeptCorrections& kept = *kept_ptr;
    const auto table = backend->keyframe_corrections();
    // Nothing solved since the last one kept: that one holds (its last correction carries on).
    if (!table || (table->fixes == 0 && table->loop_closures == 0 && table->map_closures == 0) || table->solves == kept.solves) return std::nullopt;
    // A continued map's new sweeps move only once a loop closed against its stored keyframes
    // (correct_map()). Those closures come about once per keyframe over the stored streets:
    // kept by the period and the threshold, as the fixes' solves are.
    if (continued && table->map_closures == 0) return std::nullopt;
    const auto now = Clock::now();
    if (table->loop_closures == kept.loop_closures && now - kept.at < period) return std::nullopt;
    store::PendingCorrection p;
    std::vector<std::int64_t> stamps;
    std::vector<Eigen::Vector3f> positions;
    std::uint32_t first = 0;
    {
      const std::lock_guard lock(stamps_mutex);
      stamps = sweep_stamps;
      positions = sweep_positions;
      first = first_sweep;
    }
    if (stamps.empty()) return std::nullopt;
    p.target = corrections_of(*table, first, stamps);
    // Kept again only if it moves the map, or the map on the Earth, by more than the threshold
    // (GPS moves it by centimetres at every fix): the one kept before, extended, is as good.
    p.origin = continued ? std::nullopt : corrected_origin(table->placement);
    double radius = 0.0;
    for (const auto& q : positions) radius = std::max(radius, static_cast<double>(q.norm()));
    if (table->loop_closures == kept.loop_closures && kept.solves != 0 &&
        store::largest_shift(kept.target, p.target, positions) < cfg.map.keep_corrections_m &&
        origin_shift(kept.origin, p.origin, radius) < cfg.map.keep_corrections_m) {
      kept.solves = table->solves;
      kept.at = now;  // looked at again a period later
      return std::nullopt;
    }
    // Said the first time and after each closure (with fixes it is kept every period).
    if (kept.solves == 0 || table->loop_closures != kept.loop_closures) {
      log.logger().info("map: the back end's estimate ({} fixes, {} loop closures) kept with the map ({} sweeps), for a start after a crash; "
                        "again after each closure and at most every {:.0f} s while it changes",
                        table->fixes, table->loop_closures, stamps.size(), cfg.map.keep_corrections_s);
    }
    kept = {table->solves, table->loop_closures, now, p.target, p.origin};
    return p;
  });
}

void Daemon::Impl::keep_keyframes() {
  if (!backend || !cfg.pipeline.backend.loop_closure || !map->persistent() || map->read_only()) return;
  backend->hand_out_keyframes();
  map->keep_keyframes_from([b = backend.get()] { return b->take_kept_keyframes(); });
}

}  // namespace pceslam::daemon
