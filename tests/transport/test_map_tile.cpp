// pceslam/map_tile: keyed, TRANSIENT_LOCAL tiles; a late joiner gets the whole current map, each
// tile once at its latest version; the size on the wire as Cyclone serialises it.
#include <catch2/catch.hpp>
#include <cstring>
#include <map>
#include <thread>
#include <utility>

#include "helpers.hpp"
#include "pceslam.h"
#include "raw_dds.hpp"

namespace tr = pceslam::transport;
using namespace pceslam::test::transport;
using Catch::Matchers::Contains;
using std::chrono::milliseconds;
using Key = std::pair<std::int32_t, std::int32_t>;

namespace {

void require_same_tile(const tr::MapTileSample& got, const tr::MapTileSample& sent) {
  CHECK(got.x == sent.x);
  CHECK(got.y == sent.y);
  CHECK(got.version == sent.version);
  CHECK(got.stamp_ns == sent.stamp_ns);
  CHECK(got.tile_m == sent.tile_m);
  CHECK(got.quantum_m == sent.quantum_m);
  CHECK(got.z_base == sent.z_base);
  CHECK(got.xyz == sent.xyz);
  CHECK(got.intensity == sent.intensity);
}

/// Thirty distinct keys on a 6 x 5 block of the grid around the origin (negative keys too).
Key key_of(int i) { return {i % 6 - 3, i / 6 - 2}; }

}  // namespace

TEST_CASE("map tiles: a late joiner gets every tile once, at its latest version", "[transport][map]") {
  const auto cfg = loopback_config("map-late");
  tr::MapPublisher pub(cfg);
  CHECK(pub.warning().empty());
  std::map<Key, std::uint64_t> latest;
  for (int i = 0; i < 30; ++i) {
    const auto [x, y] = key_of(i);
    pub.publish(test_tile(x, y, 1));
    latest[{x, y}] = 1;
  }
  // A third of them again with new content, one of those twice; each replaces its older version.
  for (int i = 0; i < 30; i += 3) {
    const auto [x, y] = key_of(i);
    const std::uint64_t version = i == 9 ? 7 : 2;
    if (i == 9) pub.publish(test_tile(x, y, 4));
    pub.publish(test_tile(x, y, version));
    latest[{x, y}] = version;
  }

  // Created after the last write: only TRANSIENT_LOCAL can deliver anything.
  tr::Subscriber sub(cfg, tr::Topic::map_tile);
  CHECK_FALSE(sub.shared_memory());
  std::map<Key, int> seen;
  tr::MapTileSample got;
  for (auto wait = milliseconds(20000); seen.size() < 30 && sub.take(got, wait); wait = milliseconds(5000)) {
    INFO("tile " << got.x << "," << got.y << " version " << got.version);
    const Key key{got.x, got.y};
    ++seen[key];
    REQUIRE(latest.count(key) == 1);
    require_same_tile(got, test_tile(got.x, got.y, latest[key]));
  }
  CHECK(seen.size() == 30);
  for (const auto& [key, n] : seen) CHECK(n == 1);
  // Nothing older follows: KEEP_LAST 1 per tile on both sides.
  CHECK_FALSE(sub.take(got, milliseconds(1000)));
}

TEST_CASE("map tiles: a subscriber already there gets each new version", "[transport][map]") {
  const auto cfg = loopback_config("map-live");
  tr::Subscriber sub(cfg, tr::Topic::map_tile);
  tr::MapPublisher pub(cfg);
  pub.publish(test_tile(0, 0, 1));
  tr::MapTileSample got;
  REQUIRE(sub.take(got, milliseconds(20000)));
  require_same_tile(got, test_tile(0, 0, 1));
  for (std::uint64_t version = 2; version <= 5; ++version) {
    pub.publish(test_tile(0, 0, version));
    REQUIRE(sub.take(got, milliseconds(5000)));
    require_same_tile(got, test_tile(0, 0, version));
  }
  // An empty tile (all its points removed) is a tile too.
  tr::MapTileSample empty = test_tile(-1, 4, 1);
  empty.xyz.clear();
  empty.intensity.clear();
  pub.publish(empty);
  REQUIRE(sub.take(got, milliseconds(5000)));
  require_same_tile(got, empty);
}

