// Anything the network delivers: counted and dropped, never a crash or a hang.
#include <catch2/catch.hpp>
#include <random>

#include "pceslam/drivers/pcap_source.hpp"
#include "support/support.hpp"

using namespace pceslam::drivers;

TEST_CASE("Random datagrams of every size are counted, never crash", "[bad]") {
  std::mt19937 rng(1234);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<std::size_t> size(0, 2047);
  SweepAssembler a(AssemblerConfig{}, [](Sweep&&) {});
  std::vector<std::uint8_t> buf(2048);
  for (int i = 0; i < 20000; ++i) {
    const std::size_t n = i % 3 == 0 ? kDataPacketSize : (i % 3 == 1 ? kPositionPacketSize : size(rng));
    for (std::size_t k = 0; k < n; ++k) buf[k] = static_cast<std::uint8_t>(byte(rng));
    if (i % 2 == 0) {
      a.push_data(Bytes(buf.data(), n), 1'700'000'000'000'000'000LL + i * 1'000'000LL);
    } else {
      a.push_position(Bytes(buf.data(), n), 1'700'000'000'000'000'000LL + i * 1'000'000LL);
    }
  }
  a.finish();
  const auto& s = a.stats();
  CHECK(s.drops[DropReason::bad_size] > 0);
  CHECK(s.drops[DropReason::bad_flag] > 0);
  CHECK(s.valid_fixes == 0);
}

TEST_CASE("Valid-looking packets with absurd contents decode without crashing", "[bad]") {
  // Flags right, everything else random: azimuths within range, random stamps and modes.
  std::mt19937 rng(99);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<int> az(0, 35999);
  std::size_t sweeps = 0;
  SweepAssembler a(AssemblerConfig{}, [&](Sweep&& s) {
    ++sweeps;
    for (const auto& p : s.points) REQUIRE(std::isfinite(p.x));
  }, [](const GpsFix&) {});
  std::array<std::uint8_t, kDataPacketSize> p{};
  for (int i = 0; i < 5000; ++i) {
    for (auto& b : p) b = static_cast<std::uint8_t>(byte(rng));
    for (std::size_t blk = 0; blk < 12; ++blk) {
      write_u16_le(p, blk * 100, kBlockFlag);
      write_u16_le(p, blk * 100 + 2, static_cast<std::uint16_t>(az(rng)));
    }
    write_u32_le(p, kStampOffset, static_cast<std::uint32_t>(i) * 1327U);
    a.push_data(p, 1'700'000'000'000'000'000LL);
  }
  a.finish();
  CHECK(a.stats().data_packets == 5000);
}

TEST_CASE("Random frames through the pcap link-layer parser", "[bad]") {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<std::size_t> size(0, 1600);
  Datagram d;
  DropReason r{};
  std::vector<std::uint8_t> f(1600);
  std::size_t ok = 0;
  for (int i = 0; i < 50000; ++i) {
    const std::size_t n = size(rng);
    for (std::size_t k = 0; k < n; ++k) f[k] = static_cast<std::uint8_t>(byte(rng));
    if (n > 14 && i % 2 == 0) {
      f[12] = 0x08;
      f[13] = 0x00;
      f[14] = 0x45;
    }
    for (int dlt : {1, 113, 12, 0, 276}) {
      ok += PcapSource::parse_frame(dlt, Bytes(f.data(), n), static_cast<std::uint32_t>(n), PortConfig{}, d, r) ? 1U : 0U;
      REQUIRE(d.size <= kMaxDatagram);
    }
  }
  CHECK(ok < 50000 * 5);
}
