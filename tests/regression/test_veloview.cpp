// VeloView's own decoder expectations (../shared/data/velodyne-veloview-testdata/*.test.expected.txt).
#include <catch2/catch.hpp>
#include <fstream>
#include <map>
#include <sstream>

#include "support/support.hpp"

using namespace pceslam::drivers;
using pceslam::test::decode_capture;
using pceslam::test::require_pinned;
using pceslam::test::shared_data;

namespace {

struct Oracle {
  std::size_t frame_count = 0;
  std::map<std::size_t, std::size_t> point_count;
  struct Value {
    std::size_t frame, id;
    double x, y, z;
    int intensity;
  };
  std::vector<Value> values;
};

/// VeloView TestReader format: frame_count N; frame K; point_count N; point_values id x y z i dual.
Oracle read_oracle(const std::filesystem::path& p) {
  Oracle o;
  std::ifstream in(p);
  std::string word;
  std::size_t frame = 0;
  while (in >> word) {
    if (word == "frame_count") {
      in >> o.frame_count;
    } else if (word == "frame") {
      in >> frame;
    } else if (word == "point_count") {
      in >> o.point_count[frame];
    } else if (word == "point_values") {
      Oracle::Value v{};
      int dual = 0;
      v.frame = frame;
      in >> v.id >> v.x >> v.y >> v.z >> v.intensity >> dual;
      o.values.push_back(v);
    }
  }
  return o;
}

void check_against_oracle(const std::string& pcap, const std::string& pcap_sha, const std::string& oracle,
                          const std::string& oracle_sha, std::size_t expected_values) {
  require_pinned(shared_data(pcap), pcap_sha);
  require_pinned(shared_data(oracle), oracle_sha);
  const Oracle o = read_oracle(shared_data(oracle));
  REQUIRE(o.values.size() == expected_values);
  AssemblerConfig cfg;
  cfg.emit_partial = true;                 // VeloView counts the partial first and last frames
  cfg.decoder.vertical_offsets = false;    // VeloView's XML calibrations set them to 0
  cfg.decoder.min_range_m = 0.0;           // VeloView drops only zero-range returns
  // VeloView (2014) takes one azimuth per firing sequence: the block's, and for the VLP-16's
  // second sequence the middle of the gap. Per-laser interpolation (the default) moves
  // points by up to 0.2 degrees from that, so the oracle is checked in VeloView's mode.
  cfg.decoder.interpolation = AzimuthInterpolation::per_sequence;
  const auto d = decode_capture(shared_data(pcap), cfg);
  REQUIRE(d.sweeps.size() == o.frame_count);
  for (const auto& [frame, count] : o.point_count) {
    INFO("frame " << frame);
    CHECK(d.sweeps[frame].points.size() == count);
  }
  for (const auto& v : o.values) {
    INFO("frame " << v.frame << " point " << v.id);
    REQUIRE(v.id < d.sweeps[v.frame].points.size());
    const Point& p = d.sweeps[v.frame].points[v.id];
    // VeloView reports the manual's frame (x right, y forward); ours is x forward, y left.
    CHECK(-p.y == Approx(v.x).margin(2e-4));
    CHECK(p.x == Approx(v.y).margin(2e-4));
    CHECK(p.z == Approx(v.z).margin(2e-4));
    CHECK(p.intensity == v.intensity);
  }
}

}  // namespace

TEST_CASE("VeloView VLP-16 capture: 52 frames, point counts and point values", "[regression][veloview]") {
  check_against_oracle("velodyne-veloview-testdata/vlp-16-test-90deg-1-50-frames.pcap",
                       "a38739e33308fb6e5344a29cb117552dbd1477127a773e9010910b53d2645d8b",
                       "velodyne-veloview-testdata/vlp-16.test.expected.txt",
                       "ceea1402d2b1587bc15ddb571350598151baac4137798fc72afcb88dd08860da", 2);
}

TEST_CASE("VeloView HDL-32E capture: 19 frames, point counts and point values", "[regression][veloview]") {
  check_against_oracle("velodyne-veloview-testdata/monterey-first-100-packets.pcap",
                       "65fd6d3d282aa9c1eb13f04e58133b5137479bf0449277aae29cda9287f08a12",
                       "velodyne-veloview-testdata/monterey.test.expected.txt",
                       "431080b29389110ee91da9ec6936cce11bc7533600748769cc14df4c17d11ff3", 4);
}

TEST_CASE("VeloView captures: model inference, rates and position packets", "[regression][veloview]") {
  const auto vlp = decode_capture(shared_data("velodyne-veloview-testdata/vlp-16-test-90deg-1-50-frames.pcap"), {});
  CHECK(vlp.stats.product_byte == 0x21);
  CHECK(vlp.stats.model == SensorModel::vlp16);  // early firmware: inferred from the 1327 us period
  CHECK(vlp.stats.rpm == Approx(1200.0).epsilon(0.01));
  CHECK(vlp.stats.position_packets == 367);
  CHECK(vlp.stats.drops[DropReason::nmea_empty] == 367);
  CHECK(vlp.stats.valid_fixes == 0);
  CHECK(vlp.sweeps.size() == 50);

  const auto hdl = decode_capture(shared_data("velodyne-veloview-testdata/monterey-first-100-packets.pcap"), {});
  CHECK(hdl.stats.model == SensorModel::hdl32e);
  CHECK(hdl.stats.position_packets == 299);
  CHECK(hdl.stats.valid_fixes == 299);
  CHECK(hdl.stats.gps_time);
  REQUIRE_FALSE(hdl.fixes.empty());
  CHECK(hdl.fixes.front().latitude_deg == Approx(37.0 + 7.8324 / 60.0).margin(1e-3));
  CHECK(*hdl.fixes.front().speed_mps < 0.1);
  // GPS time: 2012-12-11 22:06 UTC.
  CHECK(hdl.sweeps.front().start_ns / 1'000'000'000LL / 3600 == 1355263560LL / 3600);
}