TEST_CASE("map tiles: an unregistered tile leaves the history, and a reader that has it keeps it", "[transport][map]") {
  const auto cfg = loopback_config("map-unregister");
  tr::MapPublisher pub(cfg);
  CHECK(pub.readers_matched() == 0);
  // A plain reader of our own that can see the instance state.
  RawDomain raw(cfg);
  const auto qos = map_tile_qos();
  const dds_entity_t early = raw.reader("pceslam/map_tile", pceslam_msg_MapTile_desc, qos.get());
  for (std::int32_t x = 0; x < 3; ++x) pub.publish(test_tile(x, 0, 1));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (pub.readers_matched() < 1 && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(milliseconds(20));
  REQUIRE(pub.readers_matched() == 1);
  // The reader has all three before any is unregistered: Cyclone keeps for a reader that has not
  // yet answered a heartbeat only what the history holds (which is why pceslamd waits a moment
  // after a join before it unregisters anything; see MapService::republish).
  for (auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20); std::chrono::steady_clock::now() < until;) {
    void* samples[8] = {};
    dds_sample_info_t info[8];
    const dds_return_t n = dds_read(early, samples, info, 8, 8);
    REQUIRE(n >= 0);
    dds_return_loan(early, samples, n);
    if (n == 3) break;
    std::this_thread::sleep_for(milliseconds(20));
  }
  REQUIRE(pub.wait_for_acks(milliseconds(20000)));
  pub.unregister(0, 0);
  pub.unregister(1, 0);
  REQUIRE(pub.wait_for_acks(milliseconds(20000)));

  // The early reader still has all three; the two unregistered are not disposed, only without writer.
  std::map<Key, std::uint32_t> state;
  for (auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
       std::chrono::steady_clock::now() < until && (state.size() < 3 || state[{0, 0}] != DDS_IST_NOT_ALIVE_NO_WRITERS ||
                                                     state[{1, 0}] != DDS_IST_NOT_ALIVE_NO_WRITERS);) {
    void* samples[8] = {};
    dds_sample_info_t info[8];
    const dds_return_t n = dds_read(early, samples, info, 8, 8);
    REQUIRE(n >= 0);
    for (dds_return_t i = 0; i < n; ++i) {
      if (!info[i].valid_data) continue;
      const auto* t = static_cast<const pceslam_msg_MapTile*>(samples[i]);
      state[{t->x, t->y}] = info[i].instance_state;
    }
    dds_return_loan(early, samples, n);
    std::this_thread::sleep_for(milliseconds(20));
  }
  CHECK(state.size() == 3);
  CHECK(state[{0, 0}] == DDS_IST_NOT_ALIVE_NO_WRITERS);
  CHECK(state[{1, 0}] == DDS_IST_NOT_ALIVE_NO_WRITERS);
  CHECK(state[{2, 0}] == DDS_IST_ALIVE);

  // A late joiner gets only the registered tile: the writer kept nothing else.
  tr::Subscriber late(cfg, tr::Topic::map_tile);
  tr::MapTileSample got;
  REQUIRE(late.take(got, milliseconds(20000)));
  CHECK(got.x == 2);
  CHECK_FALSE(late.take(got, milliseconds(1000)));
  CHECK(pub.readers_matched() == 2);  // which is how the daemon knows to write the others again
  // Written again and unregistered at once, a tile reaches the late joiner all the same.
  pub.publish(test_tile(0, 0, 1));
  pub.unregister(0, 0);
  REQUIRE(late.take(got, milliseconds(20000)));
  require_same_tile(got, test_tile(0, 0, 1));
}

