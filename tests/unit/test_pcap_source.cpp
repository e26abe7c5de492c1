#include <pcap/pcap.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "pceslam/drivers/packet_writer.hpp"
#include "pceslam/drivers/pcap_source.hpp"

using namespace pceslam::drivers;
namespace fs = std::filesystem;

namespace {

fs::path temp_file(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / "pceslam-tests";
  fs::create_directories(dir);
  return dir / name;
}

/// IPv4 + UDP header and payload, no link layer.
std::vector<std::uint8_t> ipv4_udp(std::uint16_t port, std::size_t payload, std::uint16_t frag = 0x4000) {
  std::vector<std::uint8_t> f(20 + 8 + payload, 0xAB);
  const std::span<std::uint8_t> s(f);
  f[0] = 0x45;
  write_u16_be(s, 2, static_cast<std::uint16_t>(f.size()));
  write_u16_be(s, 6, frag);
  f[9] = 17;
  write_u16_be(s, 20, 443);  // any source port
  write_u16_be(s, 22, port);
  write_u16_be(s, 24, static_cast<std::uint16_t>(8 + payload));
  return f;
}

std::vector<std::uint8_t> with_prefix(std::vector<std::uint8_t> prefix, const std::vector<std::uint8_t>& ip) {
  prefix.insert(prefix.end(), ip.begin(), ip.end());
  return prefix;
}

std::vector<Datagram> read_all(const fs::path& p, SourceStats* stats = nullptr) {
  PcapConfig c;
  c.path = p.string();
  PcapSource src(c);
  std::vector<Datagram> out, batch(8);
  while (!src.at_end()) {
    const auto n = src.read(batch);
    out.insert(out.end(), batch.begin(), batch.begin() + static_cast<std::ptrdiff_t>(n));
  }
  if (stats != nullptr) *stats = src.stats();
  return out;
}

}  // namespace

