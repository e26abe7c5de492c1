// pceslam-map on a map directory built here: info, check, export to PCD and PNG.
#include <catch2/catch.hpp>

#include <fstream>
#include <regex>

#include <nlohmann/json.hpp>

#include "pceslam/pipeline/tiled_map.hpp"
#include "pceslam/store/tile_store.hpp"
#include "support/support.hpp"

namespace pl = pceslam::pipeline;
namespace st = pceslam::store;
namespace fs = std::filesystem;

namespace {

const std::string kMap = PCESLAM_BINARY_DIR "/tools/map/pceslam-map";

/// A map of 40 x 30 m of ground at 0.5 m (heights rising to the east) with intensities, across
/// four tiles on both sides of the origin.
std::vector<std::shared_ptr<const pl::Tile>> build_map(const fs::path& dir) {
  pl::TiledMap map(0.5, 50.0);
  std::vector<Eigen::Vector3f> pts;
  std::vector<std::uint8_t> intensity;
  for (int i = 0; i < 80; ++i) {
    for (int j = 0; j < 60; ++j) {
      pts.emplace_back(-20.0F + 0.5F * static_cast<float>(i) + 0.25F, -15.0F + 0.5F * static_cast<float>(j) + 0.25F, 0.05F * static_cast<float>(i));
      intensity.push_back(static_cast<std::uint8_t>((i * 3 + j) % 256));
    }
  }
  map.insert(pts, intensity);
  auto tiles = map.take_changed();
  st::TileStore store(dir, {}, true);
  store.save(tiles);
  return tiles;
}

std::string value(const std::string& out, const std::string& key) {
  std::smatch m;
  if (std::regex_search(out, m, std::regex("(^|\\n)" + key + "=([^\\n]*)"))) return m[2];
  return "";
}

}  // namespace

TEST_CASE("pceslam-map info, check and export read what the store wrote", "[map][cli]") {
  const fs::path dir = pceslam::test::scratch_dir("map-cli");
  const auto tiles = build_map(dir / "map");
  std::size_t points = 0;
  for (const auto& t : tiles) points += t->size();
  REQUIRE(points == 4800);
  REQUIRE(tiles.size() == 4);

  // A state directory holding map/ is found as well as the map directory itself.
  const auto info = pceslam::test::run_command(kMap + " info " + dir.string() + " 2>&1");
  INFO(info.out);
  REQUIRE(info.status == 0);
  CHECK(value(info.out, "tiles") == "4");
  CHECK(value(info.out, "points") == "4800");
  CHECK(value(info.out, "tile_m") == "50");
  CHECK(value(info.out, "origin") == "none");  // never placed on the Earth: no GPS here
  CHECK(value(info.out, "extent_m") == "-50 -50 50 50");

  const auto exp = pceslam::test::run_command(kMap + " export " + (dir / "map").string() + " --pcd " + (dir / "all.pcd").string() +
                                              " --png " + (dir / "top.png").string() + " 2>&1");
  INFO(exp.out);
  REQUIRE(exp.status == 0);
  const pl::Tile all = st::read_tile_pcd(dir / "all.pcd");
  REQUIRE(all.size() == points);
  std::size_t k = 0;
  for (const auto& t : [&] {
         auto sorted = tiles;
         std::sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) { return a->key < b->key; });
         return sorted;
       }()) {
    for (std::size_t i = 0; i < t->size(); ++i, ++k) {
      CHECK(all.points[k] == t->points[i]);
      CHECK(all.intensity[k] == t->intensity[i]);
    }
  }
  // One pixel per 0.5 m voxel plus 20-pixel margins, every cell of ground filled.
  CHECK(value(exp.out, "width") == "119");  // 39.5 m between the outermost points
  CHECK(value(exp.out, "height") == "99");
  CHECK(value(exp.out, "cells") == "4800");
  std::ifstream png(dir / "top.png", std::ios::binary);
  char magic[8] = {};
  png.read(magic, 8);
  CHECK(std::string(magic + 1, 3) == "PNG");

  // A trajectory drawn on the intensity image.
  std::ofstream(dir / "traj.tum") << "0 -10 0 0 0 0 0 1\n1 10 5 0 0 0 0 1\n";
  const auto traj = pceslam::test::run_command(kMap + " export " + dir.string() + " --png " + (dir / "int.png").string() +
                                               " --colour intensity --trajectory " + (dir / "traj.tum").string() + " --quiet 2>&1");
  INFO(traj.out);
  CHECK(traj.status == 0);
  CHECK(fs::file_size(dir / "int.png") > 1000);

  SECTION("a damaged tile is named; check and export say so with exit code 1") {
    const st::TileStore store(dir / "map", {}, false);
    const auto& e = store.entries().begin()->second;
    {
      std::fstream f(dir / "map" / e.file, std::ios::in | std::ios::out | std::ios::binary);
      f.seekp(-1, std::ios::end);
      f.put('\x55');
    }
    const auto check = pceslam::test::run_command(kMap + " check " + dir.string() + " 2>&1");
    INFO(check.out);
    CHECK(check.status == 1);
    CHECK(check.out.find("tile (" + std::to_string(e.key.x) + ", " + std::to_string(e.key.y) + ") skipped: ") != std::string::npos);
    CHECK(value(check.out, "tiles_damaged") == "1");
    CHECK(value(check.out, "tiles") == "3");
  }
  SECTION("usage errors") {
    CHECK(pceslam::test::run_command(kMap + " export " + dir.string() + " 2>&1").status == 2);
    const auto none = pceslam::test::run_command(kMap + " info " + (dir / "nothing").string() + " 2>&1");
    CHECK(none.status == 1);
    CHECK(none.out.find("no map here") != std::string::npos);
  }
}

