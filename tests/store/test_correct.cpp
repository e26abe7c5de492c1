// The map moved to the back end's estimate (TileStore::correct): each sweep's points where its
// correction puts them, into the tiles they then fall in, one per voxel, written so that a crash
// at any moment leaves the map as it was or as it became.
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <thread>

#include <Eigen/Geometry>

#include "pceslam/drivers/files.hpp"
#include "pceslam/pipeline/tiled_map.hpp"
#include "pceslam/store/tile_store.hpp"
#include "index_edit.hpp"
#include "support/small_disk.hpp"
#include "support/support.hpp"

namespace pl = pceslam::pipeline;
namespace st = pceslam::store;
namespace fs = std::filesystem;
using Eigen::Vector3f;
using pceslam::test::edit_index;

namespace {

constexpr double kTile_m = 10.0;
constexpr double kVoxel_m = 0.5;

st::MapInfo grid() {
  st::MapInfo info;
  info.tile_m = kTile_m;
  info.voxel_m = kVoxel_m;
  return info;
}

/// A yaw about z by `deg` and a shift.
pl::Pose pose(double x, double y, double z, double yaw_deg) {
  pl::Pose T = pl::Pose::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

/// Every stored point by its sweep and position (rounded to 0.1 mm), with its intensity.
using Points = std::multimap<std::uint32_t, std::pair<std::array<long, 3>, int>>;
Points stored_points(const st::TileStore& store) {
  Points out;
  for (const auto& [key, e] : store.entries()) {
    const auto t = store.load(key);
    REQUIRE(t);
    const pl::Tile& tile = t.value();
    REQUIRE(tile.sweep.size() == tile.size());
    for (std::size_t i = 0; i < tile.size(); ++i) {
      const Eigen::Vector3d q = tile.points[i].cast<double>() * 1e4;
      const std::array<long, 3> p{std::lround(q.x()), std::lround(q.y()), std::lround(q.z())};
      out.emplace(tile.sweep[i], std::make_pair(p, int{tile.intensity[i]}));
    }
  }
  return out;
}

/// A map of `sweeps` sweeps along x, each adding a row of points 1 m apart over `length_m`
/// (one per voxel), at its own height, through the tiled map as the odometry fills it.
void build_map(const fs::path& dir, std::uint32_t sweeps, double length_m) {
  st::TileStore store(dir, grid(), true);
  pl::TiledMap map(kVoxel_m, kTile_m);
  for (std::uint32_t s = 0; s < sweeps; ++s) {
    std::vector<Vector3f> pts;
    std::vector<std::uint8_t> intensity;
    for (double x = 0.25; x < length_m; x += 1.0) {
      pts.emplace_back(static_cast<float>(x), 0.25F + static_cast<float>(s % 8), 0.25F + static_cast<float>(s / 8));
      intensity.push_back(static_cast<std::uint8_t>(s));
    }
    map.insert(pts, intensity, nullptr, s);
  }
  store.note_sweeps(sweeps);
  store.save(map.take_changed());
}

}  // namespace

TEST_CASE("a correction moves each sweep's points where it puts them, across tiles, and back again", "[tiles][store][correct]") {
  const fs::path dir = pceslam::test::scratch_dir("store-correct");
  build_map(dir, 2, 20.0);  // sweep 0 at y 0.25, sweep 1 at y 1.25; tiles (0, 0) and (1, 0)
  st::TileStore store(dir, grid(), true);
  REQUIRE(store.entries().size() == 2);
  CHECK(store.info().sweeps == 2);
  CHECK(store.info().correction_revision == 0);
  const Points before = stored_points(store);
  REQUIRE(before.size() == 40);
  const auto versions_before = store.entries();

  // Sweep 0 stays; sweep 1 turns 90 degrees and moves 5 m west: (x, 1.25) -> (-6.25, x).
  st::SweepCorrections c;
  c.first = 0;
  c.T_corrected_odometry = {pl::Pose::Identity(), pose(-5.0, 0.0, 0.0, 90.0)};
  // The corrected frame's place on the Earth goes into the same index.
  pl::GeoFrame placed;
  placed.lat_deg = 48.1234567;
  placed.lon_deg = 11.7654321;
  placed.alt_m = 521.5;
  placed.heading_deg = 91.25;
  const st::CorrectionReport r = store.correct(c, placed);
  CHECK(r.sweeps_moved == 1);
  CHECK(r.points_moved == 20);
  CHECK(r.points_dropped == 0);
  CHECK(r.tiles_read == 2);
  CHECK(r.max_shift_m == Approx(std::hypot(19.25 + 6.25, 19.25 - 1.25)).margin(1e-3));  // the point at x 19.25
  // Sweep 1's points now lie on x = -6.25 from y = 0.25 to 19.25: tiles (-1, 0) and (-1, 1).
  CHECK(r.tiles_written == 4);  // the two it left (with sweep 0's points) and the two it went to
  CHECK(r.tiles_removed == 0);
  CHECK(store.info().correction_revision == 1);
  CHECK(store.entries().size() == 4);
  for (const auto& k : {pl::TileKey{0, 0}, pl::TileKey{1, 0}}) CHECK(store.entries().at(k).version == versions_before.at(k).version + 1);
  for (const auto& k : {pl::TileKey{-1, 0}, pl::TileKey{-1, 1}}) CHECK(store.entries().at(k).version == 1);

  const Points after = stored_points(store);
  REQUIRE(after.size() == 40);
  const auto sweep_points = [](const Points& p, std::uint32_t s) {
    std::vector<std::pair<std::array<long, 3>, int>> out;
    for (auto [it, end] = p.equal_range(s); it != end; ++it) out.push_back(it->second);
    std::sort(out.begin(), out.end());
    return out;
  };
  CHECK(sweep_points(after, 0) == sweep_points(before, 0));  // sweep 0 where it was
  const auto moved = sweep_points(after, 1);
  REQUIRE(moved.size() == 20);
  for (std::size_t k = 0; k < moved.size(); ++k) {
    const auto& [p, intensity] = moved[k];
    CHECK(p[0] == -62500);                                   // x = -6.25
    CHECK(p[1] == 2500 + 10000 * static_cast<long>(k));      // y = 0.25 + k: the old x
    CHECK(p[2] == 2500);
    CHECK(intensity == 1);  // the intensity goes with the point
  }
  // Every tile file is sound, and the map opens again with the corrections it applied.
  {
    st::TileStore reopened(dir, grid(), false);
    CHECK(reopened.info().correction_revision == 1);
    REQUIRE(reopened.info().origin);
    CHECK(reopened.info().origin->lat_deg == placed.lat_deg);
    CHECK(reopened.info().origin->heading_deg == placed.heading_deg);
    CHECK(reopened.info().origin_source == "pose_graph");
    CHECK(reopened.info().origin_revision == 1);
    REQUIRE(reopened.applied().size() == 2);
    CHECK(reopened.applied().T_corrected_odometry[1].isApprox(c.T_corrected_odometry[1], 1e-12));
    CHECK(stored_points(reopened) == after);
  }
  // The same target again moves nothing (the correction is applied already) and writes no tile.
  const st::CorrectionReport again = store.correct(c);
  CHECK(again.sweeps_moved == 0);
  CHECK(again.tiles_written == 0);
  CHECK(store.info().correction_revision == 2);
  CHECK(!fs::exists(dir / "corrections_v1.bin"));  // the revision replaced is gone
  // Back to the odometry's poses: every point where it was, and the tiles sweep 1 went to empty.
  c.T_corrected_odometry[1] = pl::Pose::Identity();
  const st::CorrectionReport back = store.correct(c);
  CHECK(back.sweeps_moved == 1);
  CHECK(back.tiles_removed == 2);
  CHECK(store.entries().size() == 2);
  CHECK(stored_points(store) == before);
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& f : fs::directory_iterator(dir / "tiles")) ++files;
  CHECK(files == 2);  // the emptied tiles' files removed with the index that dropped them
}

