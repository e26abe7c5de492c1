#include "pceslam/run/geo_outputs.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include "pceslam/eval/geojson.hpp"
#include "pceslam/plot/image.hpp"

namespace pceslam::run {
namespace pl = pceslam::pipeline;
namespace drv = pceslam::drivers;

namespace {

/// The ENU frame's origin as a GeoFrame without heading (pipeline::to_map / to_geodetic).
pl::GeoFrame enu_frame(const pl::Geodetic& g) { return pl::GeoFrame{g.lat_deg, g.lon_deg, g.alt_m, 0.0, 0.0, std::nullopt}; }

/// The fixes with a height, one per epoch, in the ENU frame at `to`.
eval::Trajectory fixes_enu(const std::vector<drv::GpsFix>& fixes, const pl::Geodetic& to) {
  eval::Trajectory out;
  std::optional<std::int64_t> last;
  for (const drv::GpsFix& f : fixes) {
    if (!f.altitude_m) continue;
    const std::int64_t t = f.utc_ns.value_or(f.stamp_ns);
    if (last == t) continue;  // the VLP-16 repeats the last sentence until the next
    last = t;
    eval::Stamped s;
    s.t = static_cast<double>(t) * 1e-9;
    s.pose.translation() = pl::to_map(enu_frame(to), pl::Geodetic{f.latitude_deg, f.longitude_deg, *f.altitude_m});
    out.push_back(s);
  }
  return out;
}

void write_geojson(const std::string& path, const eval::Trajectory& fused_enu, const eval::Trajectory& gps_enu, const pl::Geodetic& to) {
  auto geodetic = [&](const eval::Trajectory& t) {
    std::vector<std::array<double, 3>> out;
    out.reserve(t.size());
    for (const auto& s : t) {
      const pl::Geodetic g = pl::to_geodetic(enu_frame(to), s.pose.translation());
      out.push_back({g.lon_deg, g.lat_deg, g.alt_m});
    }
    return out;
  };
  char times[96];
  std::snprintf(times, sizeof times, "%.3f", fused_enu.empty() ? 0.0 : fused_enu.front().t);
  const std::string start = times;
  std::snprintf(times, sizeof times, "%.3f", fused_enu.empty() ? 0.0 : fused_enu.back().t);
  eval::GeoJsonFeature trajectory{eval::GeoJsonFeature::Kind::line, {geodetic(fused_enu)},
                                  {{"name", eval::json_string("pceslam fused trajectory")}, {"poses", std::to_string(fused_enu.size())},
                                   {"start_utc_s", start}, {"end_utc_s", times}}};
  eval::GeoJsonFeature fixes{eval::GeoJsonFeature::Kind::points, {geodetic(gps_enu)},
                             {{"name", eval::json_string("GPS fixes")}, {"fixes", std::to_string(gps_enu.size())}}};
  eval::write_geojson(path, {trajectory, fixes});
}

void write_png(const std::string& path, const eval::Trajectory& fused, const eval::Trajectory& odometry, const eval::Trajectory& gps,
               const std::vector<Eigen::Vector3d>& map) {
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  for (const auto* t : {&fused, &odometry, &gps}) {
    for (const auto& s : *t) {
      x0 = std::min(x0, s.pose.translation().x());
      y0 = std::min(y0, s.pose.translation().y());
      x1 = std::max(x1, s.pose.translation().x());
      y1 = std::max(y1, s.pose.translation().y());
    }
  }
  x0 -= 20, y0 -= 20, x1 += 20, y1 += 20;
  const plot::View view(x0, y0, x1, y1, 1400, 30);
  plot::Image img(view.width(), view.height());
  for (const auto& p : map) {
    if (p.x() < x0 || p.x() > x1 || p.y() < y0 || p.y() > y1) continue;
    img.blend(static_cast<int>(view.px(p.x())), static_cast<int>(view.py(p.y())), plot::Rgb{120, 120, 120}, 0.25);
  }
  auto path_line = [&](const eval::Trajectory& t, plot::Rgb c, double w) {
    for (std::size_t i = 1; i < t.size(); ++i) {
      const Eigen::Vector3d p = t[i - 1].pose.translation(), q = t[i].pose.translation();
      img.line(view.px(p.x()), view.py(p.y()), view.px(q.x()), view.py(q.y()), c, w);
    }
  };
  path_line(odometry, plot::kBlack, 1.5);
  for (const auto& s : gps) img.disc(view.px(s.pose.translation().x()), view.py(s.pose.translation().y()), 2.5, plot::kBlue);
  path_line(fused, plot::kRed, 2.0);
  img.save_png(path);
}

}  // namespace

std::optional<LivePose> live_pose(double t, const pl::Correction& c, const pl::Pose& T_map_sensor) {
  if (!c.placement) return std::nullopt;
  return LivePose{t, c.placement->origin, c.placement->T_enu_map * c.T_fused_odometry * T_map_sensor};
}

void write_geo_outputs(const GeoOutputs& out, const std::optional<pl::Placement>& placement, const eval::Trajectory& odometry,
                       const eval::Trajectory& fused, const std::vector<drv::GpsFix>& fixes, const std::vector<Eigen::Vector3f>& map,
                       const std::vector<LivePose>& live) {
  if (!out.any()) return;
  const std::string first = !out.enu_tum.empty() ? "--out-enu " + out.enu_tum : !out.geojson.empty() ? "--geo " + out.geojson
                          : !out.png.empty()     ? "--plot-enu " + out.png   : !out.live_tum.empty() ? "--out-live-enu " + out.live_tum
                                                                             : "--out-gps " + out.gps_tum;
  if (!placement && !(out.origin && out.enu_tum.empty() && out.geojson.empty() && out.png.empty() && out.live_tum.empty())) {
    throw std::runtime_error(first + ": not written, the fixes did not place the map on the Earth (none usable, or a baseline under gps.min_span_m)" +
                             (out.origin ? "" : "; --out-gps alone needs --enu-origin"));
  }
  pl::Geodetic to;
  if (out.origin) to = *out.origin;
  else {
    const pl::GeoFrame g = placement->geo_frame();
    to = {g.lat_deg, g.lon_deg, g.alt_m};
  }
  const eval::Trajectory gps = fixes_enu(fixes, to);
  if (!out.gps_tum.empty()) eval::write_tum(out.gps_tum, gps);
  if (!placement) return;
  const pl::Pose T_to_map = pl::enu_to_enu(placement->origin, to) * placement->T_enu_map;
  auto placed = [&](eval::Trajectory t) {
    for (auto& s : t) s.pose = T_to_map * s.pose;
    return t;
  };
  const eval::Trajectory fused_enu = placed(fused);
  if (!out.enu_tum.empty()) eval::write_tum(out.enu_tum, fused_enu);
  if (!out.live_tum.empty()) {
    // From the sweep the map was first placed at on: the poses before it were published without.
    eval::Trajectory t;
    t.reserve(live.size());
    for (const LivePose& p : live) t.push_back({p.t, pl::enu_to_enu(p.origin, to) * p.T_enu_sensor});
    eval::write_tum(out.live_tum, t);
  }
  if (!out.geojson.empty()) write_geojson(out.geojson, fused_enu, gps, to);
  if (!out.png.empty()) {
    std::vector<Eigen::Vector3d> m;
    m.reserve(map.size());
    for (const auto& p : map) m.push_back(T_to_map * p.cast<double>());
    write_png(out.png, fused_enu, placed(odometry), gps, m);
  }
}

}  // namespace pceslam::run
