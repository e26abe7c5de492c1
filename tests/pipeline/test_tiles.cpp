// The map's tiles in RAM: the grid on both sides of the origin, the quantisation that tiles
// travel in, and the tiled map's voxels, versions and eviction. The store on disk, and drives
// through the local map with the store behind it: tests/store/test_tiles.cpp.
#include <catch2/catch.hpp>

#include <cstdint>
#include <random>
#include <vector>

#include "pceslam/pipeline/tiled_map.hpp"
#include "pceslam/pipeline/tiles.hpp"
#include "support/support.hpp"

namespace pl = pceslam::pipeline;
using Eigen::Vector3d;
using pceslam::test::random_points;
using Eigen::Vector3f;

namespace {


}  // namespace

TEST_CASE("tile keys cover the plane on both sides of the origin", "[tiles]") {
  CHECK(pl::tile_of(0.0, 0.0, 50) == pl::TileKey{0, 0});
  CHECK(pl::tile_of(49.999, 0.001, 50) == pl::TileKey{0, 0});
  CHECK(pl::tile_of(50.0, -0.001, 50) == pl::TileKey{1, -1});
  CHECK(pl::tile_of(-50.0, -50.001, 50) == pl::TileKey{-1, -2});
  CHECK(pl::tile_of(-1e9, 1e9, 1) == pl::TileKey{-1000000000, 1000000000});
  CHECK(pl::tile_distance({0, 0}, 50, 25, 25) == 0.0);
  CHECK(pl::tile_distance({1, 0}, 50, 25, 25) == Approx(25.0));
  CHECK(pl::tile_distance({-1, -1}, 50, 3, 4) == Approx(5.0));
  const auto near = pl::tiles_within(0, 0, 60, 50);
  // The 4 tiles around the origin, their 8 edge neighbours within 60 m; not the corners (70.7 m).
  CHECK(near.size() == 12);
  for (const auto& k : near) CHECK(pl::tile_distance(k, 50, 0, 0) <= 60.0);
}

TEST_CASE("quantised tiles give back their points to within half a centimetre", "[tiles]") {
  pl::TiledMap map(0.05, 50.0);
  const pl::Tile in = random_points(20000, 140, 3);
  map.insert(in.points, in.intensity);
  const auto tiles = map.take_changed();
  REQUIRE(tiles.size() >= 30);  // keys -3..2 on both axes
  std::size_t negative = 0, total = 0;
  for (const auto& t : tiles) {
    negative += t->key.x < 0 && t->key.y < 0;
    const pl::QuantisedTile q = pl::quantise(*t, 50.0);
    CHECK(q.clamped == 0);
    const pl::Tile out = pl::dequantise(q);
    REQUIRE(out.size() == t->size());
    for (std::size_t i = 0; i < out.size(); ++i) {
      CHECK((out.points[i] - t->points[i]).cwiseAbs().maxCoeff() <= 0.005F + 1e-4F);
      // In its tile, or on its far edge for a point within half a centimetre of it.
      CHECK(pl::tile_distance(t->key, 50.0, out.points[i].x(), out.points[i].y()) <= 1e-6);
    }
    CHECK(out.intensity == t->intensity);
    CHECK(out.key == t->key);
    CHECK(out.version == t->version);
    // Quantising what came out gives the same integers: points in equal points out.
    const pl::QuantisedTile again = pl::quantise(out, 50.0);
    CHECK(again.xyz == q.xyz);
    CHECK(again.z_base == q.z_base);
    total += out.size();
  }
  CHECK(negative > 0);
  CHECK(total == map.size());
  pl::QuantisedTile bad = pl::quantise(*tiles.front(), 50.0);
  bad.xyz.pop_back();
  CHECK_THROWS_WITH(pl::dequantise(bad), Catch::Contains("coordinates for"));
}

TEST_CASE("the tiled map keeps one point per voxel, versions its tiles and evicts far tiles", "[tiles]") {
  pl::TiledMap map(0.5, 50.0);
  const std::vector<Vector3f> pts{{1, 1, 0}, {1.1F, 1.1F, 0.1F}, {-1, 1, 0}, {60, 0, 0}};
  CHECK(map.insert(pts, {10, 20, 30, 40}) == 3);  // the second shares the first's voxel
  CHECK(map.tiles() == 3);
  REQUIRE(map.find({0, 0}) != nullptr);
  CHECK(map.find({0, 0})->intensity == std::vector<std::uint8_t>{10});
  CHECK(map.find({0, 0})->version == 1);
  CHECK(map.take_changed().size() == 3);
  CHECK(map.take_changed().empty());
  map.insert({{2, 2, 0}});
  CHECK(map.find({0, 0})->version == 2);
  const auto gone = map.evict(Vector3d(0, 0, 0), 5.0);  // (1, 0) is 50 m away
  REQUIRE(gone.size() == 1);
  CHECK(gone[0].tile->key == pl::TileKey{1, 0});
  CHECK_FALSE(gone[0].changed);
  CHECK(map.size() == 3);
  // Its voxel is free again: the same point goes back in.
  CHECK(map.insert({{60, 0, 0}}) == 1);
}

TEST_CASE("each map point keeps the number of the sweep that added it, through a stored tile and back", "[tiles]") {
  pl::TiledMap map(0.5, 50.0);
  CHECK(map.insert({{1, 1, 0}, {2, 1, 0}}, {}, nullptr, 7) == 2);
  CHECK(map.insert({{1.1F, 1.1F, 0}, {3, 1, 0}}, {}, nullptr, 8) == 1);  // the first's voxel is sweep 7's
  map.insert({{4, 1, 0}});                                                // no number given
  REQUIRE(map.find({0, 0}) != nullptr);
  CHECK(map.find({0, 0})->sweep == std::vector<std::uint32_t>{7, 7, 8, pl::kNoSweep});
  // A stored tile merged into another map brings its numbers; one without them, kNoSweep.
  pl::TiledMap other(0.5, 50.0);
  other.insert({{10, 10, 0}}, {}, nullptr, 3);
  other.merge(*map.find({0, 0}));
  pl::Tile old;
  old.key = {0, 0};
  old.version = 1;
  old.points = {{20, 20, 0}};
  old.intensity = {9};
  other.merge(old);
  CHECK(other.find({0, 0})->sweep == std::vector<std::uint32_t>{3, 7, 7, 8, pl::kNoSweep, pl::kNoSweep});
}
