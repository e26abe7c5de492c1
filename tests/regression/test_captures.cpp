// The other real captures in ../shared/data: their SOURCE.md figures, SHA-256 pinned.
#include <catch2/catch.hpp>

#include "support/support.hpp"

using namespace pceslam::drivers;
using pceslam::test::decode_capture;
using pceslam::test::require_pinned;
using pceslam::test::shared_data;

namespace {

struct Capture {
  const char* path;
  const char* sha256;
  SensorModel model;
  std::uint8_t product;
  std::uint64_t data_packets;
  std::uint64_t position_packets;
  std::uint64_t valid_fixes;
  std::vector<std::size_t> frames;  ///< non-zero returns per azimuth-wrap frame, partial ends included
  std::uint64_t truncated_records;
};

const std::vector<Capture> kCaptures = {
    {"velodyne-mrpt-testdata/sample_velodyne_vlp16_gps.pcap",
     "d5fbb7373aba06181e9085698598c3f05a376dbacc53a68f829feb68a0209a6a", SensorModel::vlp16, 0x22, 293, 57, 57,
     {14522, 18561, 18554, 18482, 3367}, 0},
    {"velodyne-mrpt-testdata/sample_velodyne_hdl32.pcap",
     "53f747b324450961fc7107883b6747933b269d24bc3bdbcf8f238d164a83b242", SensorModel::hdl32e, 0x21, 500, 0, 0,
     {23216, 57734, 57882, 7873}, 0},
    {"velodyne-opendavinci-vlp16-downtown/sampleShort.pcap",
     "8450c1c62d9a8bd7b97f3a42a59d0b4287bafafe7efba16ac0a065eb47412397", SensorModel::vlp16, 0x22, 291, 56, 56,
     {7924, 22691, 22541, 22637, 11736}, 1},
    {"velodyne-opendavinci-vlp16-downtown/sampleShort.trimmed.pcap",
     "bd0c2e148ce35e918d2ef1cc4f5f7572af14197ad3d4fe7a9e7af1212a7aee8d", SensorModel::vlp16, 0x22, 291, 56, 56,
     {7924, 22691, 22541, 22637, 11736}, 0},
    {"velodyne-rust-lidar-utils/velodyne_vlp16.pcap",
     "285e6408802ff628cf60fcfe17f05357519a7c84e68c94b9c292ee1251071916", SensorModel::vlp16, 0x21, 84, 16, 0, {}, 0},
    {"velodyne-rust-lidar-utils/velodyne_example.pcap",
     "34632486672291e45052c9e89a4fea880d09f29e6ef8cabc455cc4bdacdf87ff", SensorModel::vlp16, 0x22, 84, 0, 0, {}, 0},
    {"velodyne-rust-lidar-utils/hdl32_example.pcap",
     "5a64aff7ed6981b530cc86f5e847f0c2b8a4a680d44784b4a591a964ee07a93e", SensorModel::hdl32e, 0x21, 876, 100, 100,
     {16295, 43908, 44157, 44150, 44590, 44541, 14416}, 0},
    {"velodyne-rust-lidar-utils/velodyne_vlp32__actually_hdl32e.pcap",
     "1ecbd133a86f266bf0678e0d8aa557fcf082af56e5453457b36d5b6b965c45b8", SensorModel::hdl32e, 0x21, 91, 9, 9, {}, 0},
};

}  // namespace

TEST_CASE("Every capture decodes to its SOURCE.md figures", "[regression][captures]") {
  for (const Capture& c : kCaptures) {
    SECTION(c.path) {
      require_pinned(shared_data(c.path), c.sha256);
      AssemblerConfig cfg;
      cfg.emit_partial = true;
      cfg.decoder.min_range_m = 0.0;
      const auto d = decode_capture(shared_data(c.path), cfg);
      CHECK(d.stats.model == c.model);
      CHECK(d.stats.product_byte == c.product);
      CHECK(d.stats.data_packets == c.data_packets);
      CHECK(d.stats.position_packets == c.position_packets);
      CHECK(d.stats.valid_fixes == c.valid_fixes);
      CHECK(d.fixes.size() == c.valid_fixes);
      CHECK(d.source.drops[DropReason::truncated_record] == c.truncated_records);
      CHECK(d.source.warning.empty() == (c.truncated_records == 0));
      CHECK(d.stats.duplicates == 0);
      CHECK(d.stats.late == 0);
      if (!c.frames.empty()) {
        std::vector<std::size_t> got;
        for (const auto& s : d.sweeps) got.push_back(s.points.size());
        CHECK(got == c.frames);
      }
      for (const auto& s : d.sweeps) {
        for (const auto& p : s.points) REQUIRE((std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z)));
      }
    }
  }
}

TEST_CASE("MRPT VLP-16: PPS locked, high-precision RMC, GPS time", "[regression][captures]") {
  const auto d = decode_capture(shared_data("velodyne-mrpt-testdata/sample_velodyne_vlp16_gps.pcap"), {});
  CHECK(d.stats.pps == PpsStatus::locked);
  CHECK(d.stats.gps_time);
  REQUIRE(d.fixes.size() == 57);
  const GpsFix& f = d.fixes.front();
  CHECK(f.latitude_deg == Approx(36.0 + 49.7478558 / 60.0).epsilon(1e-12));
  CHECK(f.longitude_deg == Approx(-(2.0 + 24.4542928 / 60.0)).epsilon(1e-12));
  CHECK(*f.utc_ns == 1453364282LL * 1'000'000'000LL);
  // The sensor clock, anchored on GPS, agrees with the fix to well under a second.
  CHECK(std::llabs(f.stamp_ns - *f.utc_ns) < 1'000'000'000LL);
  CHECK(d.stats.rpm == Approx(600.0).epsilon(0.02));
  // 3 whole rotations between the partial ends (the partial ones are dropped by default).
  CHECK(d.sweeps.size() == 3);
}

TEST_CASE("OpenDaVINCI downtown: moving at 10.3 kn", "[regression][captures]") {
  const auto d = decode_capture(shared_data("velodyne-opendavinci-vlp16-downtown/sampleShort.trimmed.pcap"), {});
  REQUIRE(d.fixes.size() == 56);
  CHECK(*d.fixes.front().speed_mps == Approx(10.3 * 1852.0 / 3600.0));
  CHECK(*d.fixes.front().course_deg == Approx(188.2));
  CHECK(d.stats.pps == PpsStatus::locked);
}