TEST_CASE("map tiles: a tile without 3 xyz values per intensity is refused", "[transport][map]") {
  const auto cfg = loopback_config("map-bad");
  tr::MapPublisher pub(cfg);
  tr::MapTileSample bad = test_tile(1, 1, 1);
  bad.xyz.pop_back();
  CHECK_THROWS_AS(pub.publish(bad), std::invalid_argument);
  CHECK_THROWS_WITH(pub.publish(bad), Contains("not 3 per point"));

  // The same from a writer that does not check: take() reports it and goes on with the next.
  RawDomain raw(cfg);
  const auto qos = map_tile_qos();
  const dds_entity_t writer = raw.writer("pceslam/map_tile", pceslam_msg_MapTile_desc, qos.get());
  tr::Subscriber sub(cfg, tr::Topic::map_tile);
  REQUIRE(wait_for_reader(writer, std::chrono::seconds(20)));
  std::vector<std::uint16_t> xyz = {1, 2, 3, 4};
  std::vector<std::uint8_t> intensity = {9};
  pceslam_msg_MapTile msg{};
  msg.x = 5;
  msg.xyz = {4, 4, xyz.data(), false};
  msg.intensity = {1, 1, intensity.data(), false};
  REQUIRE(dds_write(writer, &msg) == DDS_RETCODE_OK);
  tr::MapTileSample got;
  CHECK_THROWS_WITH(sub.take(got, milliseconds(5000)), Contains("4 xyz values for 1 intensities"));
  msg.x = 6;
  msg.xyz._length = 3;
  REQUIRE(dds_write(writer, &msg) == DDS_RETCODE_OK);
  REQUIRE(sub.take(got, milliseconds(5000)));
  CHECK(got.x == 6);
  CHECK(got.xyz == std::vector<std::uint16_t>{1, 2, 3});
}

TEST_CASE("map tiles: take on another topic is a logic error", "[transport][map]") {
  const auto cfg = loopback_config("map-wrong-take");
  tr::Subscriber tiles(cfg, tr::Topic::map_tile);
  tr::Subscriber pose(cfg, tr::Topic::pose);
  tr::PoseSample p;
  tr::MapTileSample t;
  tr::MapCloudSample c;
  CHECK_THROWS_AS(tiles.take(p, milliseconds(1)), std::logic_error);
  CHECK_THROWS_AS(tiles.take(c, milliseconds(1)), std::logic_error);
  CHECK_THROWS_AS(pose.take(t, milliseconds(1)), std::logic_error);
}

TEST_CASE("map tiles: serialized_size_bytes is what Cyclone puts on the wire", "[transport][map]") {
  const auto cfg = loopback_config("map-size");
  tr::MapPublisher pub(cfg);
  // Point counts 0..4 cover every padding of xyz (2 bytes each) and intensity (1 byte each).
  std::map<Key, std::size_t> expected;
  for (std::int32_t n = 0; n <= 4; ++n) {
    tr::MapTileSample t = test_tile(n, 0, 1);
    t.xyz.resize(3 * static_cast<std::size_t>(n));
    t.intensity.resize(static_cast<std::size_t>(n));
    pub.publish(t);
    expected[{t.x, t.y}] = tr::serialized_size_bytes(t);
  }
  pub.publish(test_tile(7, 7, 1));
  expected[{7, 7}] = tr::serialized_size_bytes(test_tile(7, 7, 1));
  CHECK(expected[{0, 0}] == 4 + 52);  // 44 bytes of fixed members, two sequence lengths

  RawDomain raw(cfg);
  const auto qos = map_tile_qos();
  const dds_entity_t reader = raw.reader("pceslam/map_tile", pceslam_msg_MapTile_desc, qos.get());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    const auto bytes = take_serialized(reader, milliseconds(20000));
    REQUIRE(bytes.size() >= 12);
    // Little-endian CDR (XCDR1), then the key: x and y at the start of the body.
    CHECK(bytes[0] == 0x00);
    CHECK(bytes[1] == 0x01);
    std::int32_t x = 0, y = 0;
    std::memcpy(&x, bytes.data() + 4, 4);
    std::memcpy(&y, bytes.data() + 8, 4);
    INFO("tile " << x << "," << y);
    CHECK(bytes.size() == expected[{x, y}]);
  }
}