TEST_CASE("pceslam-map export --geojson: the tiles' outlines and a trajectory on the Earth, through the map's origin", "[map][cli]") {
  const fs::path dir = pceslam::test::scratch_dir("map-geojson");
  build_map(dir / "map");
  std::ofstream(dir / "traj.tum") << "0 0 0 0 0 0 0 1\n1 100 0 0 0 0 0 1\n";
  const std::string cmd = kMap + " export " + (dir / "map").string() + " --geojson " + (dir / "map.geojson").string() + " --trajectory " +
                          (dir / "traj.tum").string() + " --quiet 2>&1";
  const auto none = pceslam::test::run_command(cmd);
  INFO(none.out);
  CHECK(none.status == 1);
  CHECK(none.out.find("the map has no origin on the Earth") != std::string::npos);

  pl::GeoFrame origin;
  origin.lat_deg = 48.137154;
  origin.lon_deg = 11.576124;
  origin.alt_m = 520.0;
  origin.heading_deg = 90.0;  // the map's x axis points north
  {
    st::TileStore store(dir / "map", {}, true);
    store.set_origin(origin, true);
  }
  const auto out = pceslam::test::run_command(cmd);
  INFO(out.out);
  REQUIRE(out.status == 0);
  CHECK(value(out.out, "tiles") == "4");
  std::ifstream in(dir / "map.geojson");
  const auto j = nlohmann::json::parse(in);
  REQUIRE(j["type"] == "FeatureCollection");
  REQUIRE(j["features"].size() == 2);
  const auto& tiles = j["features"][0];
  CHECK(tiles["geometry"]["type"] == "MultiPolygon");
  REQUIRE(tiles["geometry"]["coordinates"].size() == 4);
  for (const auto& poly : tiles["geometry"]["coordinates"]) {
    REQUIRE(poly.size() == 1);
    REQUIRE(poly[0].size() == 5);
    CHECK(poly[0][0] == poly[0][4]);  // closed
  }
  // The trajectory: from the origin 100 m along the map's x axis, which is north.
  const auto& line = j["features"][1]["geometry"];
  CHECK(line["type"] == "LineString");
  REQUIRE(line["coordinates"].size() == 2);
  const double lon0 = line["coordinates"][0][0];
  const double lat0 = line["coordinates"][0][1];
  const double lon1 = line["coordinates"][1][0];
  const double lat1 = line["coordinates"][1][1];
  CHECK(lon0 == Approx(origin.lon_deg).margin(1e-9));
  CHECK(lat0 == Approx(origin.lat_deg).margin(1e-9));
  CHECK((lat1 - lat0) * 111'250.0 == Approx(100.0).margin(0.5));  // a degree of latitude at 48 N is 111.25 km
  CHECK(lon1 == Approx(lon0).margin(1e-7));
}