TEST_CASE("pcap: Ethernet with and without VLAN tags, any source port", "[pcap]") {
  const fs::path p = temp_file("eth.pcap");
  {
    PcapWriter w(p);
    const std::vector<std::uint8_t> payload(kDataPacketSize, 0x11);
    w.write_udp(1'000'000'123, 2368, payload);
    // Two stacked VLAN tags (QinQ) in front of IPv4.
    std::vector<std::uint8_t> eth(12, 0xFF);
    for (int b : {0x88, 0xA8, 0x00, 0x05, 0x81, 0x00, 0x00, 0x07, 0x08, 0x00}) eth.push_back(static_cast<std::uint8_t>(b));
    const auto f = with_prefix(eth, ipv4_udp(8308, kPositionPacketSize));
    w.write_frame(2'000'000'000, f, static_cast<std::uint32_t>(f.size()));
    // ARP: not UDP.
    std::vector<std::uint8_t> arp(42, 0);
    arp[12] = 0x08;
    arp[13] = 0x06;
    w.write_frame(3'000'000'000, arp, 42);
  }
  SourceStats st;
  const auto d = read_all(p, &st);
  REQUIRE(d.size() == 2);
  CHECK(d[0].stream == Stream::data);
  CHECK(d[0].size == kDataPacketSize);
  CHECK(d[0].receive_ns == 1'000'000'123);  // nanosecond stamps survive
  CHECK(d[0].bytes[0] == 0x11);
  CHECK(d[1].stream == Stream::position);
  CHECK(d[1].size == kPositionPacketSize);
  CHECK(st.drops[DropReason::not_udp] == 1);
}

TEST_CASE("pcap: Linux cooked capture, raw IP and IPv6", "[pcap]") {
  const fs::path sll = temp_file("sll.pcap");
  {
    PcapWriter w(sll, DLT_LINUX_SLL);
    std::vector<std::uint8_t> h(16, 0);
    h[14] = 0x08;
    const auto f = with_prefix(h, ipv4_udp(2368, 100));
    w.write_frame(5, f, static_cast<std::uint32_t>(f.size()));
  }
  const auto a = read_all(sll);
  REQUIRE(a.size() == 1);
  CHECK(a[0].dst_port == 2368);
  CHECK(a[0].size == 100);

  const fs::path raw = temp_file("raw.pcap");
  {
    PcapWriter w(raw, DLT_RAW);
    const auto f = ipv4_udp(8308, 512);
    w.write_frame(5, f, static_cast<std::uint32_t>(f.size()));
    // IPv6 UDP.
    std::vector<std::uint8_t> v6(40 + 8 + 16, 0);
    v6[0] = 0x60;
    write_u16_be(v6, 4, 8 + 16);
    v6[6] = 17;
    write_u16_be(v6, 42, 2368);
    write_u16_be(v6, 44, 8 + 16);
    w.write_frame(6, v6, static_cast<std::uint32_t>(v6.size()));
    // An IPv4 fragment: not ours.
    const auto frag = ipv4_udp(2368, 64, 0x2000);
    w.write_frame(7, frag, static_cast<std::uint32_t>(frag.size()));
  }
  SourceStats st;
  const auto b = read_all(raw, &st);
  REQUIRE(b.size() == 2);
  CHECK(b[0].stream == Stream::position);
  CHECK(b[1].dst_port == 2368);
  CHECK(b[1].size == 16);
  CHECK(st.drops[DropReason::not_udp] == 1);
}

TEST_CASE("pcap: a truncated last record is reported, not fatal", "[pcap]") {
  const fs::path p = temp_file("trunc.pcap");
  {
    PcapWriter w(p);
    const std::vector<std::uint8_t> payload(kDataPacketSize, 0x22);
    for (int i = 0; i < 3; ++i) w.write_udp(i * 1'000'000, 2368, payload);
  }
  fs::resize_file(p, fs::file_size(p) - 500);
  SourceStats st;
  const auto d = read_all(p, &st);
  CHECK(d.size() == 2);
  CHECK(st.drops[DropReason::truncated_record] == 1);
  CHECK_FALSE(st.warning.empty());
}

TEST_CASE("pcap: a snaplen-cut datagram is dropped as truncated", "[pcap]") {
  const fs::path p = temp_file("snap.pcap");
  {
    PcapWriter w(p);
    std::vector<std::uint8_t> eth(12, 0xFF);
    eth.push_back(0x08);
    eth.push_back(0x00);
    auto f = with_prefix(eth, ipv4_udp(2368, kDataPacketSize));
    const auto wire = static_cast<std::uint32_t>(f.size());
    f.resize(200);
    w.write_frame(1, f, wire);
  }
  SourceStats st;
  CHECK(read_all(p, &st).empty());
  CHECK(st.drops[DropReason::truncated_record] == 1);
}

TEST_CASE("pcap: a missing or foreign file throws with the path", "[pcap]") {
  PcapConfig c;
  c.path = "/nonexistent/x.pcap";
  CHECK_THROWS_WITH(PcapSource(c), Catch::Contains("/nonexistent/x.pcap"));
  const fs::path junk = temp_file("junk.pcap");
  std::ofstream(junk) << "this is not a capture file at all";
  c.path = junk.string();
  CHECK_THROWS_WITH(PcapSource(c), Catch::Contains("junk.pcap"));
}

TEST_CASE("pcap: pacing at N times the recorded speed", "[pcap]") {
  const fs::path p = temp_file("pace.pcap");
  {
    PcapWriter w(p);
    const std::vector<std::uint8_t> payload(16, 0);
    for (int i = 0; i <= 10; ++i) w.write_udp(static_cast<std::int64_t>(i) * 40'000'000, 2368, payload);  // 0.4 s
  }
  PcapConfig c;
  c.path = p.string();
  c.rate = 2.0;  // 0.2 s
  PcapSource src(c);
  std::vector<Datagram> batch(4);
  const auto t0 = std::chrono::steady_clock::now();
  std::size_t n = 0;
  while (!src.at_end()) n += src.read(batch);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  CHECK(n == 11);
  CHECK(s >= 0.19);  // never faster than asked; the upper side depends on the machine
}

TEST_CASE("pcap: a paced batched read hands on each datagram when due, not with the batch's last", "[pcap]") {
  const fs::path p = temp_file("pace-batch.pcap");
  {
    PcapWriter w(p);
    const std::vector<std::uint8_t> payload(16, 0);
    for (int i = 0; i < 6; ++i) w.write_udp(static_cast<std::int64_t>(i) * 50'000'000, 2368, payload);  // every 50 ms
  }
  PcapConfig c;
  c.path = p.string();
  c.rate = 1.0;
  PcapSource src(c);
  std::vector<Datagram> batch(64);
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<double> handed_s;  // when each datagram came out of read()
  std::vector<std::int64_t> stamps;
  while (!src.at_end()) {
    const std::size_t n = src.read(batch);
    const double at = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (std::size_t i = 0; i < n; ++i) {
      handed_s.push_back(at);
      stamps.push_back(batch[i].receive_ns);
    }
  }
  REQUIRE(handed_s.size() == 6);
  for (std::size_t i = 0; i < 6; ++i) {
    INFO("datagram " << i << " handed on at " << handed_s[i] << " s");
    CHECK(stamps[i] == static_cast<std::int64_t>(i) * 50'000'000);
    // Never early; and not held back to the batch's end (the last is due at 0.25 s).
    CHECK(handed_s[i] >= 0.05 * static_cast<double>(i) - 0.002);
    if (i < 2) CHECK(handed_s[i] < 0.05 * static_cast<double>(i) + 0.1);  // was 0.25 s for all
  }
}

TEST_CASE("pcap: progress runs from the start to 1 by bytes read", "[pcap]") {
  const fs::path p = temp_file("progress.pcap");
  {
    PcapWriter w(p);
    const std::vector<std::uint8_t> payload(1206, 0);
    for (int i = 0; i < 20000; ++i) w.write_udp(static_cast<std::int64_t>(i) * 1'327'104, 2368, payload);  // 25 MB
  }
  PcapConfig c;
  c.path = p.string();
  PcapSource src(c);
  CHECK(src.progress() >= 0.0);
  CHECK(src.progress() < 0.01);
  std::vector<Datagram> batch(64);
  double last = 0.0;
  bool middle = false;
  while (!src.at_end()) {
    src.read(batch);
    const double now = src.progress();
    CHECK(now >= last);
    if (now > 0.3 && now < 0.7) middle = true;
    last = now;
  }
  CHECK(middle);
  CHECK(src.progress() == 1.0);
}

TEST_CASE("pcap: a damaged record header in the middle is an error naming where, not a quiet end", "[pcap]") {
  const fs::path p = temp_file("bad-length.pcap");
  const std::vector<std::uint8_t> payload(kDataPacketSize, 0x22);
  {
    PcapWriter w(p);
    for (int i = 0; i < 3; ++i) w.write_udp(i * 1'000'000, 2368, payload);
  }
  const auto good = fs::file_size(p);
  {
    // A record header claiming 2^31 captured bytes, then three more good records.
    std::ofstream out(p, std::ios::binary | std::ios::app);
    const std::uint32_t hdr[4] = {100, 0, 0x80000000U, 0x80000000U};
    // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): bytes of the header
    out.write(reinterpret_cast<const char*>(hdr), sizeof hdr);
    PcapWriter w(temp_file("tail.pcap"));
    for (int i = 3; i < 6; ++i) w.write_udp(i * 1'000'000, 2368, payload);
    w.flush();
    std::ifstream tail(temp_file("tail.pcap"), std::ios::binary);
    tail.seekg(24);  // without its file header
    out << tail.rdbuf();
  }
  SourceStats st;
  const auto d = read_all(p, &st);
  CHECK(d.size() == 3);
  INFO(st.error);
  CHECK_THAT(st.error, Catch::Contains("bad-length.pcap") && Catch::Contains("damaged record header ending at byte " + std::to_string(good + 16)) &&
                           Catch::Contains("bytes are not read"));
  CHECK(st.warning.empty());
  SECTION("a cut-off last record stays a warning") {
    fs::resize_file(p, good - 100);
    SourceStats cut;
    CHECK(read_all(p, &cut).size() == 2);
    CHECK(cut.error.empty());
    CHECK_FALSE(cut.warning.empty());
  }
}

TEST_CASE("pcap: zero-length records are each counted once", "[pcap][counters]") {
  const fs::path p = temp_file("zero-length.pcap");
  const std::vector<std::uint8_t> payload(kDataPacketSize, 0x22);
  {
    PcapWriter w(p);
    for (int i = 0; i < 1000; ++i) {
      w.write_udp(i * 1'000'000, 2368, payload);
      w.write_frame(i * 1'000'000 + 500, Bytes{}, 0);
      w.write_frame(i * 1'000'000 + 600, Bytes{}, 60);
    }
  }
  SourceStats st;
  CHECK(read_all(p, &st).size() == 1000);
  CHECK(st.drops[DropReason::truncated_record] == 2000);
  std::uint64_t all = 0;
  for (const auto n : st.drops.by_reason) all += n;
  CHECK(all == 2000);
  CHECK(st.error.empty());
}
