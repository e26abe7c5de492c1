// The map on disk: the store (atomic writes, exact read-back, damaged and foreign files and
// indexes, the origin, a full disk), and drives out of the RAM radius and back through the local
// map with the store behind it. The tiles in RAM themselves: tests/pipeline/test_tiles.cpp.
#include <catch2/catch.hpp>

#include <filesystem>
#include <optional>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include "pceslam/pipeline/local_map.hpp"
#include "pceslam/pipeline/tiled_map.hpp"
#include "pceslam/store/tile_store.hpp"
#include "pceslam/drivers/files.hpp"
#include "index_edit.hpp"
#include "support/small_disk.hpp"
#include "support/support.hpp"

namespace pl = pceslam::pipeline;
namespace st = pceslam::store;
namespace fs = std::filesystem;
using Eigen::Vector3d;
using pceslam::test::random_points;
using Eigen::Vector3f;

namespace {


/// The same tile; a tile made without sweeps reads back with every point's sweep unknown.
bool same_tile(const pl::Tile& a, const pl::Tile& b) {
  const auto sweeps = [](const pl::Tile& t) { return t.sweep.empty() ? std::vector<std::uint32_t>(t.size(), pl::kNoSweep) : t.sweep; };
  return a.key == b.key && a.version == b.version && a.points == b.points && a.intensity == b.intensity && sweeps(a) == sweeps(b);
}

/// A backend on a TileStore that saves at once, remembering every tile it was handed.
struct StoreBackend final : pl::TileBackend {
  explicit StoreBackend(const fs::path& dir) : store(dir, st::MapInfo{}, true) {}
  bool has(pl::TileKey k) override { return store.contains(k); }
  std::optional<pl::Tile> fetch(pl::TileKey k) override {
    ++fetched;
    auto t = store.load(k);
    if (!t) return std::nullopt;
    return std::move(t).value();
  }
  void changed(std::vector<std::shared_ptr<const pl::Tile>> tiles, std::vector<pl::TileKey> evicted) override {
    store.save(tiles);
    for (const auto& t : tiles) written[t->key] = t;
    evictions += evicted.size();
  }
  st::TileStore store;
  std::map<pl::TileKey, std::shared_ptr<const pl::Tile>> written;
  std::size_t fetched = 0, evictions = 0;
};

}  // namespace

TEST_CASE("the tile store writes atomically, reads back exactly and refuses what is not its map", "[tiles][store]") {
  const fs::path dir = pceslam::test::scratch_dir("tile-store");
  pl::TiledMap map(0.2, 50.0);
  const pl::Tile in = random_points(5000, 90, 5);
  map.insert(in.points, in.intensity);
  const auto tiles = map.take_changed();
  {
    st::TileStore store(dir, {}, true);
    CHECK(store.save(tiles) == tiles.size());
    CHECK(store.save(tiles) == 0);  // nothing newer
  }
  // An optional: the crash section lets it go, as a process that dies lets go of its lock.
  std::optional<st::TileStore> store(std::in_place, dir, st::MapInfo{}, true);
  REQUIRE(store->entries().size() == tiles.size());
  for (const auto& t : tiles) {
    const auto back = store->load(t->key);
    REQUIRE(back);
    CHECK(same_tile(*back, *t));
  }
  SECTION("a new version replaces the old file only once the index names it") {
    map.insert({{1.01F, 1.01F, 7}, {-88, -88, 1}}, {200, 201});
    const auto newer = map.take_changed();
    REQUIRE(newer.size() == 2);
    const std::string old_file = store->entries().at(newer[0]->key).file;
    CHECK(store->save(newer) == 2);
    CHECK_FALSE(fs::exists(dir / old_file));
    st::TileStore again(dir, {}, false);
    for (const auto& t : newer) CHECK(same_tile(*again.load(t->key), *t));
  }
  SECTION("a damaged tile is reported and skipped") {
    const auto& e = store->entries().begin()->second;
    pceslam::test::overwrite_byte(dir / e.file, -3, '\x7f');
    const auto damaged = store->load(e.key);
    CHECK_FALSE(damaged);
    CHECK_THAT(damaged.error().what, Catch::Contains("checksum"));
    fs::remove(dir / e.file);
    CHECK_FALSE(store->load(e.key));
  }
  SECTION("a foreign tile file under the right name is refused") {
    const auto& e = store->entries().begin()->second;
    pl::Tile other = random_points(10, 1000, 9);
    st::write_tile_pcd(dir / e.file, other);
    CHECK_FALSE(store->load(e.key));
  }
  SECTION("files a crash left behind are removed; a damaged or foreign index stops the open") {
    store.reset();
    std::ofstream(dir / "tiles" / "5_5_v3.pcd") << "half a file";
    std::ofstream(dir / "index.txt.tmp") << "half an index";
    std::ofstream(dir / "tiles" / "notes.txt") << "not ours: left alone";
    st::TileStore reopened(dir, {}, true);
    CHECK(reopened.orphans_removed() == 1);
    CHECK_FALSE(fs::exists(dir / "tiles" / "5_5_v3.pcd"));
    CHECK(fs::exists(dir / "tiles" / "notes.txt"));
    st::MapInfo coarse;
    coarse.tile_m = 100;
    CHECK_THROWS_WITH(st::TileStore(dir, coarse, false), Catch::Contains("tile_m"));
    pceslam::test::overwrite_byte(dir / "index.txt", 40, '9');
    CHECK_THROWS_WITH(st::TileStore(dir, {}, false), Catch::Contains("index.txt:") && Catch::Contains("damaged"));
    std::ofstream(dir / "index.txt") << "# some other program's index\n";
    CHECK_THROWS_WITH(st::TileStore(dir, {}, false), Catch::Contains("not a complete pceslam map index"));
  }
}