TEST_CASE("where a correction lays two passes on one another, each voxel keeps the earlier sweep's point", "[tiles][store][correct]") {
  const fs::path dir = pceslam::test::scratch_dir("store-correct-merge");
  build_map(dir, 2, 8.0);  // 8 points per sweep, sweep 1 one metre north of sweep 0
  st::TileStore store(dir, grid(), true);
  st::SweepCorrections c;
  c.first = 0;
  c.T_corrected_odometry = {pl::Pose::Identity(), pose(0.0, -1.0, 0.0, 0.0)};  // sweep 1 onto sweep 0's row
  const st::CorrectionReport r = store.correct(c);
  CHECK(r.points_moved == 8);
  CHECK(r.points_dropped == 8);
  const Points after = stored_points(store);
  CHECK(after.size() == 8);
  CHECK(after.count(0) == 8);  // the first pass keeps its voxels
  CHECK(after.count(1) == 0);
}

TEST_CASE("points of a tile written before they carried their sweep are never moved", "[tiles][store][correct]") {
  const fs::path dir = pceslam::test::scratch_dir("store-correct-old");
  {
    st::TileStore store(dir, grid(), true);
    pl::TiledMap map(kVoxel_m, kTile_m);
    map.insert({{1.25F, 1.25F, 0.25F}, {2.25F, 1.25F, 0.25F}}, {7, 8});  // no sweep given: kNoSweep
    store.save(map.take_changed());
  }
  // The tile file as the store wrote it before 2026-12-25: x y z intensity only.
  const fs::path file = dir / "tiles" / "0_0_v1.pcd";
  pl::Tile t = st::read_tile_pcd(file);
  REQUIRE(t.sweep == std::vector<std::uint32_t>(2, pl::kNoSweep));
  const std::string old_pcd =
      "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\n"
      "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1.25 1.25 0.25 7\n2.25 1.25 0.25 8\n";
  const fs::path old_file = dir / "old.pcd";
  std::ofstream(old_file) << old_pcd;
  const pl::Tile old = st::read_tile_pcd(old_file);
  CHECK(old.size() == 2);
  CHECK(old.sweep == std::vector<std::uint32_t>(2, pl::kNoSweep));
  CHECK(old.intensity == std::vector<std::uint8_t>{7, 8});
  fs::remove(old_file);
  st::TileStore store(dir, grid(), true);
  st::SweepCorrections c;
  c.first = 0;
  c.T_corrected_odometry.assign(10, pose(3.0, 0.0, 0.0, 10.0));
  const Points before = stored_points(store);
  const st::CorrectionReport r = store.correct(c);
  CHECK(r.sweeps_moved == 10);
  CHECK(r.points_moved == 0);
  CHECK(r.tiles_written == 0);
  CHECK(stored_points(store) == before);
}

