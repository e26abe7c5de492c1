// The map on disk moved to the back end's estimate when a run that began it stops.
#include <chrono>

#include "daemon_impl.hpp"

namespace pceslam::daemon {

namespace {

/// A map on disk that this run writes, with a back end to move it to, and the key on.
bool movable(const std::unique_ptr<pipeline::Backend>& backend, const std::unique_ptr<MapService>& map, const DaemonConfig& cfg) {
  return backend && map && map->persistent() && !map->read_only() && cfg.map.correct_at_stop;
}

}  // namespace

bool Daemon::Impl::corrects_map_at_stop() const { return movable(backend, map, cfg) && !map->had_map(); }

void Daemon::Impl::correct_map() {
  auto& l = log.logger();
  if (movable(backend, map, cfg) && map->had_map()) {
    // The back end of a continued run holds its own sweeps only: the stored map's frame is not in
    // its graph, and moving the new sweeps alone could set them apart from the old ones.
    l.info("map: continued, so its new sweeps stay where the odometry put them (the back end corrects the sweeps of a map it began)");
    return;
  }
  if (!corrects_map_at_stop() || sweep_stamps.empty()) return;
  if (!backend->corrects()) return;  // no fix and no closure: the map is the back end's estimate already
  store::SweepCorrections target;
  target.first = first_sweep;
  target.T_corrected_odometry.reserve(sweep_stamps.size());
  for (const std::int64_t t : sweep_stamps) target.T_corrected_odometry.push_back(backend->correction_at(t));
  const auto t0 = std::chrono::steady_clock::now();
  auto last_said = t0;
  const auto progress = [&](std::size_t done, std::size_t total) {
    const auto now = std::chrono::steady_clock::now();
    if (now - last_said < std::chrono::seconds(5)) return;
    last_said = now;
    const double s = std::chrono::duration<double>(now - t0).count();
    l.info("map: moving to the back end's estimate: {} of {} tiles, {:.0f} tiles/s, {:.0f} s to go", done, total,
           static_cast<double>(done) / s, static_cast<double>(total - done) * s / static_cast<double>(std::max<std::size_t>(1, done)));
  };
  // The tiles go into the back end's frame: where it put that frame on the Earth goes with them,
  // in the same index (none placed it: the origin stays).
  std::optional<pipeline::GeoFrame> origin;
  if (const auto placement = backend->placement()) {
    origin = placement->geo_frame();
    if (const auto before = map->origin()) {
      origin->sigma_m = before->sigma_m;
      origin->course_to_sensor_yaw_deg = before->course_to_sensor_yaw_deg;
    }
  }
  const auto report = map->correct(target, origin, progress);
  if (!report) {
    l.error("map: not moved to the back end's estimate (it stays as the odometry built it): {}", report.error().what);
    return;
  }
  const store::CorrectionReport& r = report.value();
  l.info("map: moved to the back end's estimate ({} loop closures): {} sweeps, {} points moved (at most {:.2f} m), {} dropped "
         "(their voxel held by an earlier sweep's point), {} tiles written, {} left empty, in {:.2f} s{}",
         backend->stats().loop_closures, r.sweeps_moved, r.points_moved, r.max_shift_m, r.points_dropped, r.tiles_written, r.tiles_removed,
         std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
         origin ? fmt::format("; origin {:.7f}, {:.7f}, {:.2f} m, x axis {:.2f} deg from east", origin->lat_deg, origin->lon_deg, origin->alt_m,
                              origin->heading_deg)
                : "");
}

}  // namespace pceslam::daemon
