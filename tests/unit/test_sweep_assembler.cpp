#include <algorithm>
#include <cmath>
#include <catch2/catch.hpp>
#include <cstdio>
#include <random>

#include "pceslam/drivers/packet_writer.hpp"
#include "support/support.hpp"

using namespace pceslam::drivers;
using pceslam::test::decode_datagrams;
using pceslam::test::synthetic_vlp16;

namespace {

/// 600 rpm: 75.35 packets per rotation; 400 packets = 5.3 rotations starting at 10 degrees.
std::vector<Datagram> stream() { return synthetic_vlp16(400, 600.0, 1'000'000'000U); }

std::vector<std::size_t> point_counts(const std::vector<Sweep>& s) {
  std::vector<std::size_t> n;
  for (const auto& x : s) n.push_back(x.points.size());
  return n;
}

}  // namespace

TEST_CASE("A clean stream gives whole rotations cut at the configured azimuth", "[sweep]") {
  AssemblerConfig cfg;
  const auto d = decode_datagrams(stream(), cfg);
  // 5.3 rotations from 10 degrees: cuts at 0 degrees give 4 whole sweeps between a partial first and a partial last one (dropped).
  REQUIRE(d.sweeps.size() == 4);
  CHECK(d.stats.partial_sweeps == 2);
  CHECK(d.stats.drops[DropReason::partial_sweep] == 2);
  for (const auto& s : d.sweeps) {
    CHECK_FALSE(s.partial);
    CHECK(s.rpm == Approx(600.0).epsilon(0.005));
    CHECK(s.stats.expected_packets == Approx(75.35).epsilon(0.01));
    CHECK(s.stats.packets >= 75);
    CHECK(s.stats.packets <= 76);
    CHECK(s.stats.gaps == 0);
    CHECK(s.model == SensorModel::vlp16);
    CHECK(std::is_sorted(s.points.begin(), s.points.end(),
                         [](const Point& a, const Point& b) { return a.stamp_ns < b.stamp_ns; }));
    CHECK(s.points.front().stamp_ns >= s.start_ns);
    CHECK(s.points.back().stamp_ns < s.end_ns);
    // Every point within the sweep's rotation: whole rotations hold 75.35 x 384 points.
    CHECK(s.points.size() == Approx(75.35 * 384).margin(400));
  }
  for (std::size_t i = 1; i < d.sweeps.size(); ++i) CHECK(d.sweeps[i].start_ns == d.sweeps[i - 1].end_ns);
  CHECK(d.stats.rpm == Approx(600.0).epsilon(0.005));
}

TEST_CASE("The cut azimuth is configurable", "[sweep]") {
  AssemblerConfig cfg;
  cfg.cut_azimuth_deg = 180.0;
  cfg.emit_partial = true;
  const auto d = decode_datagrams(stream(), cfg);
  REQUIRE(d.sweeps.size() >= 5);
  // The first complete sweep starts at the first block at or past 180 degrees.
  const Sweep& s = d.sweeps[1];
  REQUIRE_FALSE(s.partial);
  const Point& first = s.points.front();
  const double az = std::atan2(-static_cast<double>(first.y), static_cast<double>(first.x)) * 180.0 / 3.14159265358979;  // clockwise from forward
  CHECK((az > 179.0 || az < -179.0));
}

TEST_CASE("Lost packets are counted as gaps, and the sweep is still cut right", "[sweep][loss]") {
  auto s = stream();
  // Lose 3 packets in the middle of the second rotation and 1 in the fourth.
  s.erase(s.begin() + 120, s.begin() + 123);
  s.erase(s.begin() + 270);
  AssemblerConfig cfg;
  const auto d = decode_datagrams(s, cfg);
  REQUIRE(d.sweeps.size() == 4);
  CHECK(d.stats.gaps == 2);
  CHECK(d.stats.missing_packets == 4);
  std::uint64_t gaps = 0, missing = 0;
  for (const auto& x : d.sweeps) {
    gaps += x.stats.gaps;
    missing += x.stats.missing_packets;
    CHECK(x.rpm == Approx(600.0).epsilon(0.005));
  }
  CHECK(gaps == 2);
  CHECK(missing == 4);
  const auto clean = decode_datagrams(stream(), cfg);
  CHECK(d.sweeps[0].points.size() == clean.sweeps[0].points.size() - 3 * 384);
}

TEST_CASE("Duplicated packets are dropped and counted", "[sweep][dup]") {
  auto s = stream();
  s.insert(s.begin() + 100, s[99]);   // immediate duplicate
  s.insert(s.begin() + 200, s[150]);  // duplicate long after (beyond the reorder window)
  AssemblerConfig cfg;
  const auto d = decode_datagrams(s, cfg);
  const auto clean = decode_datagrams(stream(), cfg);
  CHECK(d.stats.duplicates == 2);
  CHECK(d.stats.drops[DropReason::duplicate] == 2);
  CHECK(point_counts(d.sweeps) == point_counts(clean.sweeps));
}

TEST_CASE("Reordered packets within the window are put back in order", "[sweep][reorder]") {
  auto s = stream();
  std::mt19937 rng(7);
  // Shuffle within groups of 4: each packet moves at most 3 places.
  for (std::size_t i = 0; i + 4 <= s.size(); i += 4) std::shuffle(s.begin() + static_cast<std::ptrdiff_t>(i), s.begin() + static_cast<std::ptrdiff_t>(i + 4), rng);
  AssemblerConfig cfg;
  cfg.reorder_window = 8;  // behind a switch that reorders
  const auto d = decode_datagrams(s, cfg);
  const auto clean = decode_datagrams(stream(), cfg);
  CHECK(d.stats.out_of_order > 50);
  CHECK(d.stats.late == 0);
  CHECK(d.stats.gaps == 0);
  REQUIRE(point_counts(d.sweeps) == point_counts(clean.sweeps));
  for (std::size_t i = 0; i < d.sweeps.size(); ++i) {
    CHECK(d.sweeps[i].start_ns == clean.sweeps[i].start_ns);
    CHECK(std::is_sorted(d.sweeps[i].points.begin(), d.sweeps[i].points.end(),
                         [](const Point& a, const Point& b) { return a.stamp_ns < b.stamp_ns; }));
  }
}

TEST_CASE("A packet later than the window is dropped as late", "[sweep][reorder]") {
  auto s = stream();
  const Datagram moved = s[50];
  s.erase(s.begin() + 50);
  s.insert(s.begin() + 80, moved);  // 30 places late, window 8
  AssemblerConfig cfg;
  cfg.reorder_window = 8;
  const auto d = decode_datagrams(s, cfg);
  CHECK(d.stats.late == 1);
  CHECK(d.stats.drops[DropReason::late] == 1);
  CHECK(d.stats.gaps == 1);
}

TEST_CASE("Without a reorder window the packet holding the cut completes its sweep at once", "[sweep][reorder]") {
  const auto s = stream();
  // Each sweep with how many packets had been pushed when it came out.
  const auto assemble = [&s](std::size_t window) {
    AssemblerConfig cfg;
    cfg.reorder_window = window;
    std::vector<std::pair<Sweep, std::size_t>> out;
    std::size_t pushed = 0;
    SweepAssembler a(cfg, [&](Sweep&& w) { out.emplace_back(std::move(w), pushed); });
    for (const auto& d : s) {
      ++pushed;
      a.push_data(d.payload(), d.receive_ns);
    }
    a.finish();
    return out;
  };
  const auto none = assemble(0), eight = assemble(8);
  REQUIRE(none.size() == 4);
  REQUIRE(eight.size() == 4);
  for (std::size_t i = 0; i < none.size(); ++i) {
    const auto& [sweep, pushed] = none[i];
    CHECK(sweep.points.size() == eight[i].first.points.size());
    CHECK(sweep.end_ns == eight[i].first.end_ns);
    CHECK(pushed + 8 == eight[i].second);
    CHECK(sweep.completed_receive_ns == s[pushed - 1].receive_ns);
    // The packet just pushed holds the cut: the sweep's last point is in it or the one before.
    CHECK(sweep.end_ns - sweep.points.back().stamp_ns < 1'327'104);
  }
  // Any packet out of order is now late.
  auto swapped = s;
  std::swap(swapped[100], swapped[101]);
  AssemblerConfig cfg;
  cfg.reorder_window = 0;
  const auto d = decode_datagrams(swapped, cfg);
  CHECK(d.stats.late == 1);
  CHECK(d.stats.gaps == 1);
}

TEST_CASE("Rotation rate is measured across 300-1200 rpm", "[sweep]") {
  for (double rpm : {300.0, 900.0, 1200.0}) {
    const auto d = decode_datagrams(synthetic_vlp16(800, rpm, 5'000'000U), AssemblerConfig{});
    REQUIRE(d.sweeps.size() >= 2);
    for (const auto& s : d.sweeps) CHECK(s.rpm == Approx(rpm).epsilon(0.01));
  }
}

TEST_CASE("Early VLP-16 firmware (product 0x21) is told from an HDL-32E by its packet period", "[sweep][model]") {
  auto s = stream();
  for (auto& g : s) g.bytes[kProductOffset] = 0x21;
  const auto d = decode_datagrams(s, AssemblerConfig{});
  REQUIRE(d.stats.model == SensorModel::vlp16);
  REQUIRE(d.sweeps.size() == 4);
  AssemblerConfig forced;
  forced.model = SensorModel::hdl32e;
  CHECK(decode_datagrams(s, forced).stats.model == SensorModel::hdl32e);
}

TEST_CASE("Hour rollover inside a sweep keeps time monotonic", "[sweep][time]") {
  // Start 0.2 s before the top of the hour.
  const auto d = decode_datagrams(synthetic_vlp16(400, 600.0, 3'599'800'000U), AssemblerConfig{});
  REQUIRE(d.sweeps.size() == 4);
  for (std::size_t i = 1; i < d.sweeps.size(); ++i) {
    CHECK(d.sweeps[i].start_ns > d.sweeps[i - 1].start_ns);
    CHECK(d.sweeps[i].start_ns - d.sweeps[i - 1].start_ns == Approx(1e8).epsilon(0.01));
  }
  CHECK(d.stats.gaps == 0);
}

TEST_CASE("A corrupt stamp far from the stream is dropped, a confirmed clock jump is followed", "[sweep][time]") {
  auto s = stream();
  write_u32_le(std::span<std::uint8_t>(s[100].bytes.data(), kDataPacketSize), kStampOffset, 2'000'000'000U);
  const auto d = decode_datagrams(s, AssemblerConfig{});
  CHECK(d.stats.drops[DropReason::bad_timestamp] == 1);
  CHECK(d.stats.time_jumps == 0);
  CHECK(d.sweeps.size() == 4);

  // The sensor restarts: stamps continue 20 minutes later.
  auto a = synthetic_vlp16(200, 600.0, 1'000'000'000U);
  auto b = synthetic_vlp16(300, 600.0, 2'200'000'000U);
  for (auto& g : b) g.receive_ns += 1'200'000'000'000LL;
  a.insert(a.end(), b.begin(), b.end());
  const auto j = decode_datagrams(a, AssemblerConfig{});
  CHECK(j.stats.time_jumps == 1);
  CHECK(j.stats.drops[DropReason::bad_timestamp] == AssemblerConfig{}.jump_confirmations - 1);
  CHECK(j.sweeps.size() >= 3);
}

TEST_CASE("flush_pending hands on the packets held for reordering and the sweep they complete", "[sweep][reorder]") {
  AssemblerConfig cfg;
  cfg.reorder_window = 8;
  // 2 rotations and 4 packets from 10 degrees: the second cut falls among the last 8 packets,
  // which the reorder window still holds when the stream goes quiet.
  const auto packets = synthetic_vlp16(155, 600.0, 1'000'000'000U);
  std::vector<Sweep> out;
  SweepAssembler a(cfg, [&out](Sweep&& s) { out.push_back(std::move(s)); });
  for (const auto& d : packets) a.push_data(d.payload(), d.receive_ns);
  CHECK(out.empty());
  a.flush_pending();
  REQUIRE(out.size() == 1);
  CHECK_FALSE(out[0].partial);
  CHECK(out[0].stats.packets >= 75);
  CHECK(out[0].completed_receive_ns == packets.back().receive_ns);
  // The stream goes on: nothing is lost or doubled.
  const double next_azimuth = std::fmod(10.0 + 155 * 1327.104e-6 * 3600.0, 360.0);  // 600 rpm: 3600 deg/s
  const auto more = synthetic_vlp16(80, 600.0, 1'000'000'000U + static_cast<std::uint32_t>(155 * 1327.104), 5000, next_azimuth);
  for (const auto& d : more) a.push_data(d.payload(), d.receive_ns);
  a.finish();
  REQUIRE(out.size() == 2);
  CHECK(a.stats().late == 0);
  CHECK(a.stats().duplicates == 0);
}

TEST_CASE("Live: GPS anchoring the clock to another hour than the host's rebases the stream, losing nothing", "[sweep][time]") {
  // The host thinks it is 2023-11-14 22:13 UTC; the sensor's clock is 1000 s past an hour that
  // GPS says is 2023-11-15 01:00, three hours later.
  auto packets = synthetic_vlp16(400, 600.0, 1'000'000'000U);
  std::string nmea = "GPRMC,011640,A,4807.038,N,01131.000,E,0.0,0.0,151123,,,A";
  std::uint8_t sum = 0;
  for (const char c : nmea) sum ^= static_cast<std::uint8_t>(c);
  char tail[8];
  std::snprintf(tail, sizeof(tail), "*%02X\r\n", sum);
  nmea = "$" + nmea + tail;
  const auto pos = build_position_packet(1'000'000'000U, PpsStatus::locked, nmea);
  Datagram g;
  std::copy(pos.begin(), pos.end(), g.bytes.begin());
  g.size = static_cast<std::uint32_t>(pos.size());
  g.stream = Stream::position;
  g.receive_ns = packets[100].receive_ns;
  std::vector<Datagram> with_fix(packets.begin(), packets.begin() + 100);
  with_fix.push_back(g);
  with_fix.insert(with_fix.end(), packets.begin() + 100, packets.end());

  const auto plain = decode_datagrams(packets, AssemblerConfig{});
  const auto fixed = decode_datagrams(with_fix, AssemblerConfig{});
  INFO("bad_timestamp drops: " << fixed.stats.drops[DropReason::bad_timestamp]);
  CHECK(fixed.stats.drops[DropReason::bad_timestamp] == 0);
  CHECK(fixed.stats.time_jumps == 0);
  CHECK(fixed.stats.time_rebases == 1);
  CHECK(fixed.stats.gps_time);
  REQUIRE(fixed.sweeps.size() == plain.sweeps.size());
  constexpr std::int64_t kThreeHours = 3LL * 3600 * 1'000'000'000;
  for (std::size_t i = 0; i < plain.sweeps.size(); ++i) {
    CHECK(fixed.sweeps[i].points.size() == plain.sweeps[i].points.size());
    CHECK(fixed.sweeps[i].start_ns == plain.sweeps[i].start_ns + kThreeHours);
    CHECK(fixed.sweeps[i].points.front().stamp_ns == plain.sweeps[i].points.front().stamp_ns + kThreeHours);
  }
}