TEST_CASE("a correction killed at any moment leaves the map as it was or as the correction makes it", "[tiles][store][correct][crash]") {
  const fs::path base = pceslam::test::scratch_dir("store-correct-kill");
  const fs::path original = base / "original";
  // 60 sweeps over 200 m: 20 tiles in a row, 12,000 points; the correction moves every sweep
  // by its own shift and turn, into other tiles.
  constexpr std::uint32_t kSweeps = 60;
  build_map(original, kSweeps, 200.0);
  st::SweepCorrections c;
  c.first = 0;
  for (std::uint32_t s = 0; s < kSweeps; ++s) c.T_corrected_odometry.push_back(pose(0.1 * s, -0.05 * s, 0.01 * s, 0.02 * s));
  const fs::path done = base / "done";
  fs::copy(original, done, fs::copy_options::recursive);
  Points as_before, as_after;
  {
    st::TileStore store(original, grid(), false);
    as_before = stored_points(store);
  }
  double took_ms = 0.0;
  {
    st::TileStore store(done, grid(), true);
    const auto t0 = std::chrono::steady_clock::now();
    store.correct(c);
    took_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    as_after = stored_points(store);
  }
  REQUIRE(as_before != as_after);
  std::mt19937 rng(20261225);
  // Kills spread over the correction's own time (measured above), and past it.
  std::uniform_real_distribution<double> at(0.0, 1.5 * took_ms);
  std::size_t old_maps = 0, new_maps = 0, pending_maps = 0;
  for (int round = 0; round < 40; ++round) {
    const fs::path dir = base / ("round" + std::to_string(round));
    fs::copy(original, dir, fs::copy_options::recursive);
    // The child opens the map first: only the correction itself runs in the time the kill aims at.
    int ready[2];
    REQUIRE(pipe(ready) == 0);
    const pid_t child = fork();
    REQUIRE(child >= 0);
    if (child == 0) {
      close(ready[0]);
      try {
        st::TileStore store(dir, grid(), true);
        const char go = 1;
        if (write(ready[1], &go, 1) != 1) _exit(3);
        if (round % 2 == 0) {
          store.correct(c);
        } else {
          // A run's estimate kept with the map, then applied at the next start.
          store.keep_pending(c, std::nullopt);
          store.apply_pending();
        }
      } catch (...) {
        _exit(2);
      }
      _exit(0);
    }
    close(ready[1]);
    char go = 0;
    REQUIRE(read(ready[0], &go, 1) == 1);
    close(ready[0]);
    std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(at(rng)));
    kill(child, SIGKILL);
    int status = 0;
    REQUIRE(waitpid(child, &status, 0) == child);
    REQUIRE((WIFSIGNALED(status) || (WIFEXITED(status) && WEXITSTATUS(status) == 0)));
    // The next owner opens it (and removes what the kill left unfinished): one of the two maps.
    st::TileStore store(dir, grid(), true);
    const Points now = stored_points(store);
    INFO("round " << round << ": revision " << store.info().correction_revision << (store.pending() ? ", pending" : ""));
    if (store.info().correction_revision == 0) {
      CHECK(now == as_before);
      // The estimate was kept, or not yet: whole when it was.
      if (store.pending()) {
        CHECK(round % 2 == 1);
        CHECK(store.pending()->target.size() == c.size());
        ++pending_maps;
      }
      ++old_maps;
    } else {
      CHECK(store.info().correction_revision == 1);
      CHECK(now == as_after);
      CHECK(!store.pending());
      ++new_maps;
    }
    // Nothing but what the index names is left.
    std::size_t files = 0;
    for ([[maybe_unused]] const auto& f : fs::directory_iterator(dir / "tiles")) ++files;
    CHECK(files == store.entries().size());
    CHECK(fs::exists(dir / "corrections_v1.bin") == (store.info().correction_revision == 1));
    CHECK(fs::exists(dir / "pending_v1.bin") == store.pending().has_value());
    fs::remove_all(dir);
  }
  INFO("the correction took " << took_ms << " ms; kills left " << old_maps << " maps as before (" << pending_maps << " of them with the estimate kept), "
                                << new_maps << " as after");
  CHECK(old_maps >= 5);  // kills did land before the index was written
  CHECK(new_maps >= 1);
}

