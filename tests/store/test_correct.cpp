// The map moved to the back end's estimate (TileStore::correct): each sweep's points where its
// correction puts them, into the tiles they then fall in, one per voxel, written so that a crash
// at any moment leaves the map as it was or as it became.
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <thread>

#include <Eigen/Geometry>

#include "pceslam/pipeline/tiled_map.hpp"
#include "pceslam/store/tile_store.hpp"
#include "support/support.hpp"

namespace pl = pceslam::pipeline;
namespace st = pceslam::store;
namespace fs = std::filesystem;
using Eigen::Vector3f;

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
  const st::CorrectionReport r = store.correct(c);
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
  std::size_t old_maps = 0, new_maps = 0;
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
        store.correct(c);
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
    INFO("round " << round << ": revision " << store.info().correction_revision);
    if (store.info().correction_revision == 0) {
      CHECK(now == as_before);
      ++old_maps;
    } else {
      CHECK(store.info().correction_revision == 1);
      CHECK(now == as_after);
      ++new_maps;
    }
    // Nothing but what the index names is left.
    std::size_t files = 0;
    for ([[maybe_unused]] const auto& f : fs::directory_iterator(dir / "tiles")) ++files;
    CHECK(files == store.entries().size());
    CHECK(fs::exists(dir / "corrections_v1.bin") == (store.info().correction_revision == 1));
    fs::remove_all(dir);
  }
  INFO("the correction took " << took_ms << " ms; kills left " << old_maps << " maps as before, " << new_maps << " as after");
  CHECK(old_maps >= 5);  // kills did land before the index was written
  CHECK(new_maps >= 1);
}