TEST_CASE("a drive beyond the RAM radius and back reloads the tiles it wrote", "[tiles][map]") {
  const fs::path dir = pceslam::test::scratch_dir("tile-drive");
  StoreBackend backend(dir);
  pl::MappingConfig mc;
  mc.async_search = false;
  mc.voxel_m = 0.5;
  pl::LocalMap map(mc, &backend);
  // Walls along a 700 m road (both sides of x = 0: the tiles' keys change sign), out and back.
  auto walls_at = [](double x) {
    std::vector<Vector3f> pts;
    for (int i = 0; i < 40; ++i) {
      for (const float y : {-8.0F, 9.0F}) pts.emplace_back(static_cast<float>(x) + 0.25F * static_cast<float>(i), y, 0.3F * static_cast<float>(i % 10));
    }
    return pts;
  };
  std::size_t most_tiles = 0;
  for (int k = 0; k <= 350; ++k) {
    const double x = -100.0 + 2.0 * k;
    const auto pts = walls_at(x);
    map.update(pts, Vector3d(x, 0, 0), std::vector<std::uint8_t>(pts.size(), static_cast<std::uint8_t>(k % 256)));
    most_tiles = std::max(most_tiles, map.tile_keys().size());
  }
  // Memory is bounded: the tiles within 150 m of a point on the road (7 x 2 at most here).
  CHECK(most_tiles <= 16);
  CHECK(backend.evictions > 0);
  REQUIRE(backend.written.count({-2, 0}) == 1);  // the road's first tile left RAM (and was written)
  CHECK_FALSE(map.tile({-2, 0}));
  for (int k = 350; k >= 0; --k) map.update({}, Vector3d(-100.0 + 2.0 * k, 0, 0));
  // Back at the start: every tile around it came back from disk as it was written.
  CHECK(backend.fetched > 0);
  std::size_t checked = 0;
  for (const auto& key : map.tile_keys()) {
    const auto t = map.tile(key);
    REQUIRE(t);
    REQUIRE(backend.written.count(key) == 1);
    CHECK(same_tile(*t, *backend.written.at(key)));
    ++checked;
  }
  CHECK(checked >= 4);
}

