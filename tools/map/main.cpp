// pceslam-map: what is in a map directory, whether it is sound, and the whole map as one cloud
// or a top-down picture.
#include <CLI/CLI.hpp>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <iostream>

#include "pceslam/eval/geojson.hpp"
#include "pceslam/eval/trajectory.hpp"
#include "pceslam/pipeline/geo.hpp"
#include "pceslam/store/tile_store.hpp"
#include "render.hpp"

namespace fs = std::filesystem;
namespace pl = pceslam::pipeline;
namespace st = pceslam::store;
using Clock = std::chrono::steady_clock;

namespace {

/// The map directory: DIR itself, or DIR/map (pceslamd's default under a state directory).
fs::path map_directory(const fs::path& dir) {
  if (!fs::exists(dir / st::TileStore::kIndexName) && fs::exists(dir / "map" / st::TileStore::kIndexName)) return dir / "map";
  if (!fs::exists(dir / st::TileStore::kIndexName)) throw std::runtime_error(dir.string() + ": no map here (no index.txt)");
  return dir;
}

/// The store, opened read-only with the grid it was written with.
st::TileStore open_store(const fs::path& dir) {
  st::MapInfo any;
  any.tile_m = 0.0;
  return st::TileStore(dir, any, false);
}

struct Loaded {
  std::vector<Eigen::Vector3f> points;
  std::vector<std::uint8_t> intensity;
  std::size_t tiles = 0, damaged = 0;
  bool keyframes_damaged = false;
};

/// Every tile, with a progress line (rate and ETA) on a terminal; damaged ones reported, skipped.
Loaded load_all(const st::TileStore& store, bool quiet) {
  Loaded out;
  const bool tty = isatty(STDERR_FILENO) != 0;
  const auto t0 = Clock::now();
  const std::size_t total = store.entries().size();
  for (const auto& [key, entry] : store.entries()) {
    if (auto t = store.load(key)) {
      out.points.insert(out.points.end(), t->points.begin(), t->points.end());
      out.intensity.insert(out.intensity.end(), t->intensity.begin(), t->intensity.end());
      ++out.tiles;
    } else {
      ++out.damaged;
      std::fprintf(stderr, "%spceslam-map: tile (%d, %d) skipped: %s\n", tty ? "\r" : "", key.x, key.y, t.error().what.c_str());
    }
    const std::size_t done = out.tiles + out.damaged;
    if (!quiet && tty && (done % 20 == 0 || done == total)) {
      const double s = std::chrono::duration<double>(Clock::now() - t0).count();
      const double rate = static_cast<double>(done) / std::max(s, 1e-9);
      std::fprintf(stderr, "\rtile %zu / %zu  %.0f tiles/s  ETA %.0f s   ", done, total, rate, static_cast<double>(total - done) / rate);
    }
  }
  if (!quiet && tty) std::fputc('\n', stderr);
  std::vector<std::string> damaged;
  (void)store.keyframes(&damaged);
  for (const auto& why : damaged) {
    out.keyframes_damaged = true;
    std::fprintf(stderr, "pceslam-map: keyframes stored with the map cannot be read (a continued map closes no loop against them): %s\n", why.c_str());
  }
  return out;
}

void print_info(const st::TileStore& store, const Loaded& l) {
  const auto& info = store.info();
  std::printf("directory=%s\ntile_m=%g\nvoxel_m=%g\nframe=%s\n", store.directory().c_str(), info.tile_m, info.voxel_m, info.frame.c_str());
  if (const auto& g = info.origin) {
    std::printf("origin_lat_deg=%.9f\norigin_lon_deg=%.9f\norigin_alt_m=%.3f\norigin_heading_deg=%.4f\norigin_sigma_m=%.3f\n", g->lat_deg,
                g->lon_deg, g->alt_m, g->heading_deg, g->sigma_m);
    if (g->course_to_sensor_yaw_deg) std::printf("course_to_sensor_yaw_deg=%.2f\n", *g->course_to_sensor_yaw_deg);
    std::printf("origin_revision=%llu\norigin_source=%s\n", static_cast<unsigned long long>(info.origin_revision), info.origin_source.c_str());
  } else {
    std::printf("origin=none\n");
  }
  // The sweeps numbered, and how often the map was moved to the back end's estimate (0: never,
  // the points are where the odometry put them).
  std::printf("sweeps=%u\ncorrection_revision=%llu\n", info.sweeps, static_cast<unsigned long long>(info.correction_revision));
  // The back end's estimate a run that did not stop left, to apply at the next start in map mode
  // (0: none).
  std::printf("pending_sweeps=%zu\n", store.pending() ? store.pending()->target.size() : std::size_t{0});
  // The keyframes kept for loops, stored for a continued map's closures against them.
  std::printf("keyframes=%llu\nkeyframe_chunks=%zu\nkeyframes_damaged=%d\n", static_cast<unsigned long long>(store.keyframe_count()),
              store.keyframe_chunks(), l.keyframes_damaged ? 1 : 0);
  std::printf("tiles=%zu\ntiles_damaged=%zu\npoints=%zu\ndisk_bytes=%llu\n", l.tiles, l.damaged, l.points.size(),
              static_cast<unsigned long long>(store.disk_bytes()));
  if (!store.entries().empty()) {
    const auto lo = store.entries().begin()->first;
    int min_y = lo.y, max_y = lo.y, max_x = lo.x;
    for (const auto& [k, e] : store.entries()) {
      min_y = std::min(min_y, k.y);
      max_y = std::max(max_y, k.y);
      max_x = std::max(max_x, k.x);
    }
    std::printf("extent_m=%g %g %g %g\n", lo.x * info.tile_m, min_y * info.tile_m, (max_x + 1) * info.tile_m, (max_y + 1) * info.tile_m);
  }
}

/// The tiles' outlines (and `trajectory`, map frame, when given) on the Earth as GeoJSON, through
/// the map's origin. Throws std::runtime_error when GPS never placed the map.
void write_map_geojson(const fs::path& path, const st::TileStore& store, const std::string& trajectory) {
  const auto& origin = store.info().origin;
  if (!origin) throw std::runtime_error("--geojson " + path.string() + ": the map has no origin on the Earth (GPS never placed it: index \"origin none\")");
  const double m = store.info().tile_m;
  auto on_earth = [&](double x, double y, double z) {
    const pl::Geodetic g = pl::to_geodetic(*origin, Eigen::Vector3d(x, y, z));
    return std::array<double, 3>{g.lon_deg, g.lat_deg, g.alt_m};
  };
  pceslam::eval::GeoJsonFeature tiles{pceslam::eval::GeoJsonFeature::Kind::polygons, {}, {}};
  for (const auto& [key, entry] : store.entries()) {
    const double x0 = key.x * m, y0 = key.y * m;
    tiles.parts.push_back({on_earth(x0, y0, 0), on_earth(x0 + m, y0, 0), on_earth(x0 + m, y0 + m, 0), on_earth(x0, y0 + m, 0), on_earth(x0, y0, 0)});
  }
  tiles.properties = {{"name", pceslam::eval::json_string("pceslam map tiles")}, {"tiles", std::to_string(store.entries().size())},
                      {"tile_m", std::to_string(m)}};
  std::vector<pceslam::eval::GeoJsonFeature> features{tiles};
  if (!trajectory.empty()) {
    pceslam::eval::GeoJsonFeature line{pceslam::eval::GeoJsonFeature::Kind::line, {{}}, {{"name", pceslam::eval::json_string(trajectory)}}};
    for (const auto& s : pceslam::eval::read_trajectory(trajectory)) {
      const Eigen::Vector3d p = s.pose.translation();
      line.parts.front().push_back(on_earth(p.x(), p.y(), p.z()));
    }
    features.push_back(line);
  }
  pceslam::eval::write_geojson(path, features);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pceslam-map: a map directory written by pceslamd (index.txt and tiles/)"};
  app.require_subcommand(1);
  std::string dir, pcd, png, geojson, trajectory, colour = "height";
  double resolution = 0.0;
  bool quiet = false;
  auto* info = app.add_subcommand("info", "the map's grid, origin, tile and point counts, size on disk (key=value lines)");
  info->add_option("STATE_DIR", dir, "the map directory (or a state directory holding map/)")->required();
  auto* check = app.add_subcommand("check", "reads every tile and the stored keyframes; exit 1 when any is damaged or foreign");
  check->add_option("STATE_DIR", dir, "the map directory (or a state directory holding map/)")->required();
  auto* exp = app.add_subcommand("export", "the whole map as one PCD, a top-down PNG, or its tiles on the Earth as GeoJSON");
  exp->add_option("STATE_DIR", dir, "the map directory (or a state directory holding map/)")->required();
  exp->add_option("--pcd", pcd, "write every point (x y z intensity) to this binary PCD");
  exp->add_option("--png", png, "write a top-down image to this PNG");
  exp->add_option("--geojson", geojson, "write the tiles' outlines on the Earth (and --trajectory) as GeoJSON, for a GIS; needs the map's origin");
  exp->add_option("--trajectory", trajectory, "with --png: draw this trajectory (TUM or KITTI, the map frame) on it; with --geojson: add it")
      ->check(CLI::ExistingFile);
  exp->add_option("--colour", colour, "with --png: height (of the highest point per pixel) or intensity (mean)")
      ->check(CLI::IsMember({"height", "intensity"}))
      ->capture_default_str();
  exp->add_option("--resolution", resolution, "with --png: metres per pixel (default: the map's voxel, at most 4000 pixels across)")
      ->check(CLI::PositiveNumber);
  for (auto* c : {info, check, exp}) c->add_flag("--quiet", quiet, "no progress line");
  CLI11_PARSE(app, argc, argv);
  if (exp->parsed() && pcd.empty() && png.empty() && geojson.empty()) {
    std::cerr << "pceslam-map export: give --pcd FILE, --png FILE and/or --geojson FILE\n";
    return 2;
  }
  try {
    const st::TileStore store = open_store(map_directory(dir));
    const Loaded all = load_all(store, quiet);
    if (info->parsed() || check->parsed()) print_info(store, all);
    if (check->parsed()) return all.damaged == 0 && !all.keyframes_damaged ? 0 : 1;
    if (!pcd.empty()) {
      pl::Tile cloud;
      cloud.points = all.points;
      cloud.intensity = all.intensity;
      st::write_tile_pcd(pcd, cloud);
      std::printf("pcd=%s\npoints=%zu\n", pcd.c_str(), cloud.size());
    }
    if (!png.empty()) {
      std::vector<Eigen::Vector3d> traj;
      if (!trajectory.empty()) {
        for (const auto& s : pceslam::eval::read_trajectory(trajectory)) traj.push_back(s.pose.translation());
      }
      pceslam::mapcli::RenderOptions ro;
      ro.colour = colour;
      // One pixel per map voxel by default (finer leaves gaps between the points), at most 4000 wide.
      ro.metres_per_pixel = resolution > 0 ? resolution : store.info().voxel_m;
      const auto st = pceslam::mapcli::render_png(png, all.points, all.intensity, traj, ro);
      std::printf("png=%s\nwidth=%d\nheight=%d\nmetres_per_pixel=%.3f\ncells=%zu\n", png.c_str(), st.width, st.height, st.metres_per_pixel,
                  st.cells);
    }
    if (!geojson.empty()) {
      write_map_geojson(geojson, store, trajectory);
      std::printf("geojson=%s\ntiles=%zu\n", geojson.c_str(), store.entries().size());
    }
    return all.damaged == 0 ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "pceslam-map: " << e.what() << "\n";
    return 1;
  }
}