namespace {

std::string open_error(const fs::path& dir) {
  try {
    const st::TileStore store(dir, grid(), false);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("a damaged or foreign sweeps line, correction line or corrections file stops the open, naming it", "[tiles][store][correct]") {
  const fs::path base = pceslam::test::scratch_dir("store-correct-damaged");
  const fs::path good = base / "good";
  build_map(good, 3, 20.0);
  {
    st::TileStore store(good, grid(), true);
    st::SweepCorrections c;
    c.first = 1;
    c.T_corrected_odometry = {pose(1.0, 0.0, 0.0, 5.0), pose(2.0, 0.0, 0.0, 0.0)};
    store.correct(c);
  }
  REQUIRE(open_error(good).empty());
  std::string sha;
  {
    const st::TileStore store(good, grid(), false);
    CHECK(store.info().sweeps == 3);
    REQUIRE(store.applied().first == 1);
    CHECK(store.applied().size() == 2);
    CHECK(store.applied().T_corrected_odometry[0].isApprox(pose(1.0, 0.0, 0.0, 5.0), 1e-12));
  }
  const auto copy = [&](const std::string& name) { return pceslam::test::copy_directory(good, base / name); };
  {
    const fs::path d = copy("negative-sweeps");
    edit_index(d, "sweeps 3", "sweeps -1");
    CHECK_THAT(open_error(d), Catch::Contains("index.txt:") && Catch::Contains("\"-1\": -1 is out of range [0, 4294967295]"));
  }
  {
    const fs::path d = copy("revision-huge");
    edit_index(d, "correction 1 corrections_v1.bin", "correction 18446744073709551615 corrections_v18446744073709551615.bin");
    CHECK_THAT(open_error(d), Catch::Contains("18446744073709551615 is out of range [0, 9007199254740992]"));
  }
  {
    const fs::path d = copy("other-file");
    edit_index(d, "correction 1 corrections_v1.bin", "correction 1 ../corrections_v1.bin");
    CHECK_THAT(open_error(d), Catch::Contains("corrections file \"../corrections_v1.bin\" is not corrections_v1.bin"));
  }
  {
    const fs::path d = copy("damaged-file");
    pceslam::test::overwrite_byte(d / "corrections_v1.bin", 40);
    CHECK_THAT(open_error(d), Catch::Contains("corrections_v1.bin: missing, or its checksum differs from the index"));
  }
  // A corrections file whose checksum the index has, but whose contents are wrong.
  const auto forged = [&](const std::string& name, const std::string& bytes) {
    const fs::path d = copy(name);
    const std::string old_sha = st::sha256_file(d / "corrections_v1.bin");
    std::ofstream(d / "corrections_v1.bin", std::ios::binary | std::ios::trunc) << bytes;
    edit_index(d, old_sha, st::sha256_file(d / "corrections_v1.bin"));
    return open_error(d);
  };
  std::string record(7 * sizeof(double), '\0');
  const double identity[7] = {0, 0, 0, 1, 0, 0, 0};
  std::memcpy(record.data(), identity, sizeof identity);
  CHECK_THAT(forged("short", "pceslam-corrections 1 0 2\n" + record), Catch::Contains("56 bytes for 2 sweeps"));
  // A count whose bytes would overflow: refused by the size, never allocated.
  CHECK_THAT(forged("huge", "pceslam-corrections 1 0 329406144173384850\n" + record),
             Catch::Contains("corrections_v1.bin:1: \"329406144173384850\": 329406144173384850 is out of range [0, 4294967295]"));
  CHECK_THAT(forged("too-many-digits", "pceslam-corrections 1 0 99999999999999999999999\n" + record), Catch::Contains("99999999999999999999999 is out of range"));
  CHECK_THAT(forged("beyond", "pceslam-corrections 1 4294967295 1\n" + record), Catch::Contains("\"1\": 1 is out of range [0, 0]"));
  CHECK_THAT(forged("magic", "pceslam-corrections 2 0 1\n" + record), Catch::Contains("not a pceslam corrections file"));
  std::string nan_record = record;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::memcpy(nan_record.data(), &nan, sizeof nan);
  CHECK_THAT(forged("nan", "pceslam-corrections 1 0 1\n" + nan_record), Catch::Contains("sweep 0's correction is not finite"));
  CHECK(forged("fine", "pceslam-corrections 1 0 1\n" + record).empty());
}

TEST_CASE("a correction on a full disk fails with ENOSPC and leaves the map as it was, and with room it goes through", "[tiles][store][correct][disk]") {
  const fs::path dir = pceslam::test::scratch_dir("store-correct-full");
  pceslam::test::SmallDisk disk(dir / "disk", 512 * 1024);
  if (!disk.mounted()) {
    WARN("not run: " << disk.why_not());
    return;
  }
  const fs::path map_dir = disk.dir() / "map";
  build_map(map_dir, 40, 200.0);  // 8,000 points in 20 tiles, 160 kB
  st::TileStore store(map_dir, grid(), true);
  const Points before = stored_points(store);
  const auto entries = store.entries();
  std::size_t files_before = 0;
  for ([[maybe_unused]] const auto& f : fs::directory_iterator(map_dir / "tiles")) ++files_before;
  st::SweepCorrections c;
  c.first = 0;
  for (std::uint32_t s = 0; s < 40; ++s) c.T_corrected_odometry.push_back(pose(0.3 + 0.01 * s, 0.2, 0.0, 0.5));
  disk.fill(100 * 1024);  // room for about half the rewritten tiles
  INFO("free before: " << disk.free_bytes());
  try {
    store.correct(c);
    FAIL("a correction on a full disk did not fail");
  } catch (const std::system_error& e) {
    CHECK(pceslam::drivers::is_disk_full(e.code()));
  }
  CHECK(store.info().correction_revision == 0);
  CHECK(store.entries().size() == entries.size());
  CHECK(stored_points(store) == before);
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& f : fs::directory_iterator(map_dir / "tiles")) ++files;
  CHECK(files == files_before);  // what it wrote is removed
  CHECK(!fs::exists(map_dir / "corrections_v1.bin"));
  {
    const st::TileStore reopened(map_dir, grid(), false);
    CHECK(reopened.info().correction_revision == 0);
    CHECK(stored_points(reopened) == before);
  }
  disk.unfill();
  const st::CorrectionReport r = store.correct(c);
  CHECK(r.sweeps_moved == 40);
  CHECK(store.info().correction_revision == 1);
  CHECK(stored_points(store) != before);
}

TEST_CASE("a run's estimate kept with the map is applied at the next open, its later sweeps moved with its last correction", "[tiles][store][correct]") {
  const fs::path base = pceslam::test::scratch_dir("store-pending");
  const fs::path dir = base / "map";
  build_map(dir, 6, 40.0);
  Points before;
  // Kept for sweeps 0-3; the run went on to sweep 5 before it was killed.
  st::SweepCorrections kept;
  kept.first = 0;
  for (std::uint32_t s = 0; s < 4; ++s) kept.T_corrected_odometry.push_back(pose(0.3 * s, 0.1, 0.0, 2.0 * s));
  pl::GeoFrame where;
  where.lat_deg = 48.1;
  where.lon_deg = 11.5;
  where.alt_m = 520.0;
  where.heading_deg = 12.5;
  {
    st::TileStore store(dir, grid(), true);
    before = stored_points(store);
    st::SweepCorrections first = kept;
    first.T_corrected_odometry.resize(2);
    store.keep_pending(first, std::nullopt);
    CHECK(fs::exists(dir / "pending_v1.bin"));
    store.keep_pending(kept, where);  // replaces the first
    CHECK(!fs::exists(dir / "pending_v1.bin"));
    CHECK(fs::exists(dir / "pending_v2.bin"));
    CHECK(stored_points(store) == before);  // the tiles are not touched
    CHECK(store.info().correction_revision == 0);
  }
  // Read back as written; an orphan from a kill during a later keep is removed.
  std::ofstream(dir / "pending_v3.bin.tmp") << "half";
  std::ofstream(dir / "pending_v3.bin") << "whole, never named";
  {
    const st::TileStore store(dir, grid(), false);
    REQUIRE(store.pending());
    CHECK(store.pending()->target.first == 0);
    REQUIRE(store.pending()->target.size() == 4);
    for (std::size_t i = 0; i < 4; ++i) CHECK(store.pending()->target.T_corrected_odometry[i].isApprox(kept.T_corrected_odometry[i], 1e-12));
    REQUIRE(store.pending()->origin);
    CHECK(store.pending()->origin->heading_deg == 12.5);
    CHECK(!store.pending()->origin->course_to_sensor_yaw_deg);
  }
  // What apply_pending() must give: the correction of the kept sweeps, and the last one's for 4 and 5.
  const fs::path expected = base / "expected";
  fs::copy(dir, expected, fs::copy_options::recursive);
  Points as_expected;
  {
    st::TileStore store(expected, grid(), true);
    st::SweepCorrections all = kept;
    all.T_corrected_odometry.push_back(kept.T_corrected_odometry.back());
    all.T_corrected_odometry.push_back(kept.T_corrected_odometry.back());
    store.correct(all, where);
    CHECK(!store.pending());  // a correction clears what was pending
    CHECK(!fs::exists(expected / "pending_v2.bin"));
    as_expected = stored_points(store);
  }
  REQUIRE(as_expected != before);
  {
    st::TileStore store(dir, grid(), true);
    CHECK(store.orphans_removed() == 2);
    const auto report = store.apply_pending();
    REQUIRE(report);
    CHECK(report->sweeps_moved == 6);
    CHECK(!store.pending());
    CHECK(!store.apply_pending());  // nothing left to apply
    CHECK(store.info().correction_revision == 1);
    REQUIRE(store.info().origin);
    CHECK(store.info().origin->heading_deg == 12.5);
    CHECK(store.info().origin_source == "pose_graph");
    CHECK(stored_points(store) == as_expected);
  }
  {
    const st::TileStore store(dir, grid(), false);
    CHECK(!store.pending());
    CHECK(stored_points(store) == as_expected);
    CHECK(!fs::exists(dir / "pending_v2.bin"));
  }
  // Dropped: the map stays as it is.
  {
    st::TileStore store(dir, grid(), true);
    store.keep_pending(kept, std::nullopt);
    const std::uint64_t bytes = store.disk_bytes();
    store.drop_pending();
    CHECK(!store.pending());
    CHECK(store.disk_bytes() < bytes);
    CHECK(stored_points(store) == as_expected);
  }
  CHECK(!st::TileStore(dir, grid(), false).pending());
  CHECK(!fs::exists(dir / "pending_v1.bin"));

  // A pending line or file that is wrong stops the open, naming it.
  const fs::path good = base / "good";
  fs::copy(expected, good, fs::copy_options::recursive);
  {
    st::TileStore store(good, grid(), true);
    store.keep_pending(kept, where);
  }
  const auto copy = [&](const std::string& name) { return pceslam::test::copy_directory(good, base / name); };
  REQUIRE(open_error(good).empty());
  {
    const fs::path d = copy("pending-other-file");
    edit_index(d, "pending 1 pending_v1.bin", "pending 1 /etc/passwd");
    CHECK_THAT(open_error(d), Catch::Contains("pending file \"/etc/passwd\" is not pending_v1.bin"));
  }
  {
    const fs::path d = copy("pending-revision-0");
    edit_index(d, "pending 1 pending_v1.bin", "pending 0 pending_v0.bin");
    CHECK_THAT(open_error(d), Catch::Contains("pending revision 0"));
  }
  {
    const fs::path d = copy("pending-origin-alone");
    edit_index(d, "pending 1 pending_v1.bin", "corrupted_word 1 pending_v1.bin");
    CHECK_THAT(open_error(d), Catch::Contains("unknown record \"corrupted_word\""));
    const fs::path e = copy("pending-origin-without-pending");
    std::ifstream in(e / st::TileStore::kIndexName);
    std::stringstream text;
    text << in.rdbuf();
    const std::string all = text.str();
    const auto at = all.find("pending 1 ");
    REQUIRE(at != std::string::npos);
    edit_index(e, all.substr(at, all.find('\n', at) + 1 - at), "");
    CHECK_THAT(open_error(e), Catch::Contains("a pending_origin line without a pending line"));
  }
  {
    const fs::path d = copy("pending-damaged");
    pceslam::test::overwrite_byte(d / "pending_v1.bin", 30);
    // Expendable: the map opens as if none were pending, saying why, and the next index leaves it out.
    CHECK(open_error(d).empty());
    {
      st::TileStore store(d, grid(), true);
      CHECK(!store.pending());
      CHECK_THAT(store.pending_error(), Catch::Contains("pending_v1.bin: missing, or its checksum differs from the index"));
      store.note_sweeps(store.info().sweeps + 1);
      store.commit({}, {}, nullptr);  // nothing to write: no index
      store.keep_pending(kept, std::nullopt);
      CHECK(fs::exists(d / "pending_v2.bin"));
    }
    const st::TileStore again(d, grid(), false);
    REQUIRE(again.pending());
    CHECK(again.pending_error().empty());
    CHECK(!fs::exists(d / "pending_v1.bin"));  // the unreadable one removed once the index left it out
  }
}

TEST_CASE("a correction leaves a tile it cannot read as it is, and moves the rest", "[tiles][store][correct]") {
  const fs::path base = pceslam::test::scratch_dir("store-correct-one-damaged");
  const fs::path sound = base / "sound", damaged = base / "damaged";
  build_map(sound, 4, 40.0);  // 4 tiles of 10 m in a row
  fs::copy(sound, damaged, fs::copy_options::recursive);
  st::SweepCorrections c;
  for (std::uint32_t s = 0; s < 4; ++s) c.T_corrected_odometry.push_back(pose(5.0, 0.0, 0.0, 0.0));  // half of each tile into the next
  Points as_after;
  {
    st::TileStore store(sound, grid(), true);
    store.correct(c);
    as_after = stored_points(store);
  }
  const pl::TileKey broken{1, 0};  // x from 10 to 20 m
  std::string file, bytes;
  {
    const st::TileStore store(damaged, grid(), false);
    file = store.entries().at(broken).file;
  }
  pceslam::test::overwrite_byte(damaged / file, -3);
  {
    std::ifstream in(damaged / file, std::ios::binary);
    std::stringstream b;
    b << in.rdbuf();
    bytes = b.str();
  }
  st::TileStore store(damaged, grid(), true);
  const st::CorrectionReport r = store.correct(c);
  REQUIRE(r.damaged.size() == 1);
  CHECK(r.damaged[0].first == broken);
  CHECK_THAT(r.damaged[0].second, Catch::Contains("checksum differs from the index"));
  CHECK(r.points_dropped == 4 * 5);  // the rows' points from 5 to 10 m: into the damaged tile
  // The damaged tile is set aside, its bytes as they were, and out of the index; what it held and
  // what would move into it (x from 10 to 25 m after the move) is missing; everything else is
  // where the sound map has it.
  CHECK(store.entries().count(broken) == 0);
  CHECK(!fs::exists(damaged / file));
  {
    std::ifstream in(damaged / (file + ".damaged"), std::ios::binary);
    std::stringstream b;
    b << in.rdbuf();
    CHECK(b.str() == bytes);
  }
  Points expected;
  for (const auto& [sweep, p] : as_after) {
    const double x = static_cast<double>(p.first[0]) * 1e-4;
    if (x < 10.0 || x >= 25.0) expected.emplace(sweep, p);
  }
  Points now;
  for (const auto& [key, e] : store.entries()) {
    if (key == broken) continue;
    const auto t = store.load(key);
    INFO("tile " << key.x << " " << key.y << ": " << (t ? std::string() : t.error().what));
    REQUIRE(t);
    for (std::size_t i = 0; i < t.value().size(); ++i) {
      const Eigen::Vector3d q = t.value().points[i].cast<double>() * 1e4;
      now.emplace(t.value().sweep[i], std::make_pair(std::array<long, 3>{std::lround(q.x()), std::lround(q.y()), std::lround(q.z())},
                                                     int{t.value().intensity[i]}));
    }
  }
  CHECK(now == expected);
  CHECK(store.info().correction_revision == 1);
  const st::TileStore again(damaged, grid(), false);
  CHECK(again.entries().count(broken) == 0);
  CHECK(again.entries().size() == store.entries().size());
}

TEST_CASE("largest_shift: how far a new estimate moves each sweep's sensor from the one kept before", "[tiles][store][correct]") {
  st::SweepCorrections before, after;
  before.first = 2;
  before.T_corrected_odometry = {pose(0.0, 0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0, 0.0)};
  after.first = 1;
  // Sweep 1 is before `before`'s first (the identity), 4 beyond its last (its last's).
  after.T_corrected_odometry = {pose(0.0, 0.02, 0.0, 0.0), pose(0.0, 0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0, 0.0), pose(1.0, 0.0, 0.0, 0.0)};
  const std::vector<Vector3f> sensors(4, Vector3f(100.0F, 0.0F, 0.0F));
  CHECK(st::largest_shift(before, after, sensors) == Approx(0.02));
  // A turn of 0.01 degrees about the origin moves a sensor 100 m off by 1.7 cm.
  after.T_corrected_odometry[0] = pose(0.0, 0.0, 0.0, 0.0);
  after.T_corrected_odometry[3] = pose(1.0, 0.0, 0.0, 0.01);
  CHECK(st::largest_shift(before, after, sensors) == Approx(100.0 * 0.01 * M_PI / 180.0).epsilon(1e-3));
  after.T_corrected_odometry[2] = pose(1.3, 0.0, 0.0, 0.0);
  CHECK(st::largest_shift(before, after, sensors) == Approx(0.3));
  CHECK(st::largest_shift({}, after, sensors) == Approx(std::hypot(1.3, 0.0)));  // nothing before: from the identity
}

TEST_CASE("one writer per map: a second one is refused while the first holds it, readers are not", "[tiles][store]") {
  const fs::path dir = pceslam::test::scratch_dir("store-lock") / "map";
  build_map(dir, 2, 20.0);
  {
    st::TileStore first(dir, grid(), true);
    CHECK_THROWS_WITH(st::TileStore(dir, grid(), true), Catch::Contains((dir / "lock").string() + " is locked by another writer (pid " +
                                                                           std::to_string(getpid()) + ")"));
    const st::TileStore reader(dir, grid(), false);
    CHECK(reader.entries().size() == first.entries().size());
    st::TileStore moved = std::move(first);  // the lock goes with the store
    CHECK_THROWS(st::TileStore(dir, grid(), true));
  }
  CHECK_NOTHROW(st::TileStore(dir, grid(), true));  // released with it
  // Another process: its lock holds until it dies, however it dies.
  int ready[2];
  REQUIRE(pipe(ready) == 0);
  const pid_t child = fork();
  REQUIRE(child >= 0);
  if (child == 0) {
    close(ready[0]);
    try {
      st::TileStore store(dir, grid(), true);
      const char go = 1;
      if (write(ready[1], &go, 1) != 1) _exit(3);
      pause();
    } catch (...) {
      _exit(2);
    }
    _exit(0);
  }
  close(ready[1]);
  char go = 0;
  REQUIRE(read(ready[0], &go, 1) == 1);
  close(ready[0]);
  CHECK_THROWS_WITH(st::TileStore(dir, grid(), true), Catch::Contains("(pid " + std::to_string(child) + ")"));
  kill(child, SIGKILL);
  int status = 0;
  REQUIRE(waitpid(child, &status, 0) == child);
  CHECK_NOTHROW(st::TileStore(dir, grid(), true));
}

TEST_CASE("keyframes stored with the map: appended in chunks, read back where the map's corrections put their sweeps", "[tiles][store][correct]") {
  const fs::path base = pceslam::test::scratch_dir("store-keyframes");
  const fs::path dir = base / "map";
  build_map(dir, 3, 20.0);
  const auto keyframe = [](std::uint32_t sweep, const pl::Pose& T, int seed) {
    pl::KeptKeyframe k;
    k.sweep = sweep;
    k.stamp_ns = 1'780'308'000'000'000'000 + sweep * 100'000'000LL;
    k.pose = T;
    for (int i = 0; i < 50 + seed; ++i) k.points.emplace_back(static_cast<std::int16_t>(i * seed), static_cast<std::int16_t>(-i), static_cast<std::int16_t>(32767 - i));
    return k;
  };
  const pl::KeptKeyframe a = keyframe(0, pose(1.0, 2.0, 3.0, 10.0), 1), b = keyframe(2, pose(-4.0, 0.5, 0.0, -30.0), 2),
                         c = keyframe(pl::kNoSweep, pose(7.0, 0.0, 0.0, 0.0), 3);
  const auto same = [](const pl::KeptKeyframe& x, const pl::KeptKeyframe& y, const pl::Pose& T) {
    CHECK(x.sweep == y.sweep);
    CHECK(x.stamp_ns == y.stamp_ns);
    CHECK(x.pose.isApprox(T, 1e-12));
    CHECK(x.points == y.points);
  };
  std::uint64_t bytes_before = 0;
  {
    st::TileStore store(dir, grid(), true);
    CHECK(store.keyframe_count() == 0);
    CHECK(store.keyframes().empty());
    bytes_before = store.disk_bytes();
    const auto f = store.write_keyframes_file({a, b});
    CHECK(f.chunk == 1);
    store.commit({}, {}, nullptr, &f);
    CHECK(store.disk_bytes() > bytes_before + (51 + 52) * 6);  // the points at 6 bytes, and the index line
  }
  {
    st::TileStore store(dir, grid(), true);
    CHECK(store.keyframe_count() == 2);
    CHECK(store.keyframe_chunks() == 1);
    const auto read = store.keyframes();
    REQUIRE(read.size() == 2);
    same(read[0], a, a.pose);
    same(read[1], b, b.pose);
    // Moved with their sweeps: sweep 2 turned and shifted, sweep 0 not.
    st::SweepCorrections move;
    move.first = 1;
    move.T_corrected_odometry = {pose(0.0, 1.0, 0.0, 0.0), pose(1.0, 0.0, 0.0, 5.0)};
    store.correct(move);
    const auto moved = store.keyframes();
    REQUIRE(moved.size() == 2);
    same(moved[0], a, a.pose);
    same(moved[1], b, pose(1.0, 0.0, 0.0, 5.0) * b.pose);
    // A second run appends its own chunk; a keyframe before any numbered sweep is not moved.
    // An index that cannot be written (its temporary name taken by a directory) names nothing:
    // the chunk's file is removed and the store is as before; the next try goes through.
    fs::create_directories(dir / "index.txt.tmp" / "in-the-way");
    const auto refused = store.write_keyframes_file({c});
    CHECK(refused.chunk == 2);
    CHECK_THROWS_AS(store.commit({}, {}, nullptr, &refused), std::system_error);
    CHECK(store.keyframe_chunks() == 1);
    CHECK(!fs::exists(dir / "keyframes_2.bin"));
    fs::remove_all(dir / "index.txt.tmp");
    const auto f = store.write_keyframes_file({c});
    CHECK(f.chunk == 2);
    store.commit({}, {}, nullptr, &f);
    CHECK(store.keyframe_chunks() == 2);
  }
  // A file of keyframes that no index names (a crash before the index was written) goes at the
  // next open for writing.
  std::ofstream(dir / "keyframes_9.bin") << "left over";
  {
    st::TileStore store(dir, grid(), true);
    CHECK(!fs::exists(dir / "keyframes_9.bin"));
    const auto read = store.keyframes();
    REQUIRE(read.size() == 3);
    same(read[1], b, pose(1.0, 0.0, 0.0, 5.0) * b.pose);
    same(read[2], c, c.pose);
  }
  const auto copy = [&](const std::string& name) { return pceslam::test::copy_directory(dir, base / name); };
  const auto read_error = [&](const fs::path& d) -> std::string {
    try {
      const st::TileStore store(d, grid(), false);  // opens: the keyframes are read when asked for
      (void)store.keyframes();
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  };
  {
    const fs::path d = copy("kf-other-file");
    edit_index(d, "keyframes 1 keyframes_1.bin", "keyframes 1 ../keyframes_1.bin");
    CHECK_THAT(open_error(d), Catch::Contains("index.txt:") && Catch::Contains("keyframes file \"../keyframes_1.bin\" is not keyframes_1.bin"));
  }
  {
    const fs::path d = copy("kf-order");
    edit_index(d, "keyframes 2 keyframes_2.bin", "keyframes 1 keyframes_2.bin");
    CHECK_THAT(open_error(d), Catch::Contains("keyframes chunk 1 is not after the one before"));
  }
  {
    const fs::path d = copy("kf-damaged");
    pceslam::test::overwrite_byte(d / "keyframes_1.bin", 60);
    CHECK(open_error(d).empty());
    CHECK_THAT(read_error(d), Catch::Contains("keyframes_1.bin: missing, or its checksum differs from the index"));
    // Asked to, the reader leaves the damaged chunk out and reads the others.
    const st::TileStore store(d, grid(), false);
    std::vector<std::string> damaged;
    const auto rest = store.keyframes(&damaged);
    REQUIRE(rest.size() == 1);
    same(rest[0], c, c.pose);
    REQUIRE(damaged.size() == 1);
    CHECK_THAT(damaged[0], Catch::Contains("keyframes_1.bin: missing, or its checksum differs"));
  }
  // Files whose checksum the index has, but whose contents are wrong.
  const auto forged = [&](const std::string& name, const std::string& bytes, const std::string& count = "2") {
    const fs::path d = copy(name);
    const std::string old_sha = st::sha256_file(d / "keyframes_1.bin");
    std::ofstream(d / "keyframes_1.bin", std::ios::binary | std::ios::trunc) << bytes;
    edit_index(d, old_sha + " 2", st::sha256_file(d / "keyframes_1.bin") + " " + count);
    return read_error(d);
  };
  std::string one(4 + 8 + 56 + 4, '\0');
  const double identity[7] = {0, 0, 0, 1, 0, 0, 0};
  std::memcpy(one.data() + 12, identity, sizeof identity);
  CHECK(forged("kf-fine", "pceslam-keyframes 1 1\n" + one, "1").empty());
  CHECK_THAT(forged("kf-count", "pceslam-keyframes 1 1\n" + one, "2"), Catch::Contains("no \"pceslam-keyframes 1 2\" line"));
  // A count the bytes cannot hold: refused before anything is allocated for it.
  CHECK_THAT(forged("kf-huge-count", "pceslam-keyframes 1 4000000000\n" + one, "4000000000"),
             Catch::Contains("4000000000 keyframes cannot be in 72 bytes"));
  std::string big = one;
  const std::uint32_t points = 900'000;
  std::memcpy(big.data() + 68, &points, sizeof points);
  CHECK_THAT(forged("kf-big", "pceslam-keyframes 1 1\n" + big, "1"), Catch::Contains("keyframe 0 is cut short"));
  CHECK_THAT(forged("kf-short", "pceslam-keyframes 1 1\n" + one.substr(0, 40), "1"), Catch::Contains("1 keyframes cannot be in 40 bytes"));
  CHECK_THAT(forged("kf-trailing", "pceslam-keyframes 1 1\n" + one + "xy", "1"), Catch::Contains("2 bytes after the last keyframe"));
  std::string many = one;
  const std::uint32_t lots = 4'000'000'000U;
  std::memcpy(many.data() + 68, &lots, sizeof lots);
  CHECK_THAT(forged("kf-many", "pceslam-keyframes 1 1\n" + many, "1"), Catch::Contains("keyframe 0 claims 4000000000 points"));
  std::string nan_pose = one;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::memcpy(nan_pose.data() + 12, &nan, sizeof nan);
  CHECK_THAT(forged("kf-nan", "pceslam-keyframes 1 1\n" + nan_pose, "1"), Catch::Contains("keyframe 0's pose is not finite"));
}