TEST_CASE("points beyond the RAM radius are not mapped, and a stored tile is loaded before points go into it",
          "[tiles][map]") {
  const fs::path dir = pceslam::test::scratch_dir("tile-admit");
  pl::MappingConfig mc;
  mc.async_search = false;
  mc.voxel_m = 0.5;
  mc.tile_m = 50.0;
  mc.local_radius_m = 80.0;
  mc.ram_radius_m = 150.0;
  mc.downsample_every = 1000;  // no exchange during the test: only the admission is at work
  // A stored tile at (2, 0), 100-150 m east, with 20 points at version 9.
  pl::Tile stored;
  stored.key = {2, 0};
  stored.version = 9;
  for (int i = 0; i < 20; ++i) {
    stored.points.emplace_back(101.0F + static_cast<float>(i), 10.0F, 1.0F);
    stored.intensity.push_back(7);
  }
  {
    st::TileStore store(dir, st::MapInfo{}, true);
    store.save({std::make_shared<const pl::Tile>(stored)});
  }
  StoreBackend backend(dir);
  pl::LocalMap map(mc, &backend);
  const std::vector<Vector3f> far = {{400.0F, 3.0F, 1.0F}, {-300.0F, 0.0F, 0.0F}};    // tiles 200+ m away
  const std::vector<Vector3f> into_stored = {{120.5F, 20.5F, 2.0F}, {130.5F, 30.5F, 2.0F}};  // tile (2, 0)
  std::vector<Vector3f> pts = far;
  pts.insert(pts.end(), into_stored.begin(), into_stored.end());
  pts.emplace_back(1.0F, 1.0F, 0.0F);
  map.update(pts, Vector3d(0, 0, 0), std::vector<std::uint8_t>(pts.size(), 3));
  map.update({}, Vector3d(0, 0, 0));
  const auto keys = map.tile_keys();
  CHECK(keys == std::vector<pl::TileKey>{{0, 0}, {2, 0}});  // nothing begun 200 m out
  CHECK(backend.fetched == 1);
  const auto t = map.tile({2, 0});
  REQUIRE(t);
  CHECK(t->size() == 22);     // the stored 20 and the 2 new
  CHECK(t->version == 10);    // above the stored version: it replaces it when handed over
  CHECK(std::count(t->intensity.begin(), t->intensity.end(), 7) == 20);
}

TEST_CASE("the index keeps where GPS placed the map, to the last digit", "[tiles][store]") {
  const fs::path dir = pceslam::test::scratch_dir("tile-origin");
  pl::GeoFrame g;
  g.lat_deg = -33.856784123456789;
  g.lon_deg = 151.215296987654321;
  g.alt_m = 38.125;
  g.heading_deg = -123.456789;
  g.sigma_m = 1.25;
  {
    st::TileStore store(dir, st::MapInfo{}, true);
    CHECK_FALSE(store.info().origin);
    store.set_origin(g, true);
  }
  st::TileStore again(dir, st::MapInfo{}, false);
  REQUIRE(again.info().origin);
  const pl::GeoFrame& r = *again.info().origin;
  CHECK(r.lat_deg == g.lat_deg);
  CHECK(r.lon_deg == g.lon_deg);
  CHECK(r.alt_m == g.alt_m);
  CHECK(r.heading_deg == g.heading_deg);
  CHECK(r.sigma_m == g.sigma_m);
  CHECK_FALSE(r.course_to_sensor_yaw_deg);
  CHECK(again.info().origin_revision == 1);
  CHECK(again.info().origin_source == "fixes");
  {
    // Refined (by the pose graph): the next revision of the origin.
    st::TileStore store(dir, st::MapInfo{}, true);
    g.course_to_sensor_yaw_deg = 91.5;
    store.set_origin(g, true, "pose_graph");
  }
  st::TileStore third(dir, st::MapInfo{}, false);
  REQUIRE(third.info().origin);
  REQUIRE(third.info().origin->course_to_sensor_yaw_deg);
  CHECK(*third.info().origin->course_to_sensor_yaw_deg == 91.5);
  CHECK(third.info().origin_revision == 2);
  CHECK(third.info().origin_source == "pose_graph");
}

