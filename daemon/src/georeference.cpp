#include "pceslam/daemon/georeference.hpp"

namespace pceslam::daemon {

MapGeoreference::MapGeoreference(MapService& map, const pipeline::Backend* backend, spdlog::logger& log)
    : map_(map), backend_(backend), log_(log) {}

void MapGeoreference::add_fix(const drivers::GpsFix& fix) {
  if (!fit_) return;
  fit_->add_fix(fix.utc_ns.value_or(fix.stamp_ns), {fix.latitude_deg, fix.longitude_deg, fix.altitude_m.value_or(0.0)},
                fix.altitude_m.has_value(), fix.speed_mps, fix.course_deg);
}

void MapGeoreference::add_sweep(const pipeline::SweepResult& r) {
  if (!fit_) return;
  if (r.track == pipeline::Track::restarted) {
    place(true);
    fit_.reset();
    log_.warn("map: the track restarted, so the map is placed on the Earth only by the GPS fixes before sweep {}", r.index);
    return;
  }
  if (!r.registered) return;
  fit_->add_pose(r.stamp_ns, r.pose);
  place(false);
}

void MapGeoreference::place(bool last) {
  if (!fit_) return;
  if (last ? fit_->pairs() == fitted_pairs_ : fit_->pairs() < next_at_) return;
  next_at_ = fit_->pairs() + 30;
  auto g = fit_->solve(20, 50.0);
  // With the back end the map is placed by the graph's estimate of its keyframes, not by the
  // raw fixes: the lever arm, the fixes' slow bias and their heights are accounted for there.
  // The sensor's yaw against the GPS course (for a start from a fix) is the raw fixes' alone.
  const std::optional<pipeline::GeoFrame> graph = backend_ ? backend_->map_georeference() : std::nullopt;
  if (graph) {
    const auto course = g ? g->course_to_sensor_yaw_deg : std::nullopt;
    g = graph;
    g->course_to_sensor_yaw_deg = course;
  }
  if (!g) {
    if (!disagrees_ && fit_->pairs() >= 20 && fit_->span_m() >= 50.0) {
      disagrees_ = true;  // said once; the next fits may agree
      log_.warn("map: not placed on the Earth yet: {} GPS fixes over {:.0f} m disagree with the trajectory by more than 10 m", fit_->pairs(),
                fit_->span_m());
    }
    return;
  }
  const bool first = fitted_pairs_ == 0;
  fitted_pairs_ = fit_->pairs();
  if (const auto stored = map_.set_origin(*g, graph ? "pose_graph" : "fixes"); !stored) {
    log_.error("map: placing the map on the Earth failed (kept for the next save): {}", stored.error().what);
    return;
  }
  log_.log(first ? spdlog::level::info : spdlog::level::debug,
           "map: placed on the Earth from {} GPS fixes over {:.0f} m{}: origin {:.7f}, {:.7f}, {:.2f} m, x axis {:.2f} deg from east, "
           "residual {:.2f} m{}",
           fit_->pairs(), fit_->span_m(), graph ? " (through the pose graph)" : "", g->lat_deg, g->lon_deg, g->alt_m, g->heading_deg, g->sigma_m,
           g->course_to_sensor_yaw_deg ? fmt::format(", sensor {:.1f} deg from the course", *g->course_to_sensor_yaw_deg) : "");
  if (fit_->span_m() >= 2000.0) fit_.reset();
}

}  // namespace pceslam::daemon
