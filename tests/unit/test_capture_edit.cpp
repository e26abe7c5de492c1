// Lost data made to order (capture_edit.hpp): which packets each kind of loss removes, and
// the errors of a bad specification.
#include <catch2/catch.hpp>

#include <array>
#include <cstdint>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <vector>

#include "pceslam/drivers/capture_edit.hpp"
#include "pceslam/drivers/packet_writer.hpp"
#include "pceslam/drivers/pcap_source.hpp"
#include "support/support.hpp"

namespace drv = pceslam::drivers;

namespace {

constexpr std::int64_t kT0 = 1'700'000'000'000'000'000LL;
constexpr std::int64_t kDataPeriodNs = 1'327'104;  // VLP-16, strongest return

/// 10 s of a VLP-16's traffic: a data packet every 1.327 ms, a position packet after every 14th.
std::filesystem::path make_capture(const std::string& name) {
  const auto path = pceslam::test::scratch_dir("capture-edit") / name;
  drv::PcapWriter w(path);
  const drv::DataPacketBuilder data(drv::ReturnMode::strongest, 0x22);
  const auto position = drv::build_position_packet(0, drv::PpsStatus::locked, drv::nmea_sentence("GPRMC,,V,,,,,,,,,,N"));
  for (std::int64_t i = 0; i * kDataPeriodNs < 10'000'000'000LL; ++i) {
    w.write_udp(kT0 + i * kDataPeriodNs, 2368, data.bytes());
    if (i % 14 == 13) w.write_udp(kT0 + i * kDataPeriodNs + 1000, 8308, position);
  }
  w.flush();
  return path;
}

/// Data and position packets in a capture, and the data packets' stamps.
struct Counted {
  std::size_t data = 0, position = 0;
  std::vector<std::int64_t> data_ns;
};
Counted count(const std::filesystem::path& path) {
  drv::PcapConfig c;
  c.path = path.string();
  c.rate = 0.0;
  drv::PcapSource src(c);
  Counted out;
  std::vector<drv::Datagram> batch(64);
  while (!src.at_end()) {
    const std::size_t n = src.read(batch);
    for (std::size_t i = 0; i < n; ++i) {
      if (batch[i].stream == drv::Stream::data) {
        ++out.data;
        out.data_ns.push_back(batch[i].receive_ns);
      } else if (batch[i].stream == drv::Stream::position) {
        ++out.position;
      }
    }
  }
  return out;
}

}  // namespace

TEST_CASE("packet loss specifications parse, and bad ones name what is wrong", "[drivers][capture_edit]") {
  const auto b = drv::parse_packet_loss("burst:50/2");
  CHECK(b.kind == drv::PacketLoss::Kind::burst);
  CHECK(b.count == 50);
  CHECK(b.every_s == 2.0);
  const auto w = drv::parse_packet_loss("window:1/20@10");
  CHECK(w.kind == drv::PacketLoss::Kind::window);
  CHECK(w.duration_s == 1.0);
  CHECK(w.every_s == 20.0);
  CHECK(w.at_s == 10.0);
  const auto r = drv::parse_packet_loss("random:0.1/7");
  CHECK(r.probability == 0.1);
  CHECK(r.seed == 7);
  const auto s = drv::parse_packet_loss("silence:10@20");
  CHECK(s.kind == drv::PacketLoss::Kind::silence);
  CHECK_THROWS_WITH(drv::parse_packet_loss("burst:50"), Catch::Contains("EVERY_S"));
  CHECK_THROWS_WITH(drv::parse_packet_loss("random:1.5"), Catch::Contains("at most 1"));
  CHECK_THROWS_WITH(drv::parse_packet_loss("window:x/20"), Catch::Contains("'x'"));
  CHECK_THROWS_WITH(drv::parse_packet_loss("silence:10"), Catch::Contains("@AT_S"));
  CHECK_THROWS_WITH(drv::parse_packet_loss("drop:3"), Catch::Contains("unknown kind 'drop'"));
  CHECK_THROWS_WITH(drv::parse_packet_loss("burst:5/0"), Catch::Contains("above 0"));
}

TEST_CASE("each kind of loss removes the packets it says and keeps the rest as they were", "[drivers][capture_edit]") {
  const auto in = make_capture("in.pcap");
  const Counted all = count(in);
  REQUIRE(all.data == 7536);
  REQUIRE(all.position == 538);
  const auto dir = in.parent_path();

  SECTION("burst: 50 consecutive data packets every 2 s") {
    const auto st = drv::remove_packets(in, dir / "burst.pcap", drv::parse_packet_loss("burst:50/2"));
    const Counted c = count(dir / "burst.pcap");
    CHECK(st.data_packets == all.data);
    CHECK(st.data_removed == 4 * 50);  // at 2, 4, 6 and 8 s
    CHECK(c.data == all.data - 200);
    CHECK(c.position == all.position);
    // The holes: 51 periods between the packets either side of each.
    std::size_t holes = 0;
    for (std::size_t i = 1; i < c.data_ns.size(); ++i) holes += c.data_ns[i] - c.data_ns[i - 1] == 51 * kDataPeriodNs ? 1U : 0U;
    CHECK(holes == 4);
  }
  SECTION("window: all data packets of 1 s every 4 s, from 1 s on") {
    const auto st = drv::remove_packets(in, dir / "window.pcap", drv::parse_packet_loss("window:1/4@1"));
    const Counted c = count(dir / "window.pcap");
    CHECK(st.position_removed == 0);
    // [1, 2), [5, 6) and [9, 10): 3 s of data packets.
    CHECK(std::abs(static_cast<double>(st.data_removed) - 3.0e9 / kDataPeriodNs) <= 3.0);
    for (const auto t : c.data_ns) {
      const double s = static_cast<double>(t - kT0) * 1e-9;
      CHECK_FALSE(((s >= 1 && s < 2) || (s >= 5 && s < 6) || (s >= 9 && s < 10)));
    }
  }
  SECTION("silence: every packet for 3 s") {
    const auto st = drv::remove_packets(in, dir / "silence.pcap", drv::parse_packet_loss("silence:3@4"));
    const Counted c = count(dir / "silence.pcap");
    CHECK(st.position_removed > 0);
    CHECK(c.position == all.position - st.position_removed);
    CHECK(std::abs(static_cast<double>(st.data_removed) - 3.0e9 / kDataPeriodNs) <= 1.0);
  }
  SECTION("random: the share asked for, the same packets for the same seed") {
    const auto st = drv::remove_packets(in, dir / "r1.pcap", drv::parse_packet_loss("random:0.1/3"));
    const auto st2 = drv::remove_packets(in, dir / "r2.pcap", drv::parse_packet_loss("random:0.1/3"));
    CHECK(std::abs(static_cast<double>(st.data_removed) / static_cast<double>(all.data) - 0.1) < 0.02);
    CHECK(count(dir / "r1.pcap").data_ns == count(dir / "r2.pcap").data_ns);
    CHECK(st2.data_removed == st.data_removed);
  }
  SECTION("a file that is not a capture is an error naming it") {
    const auto bad = dir / "not-a-capture.pcap";
    { std::ofstream(bad) << "hello"; }
    CHECK_THROWS_WITH(drv::remove_packets(bad, dir / "x.pcap", drv::parse_packet_loss("random:0.1")), Catch::Contains("not-a-capture.pcap"));
  }
}
