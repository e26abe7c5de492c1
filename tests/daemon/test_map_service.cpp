// MapService's bookkeeping for pceslam/map_tile, without DDS: what is written, what is
// unregistered, and what is written again for a subscriber that joins.
#include <catch2/catch.hpp>

#include <spdlog/sinks/null_sink.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <thread>

#include "pceslam/daemon/map_service.hpp"
#include "support/support.hpp"

namespace pl = pceslam::pipeline;
using pceslam::daemon::MapService;
using pceslam::daemon::MapServiceConfig;

namespace {

/// A 50 m tile with a few points inside it.
std::shared_ptr<const pl::Tile> tile(std::int32_t x, std::int32_t y, std::uint64_t version) {
  auto t = std::make_shared<pl::Tile>();
  t->key = {x, y};
  t->version = version;
  for (int i = 0; i < 5; ++i) {
    t->points.emplace_back(static_cast<float>(x * 50 + 10 + i), static_cast<float>(y * 50 + 20), 1.0F);
    t->intensity.push_back(static_cast<std::uint8_t>(i));
  }
  return t;
}

std::vector<pl::TileKey> keys_of(const std::vector<std::shared_ptr<const pl::Tile>>& tiles) {
  std::vector<pl::TileKey> out;
  for (const auto& t : tiles) out.push_back(t->key);
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST_CASE("map service: tiles are written when they change or come back, unregistered when they leave RAM", "[daemon][map]") {
  spdlog::logger log("test", std::make_shared<spdlog::sinks::null_sink_mt>());
  MapServiceConfig cfg;
  cfg.directory = pceslam::test::scratch_dir("map-service-publication") / "map";
  cfg.save_period_s = 3600.0;  // saved by hand below
  MapService map(cfg, log);

  map.changed({tile(0, 0, 1), tile(1, 0, 1), tile(-1, 2, 1)}, {});
  auto p = map.take_for_publishing(100);
  CHECK(keys_of(p.write) == std::vector<pl::TileKey>{{-1, 2}, {0, 0}, {1, 0}});
  CHECK(p.unregister.empty());

  // (1, 0) leaves RAM unchanged; (-1, 2) changes and leaves in the same exchange.
  map.changed({tile(-1, 2, 2)}, {{1, 0}, {-1, 2}});
  p = map.take_for_publishing(100);
  CHECK(keys_of(p.write) == std::vector<pl::TileKey>{{-1, 2}});
  CHECK(p.write.front()->version == 2);
  CHECK(p.unregister == std::vector<pl::TileKey>{{-1, 2}, {1, 0}});
  CHECK(map.take_for_publishing(100).write.empty());

  // Stored, then back in RAM: written again (registered again), not unregistered.
  map.save_now();
  REQUIRE(map.fetch({1, 0}));
  p = map.take_for_publishing(100);
  CHECK(keys_of(p.write) == std::vector<pl::TileKey>{{1, 0}});
  CHECK(p.unregister.empty());
}

TEST_CASE("map service: a new subscriber gets every tile not in RAM written again, after it settled", "[daemon][map]") {
  spdlog::logger log("test", std::make_shared<spdlog::sinks::null_sink_mt>());
  MapServiceConfig cfg;
  cfg.directory = pceslam::test::scratch_dir("map-service-republish") / "map";
  cfg.save_period_s = 3600.0;
  MapService map(cfg, log);
  std::vector<std::shared_ptr<const pl::Tile>> all;
  for (std::int32_t x = 0; x < 5; ++x) all.push_back(tile(x, 0, 3));
  map.changed(all, {{0, 0}, {1, 0}, {2, 0}});  // three of five left RAM
  map.save_now();
  (void)map.take_for_publishing(100);
  map.changed({tile(5, 0, 1)}, {{5, 0}});  // left RAM, not stored yet: pending

  REQUIRE(map.republish() == 4);  // (0..2, 0) from disk and (5, 0) pending; (3, 0), (4, 0) are in RAM
  // At once: nothing written again; a tile leaving RAM now is unregistered and kept for later.
  auto p = map.take_for_publishing(100);
  CHECK(keys_of(p.write) == std::vector<pl::TileKey>{{5, 0}});  // its own change, written before it goes
  map.changed({}, {{3, 0}});
  p = map.take_for_publishing(100);
  CHECK(p.write.empty());
  CHECK(p.unregister == std::vector<pl::TileKey>{{3, 0}});
  CHECK(p.again_left == 5);

  // After the settle time, 2 per call here: each written at its stored version and unregistered.
  std::this_thread::sleep_for(MapService::kJoinSettle + std::chrono::milliseconds(100));
  std::vector<pl::TileKey> again;
  for (int call = 0; call < 3; ++call) {
    p = map.take_for_publishing(2);
    for (const auto& t : p.write) {
      CHECK(t->version == (t->key.x == 5 ? 1U : 3U));
      CHECK(t->size() == 5);
      again.push_back(t->key);
    }
    CHECK(std::is_sorted(p.unregister.begin(), p.unregister.end()));
    for (const auto& t : p.write) CHECK(std::find(p.unregister.begin(), p.unregister.end(), t->key) != p.unregister.end());
  }
  std::sort(again.begin(), again.end());
  CHECK(again == std::vector<pl::TileKey>{{0, 0}, {1, 0}, {2, 0}, {3, 0}, {5, 0}});
  CHECK(p.again_left == 0);
}