namespace {

/// Tile (x, 0) of the default 50 m grid at `version`, `n` points inside it (16 bytes each on disk).
std::shared_ptr<const pl::Tile> tile_at(std::int32_t x, std::uint64_t version, std::size_t n) {
  std::mt19937 rng(static_cast<std::uint32_t>(x * 1000 + static_cast<std::int32_t>(version)));
  std::uniform_real_distribution<float> u(0.5F, 49.5F);
  pl::Tile t;
  t.key = {x, 0};
  t.version = version;
  for (std::size_t i = 0; i < n; ++i) {
    t.points.emplace_back(static_cast<float>(x) * 50.0F + u(rng), u(rng), u(rng) - 10.0F);
    t.intensity.push_back(static_cast<std::uint8_t>(i % 256));
  }
  return std::make_shared<const pl::Tile>(std::move(t));
}

std::size_t files_in(const fs::path& dir) {
  return static_cast<std::size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

}  // namespace

TEST_CASE("a full disk is an error from the tile store, never a signal: what fits is kept and the map stays whole",
          "[tiles][store][disk]") {
  const fs::path dir = pceslam::test::scratch_dir("tile-store-full");
  pceslam::test::SmallDisk disk(dir / "disk", 512 * 1024);
  if (!disk.mounted()) {
    WARN("not run: " << disk.why_not());
    return;
  }
  const fs::path map_dir = disk.dir() / "map";
  // Ten tiles of 40 kB (2000 points of 20 bytes) into 512 kB, with room for about six once 250 kB are taken.
  std::vector<std::shared_ptr<const pl::Tile>> tiles;
  for (std::int32_t x = 0; x < 10; ++x) tiles.push_back(tile_at(x, 1, 2000));
  st::TileStore store(map_dir, {}, true);
  disk.fill(260 * 1024);
  INFO("free before: " << disk.free_bytes());

  SECTION("save() throws ENOSPC naming the file, and leaves only what the index names") {
    try {
      (void)store.save(tiles);
      FAIL("save on a full disk did not fail");
    } catch (const std::system_error& e) {
      CHECK(pceslam::drivers::is_disk_full(e.code()));
      CHECK_THAT(e.what(), Catch::Contains(".pcd.tmp") && Catch::Contains("bytes written"));
    }
    CHECK(store.entries().empty());
    CHECK(files_in(map_dir / "tiles") == 0);  // the files it wrote are removed, the torn one too
  }
  SECTION("write_files() with a failure slot keeps what fits; commit() names it; the rest fits once space returns") {
    std::exception_ptr failure;
    const auto written = store.write_files(tiles, &failure);
    REQUIRE(failure);
    CHECK_THROWS_AS(std::rethrow_exception(failure), std::system_error);
    CHECK(written.size() >= 3);
    CHECK(written.size() < tiles.size());
    store.commit(written);
    CHECK(files_in(map_dir / "tiles") == written.size());  // no torn file beside them
    {
      const st::TileStore back(map_dir, {}, false);
      REQUIRE(back.entries().size() == written.size());
      for (const auto& e : written) {
        const auto t = back.load(e.key);
        REQUIRE(t);
        CHECK(same_tile(*t, *tiles[static_cast<std::size_t>(e.key.x)]));
      }
    }
    disk.unfill();
    CHECK(store.save(tiles) == tiles.size() - written.size());
    const st::TileStore back(map_dir, {}, false);
    CHECK(back.entries().size() == tiles.size());
    for (const auto& t : tiles) CHECK(back.load(t->key));
  }
  SECTION("an index that cannot be written leaves the store as it was, with the tiles' files removed") {
    CHECK(store.save({tiles[0]}) == 1);
    const auto before = store.entries();
    const auto files = store.write_files({tiles[1], tile_at(0, 2, 2000)});
    REQUIRE(files.size() == 2);
    disk.fill(0);
    CHECK_THROWS_AS(store.commit(files), std::system_error);
    CHECK(store.entries().size() == before.size());
    CHECK(store.entries().at({0, 0}).file == before.at({0, 0}).file);
    CHECK(files_in(map_dir / "tiles") == 1);
    disk.unfill();
    const st::TileStore back(map_dir, {}, false);
    REQUIRE(back.entries().size() == 1);
    CHECK(same_tile(*back.load(pl::TileKey{0, 0}), *tiles[0]));
  }
}

TEST_CASE("an index that names a file outside its tile's own name is refused, however well sealed", "[tiles][store]") {
  const fs::path dir = pceslam::test::scratch_dir("tile-store-path");
  {
    st::TileStore store(dir / "map", {}, true);
    CHECK(store.save({tile_at(0, 1, 10)}) == 1);
  }
  std::ofstream(dir / "precious.txt") << "not the map's";
  // The same index with the tile's file pointing out of the map, sealed again as the store does.
  pceslam::test::edit_index(dir / "map", "tiles/0_0_v1.pcd", "../../precious.txt");
  CHECK_THROWS_WITH(st::TileStore(dir / "map", {}, true),
                    Catch::Contains("index.txt:6:") && Catch::Contains("\"../../precious.txt\" is not tiles/0_0_v1.pcd"));
  CHECK(fs::exists(dir / "precious.txt"));
}
