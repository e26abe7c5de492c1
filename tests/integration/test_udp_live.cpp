// Live UDP: a capture sent to a loopback port gives the same sweeps as the pcap source.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <thread>

#include "pceslam/drivers/sensor_driver.hpp"
#include "pceslam/drivers/udp_source.hpp"
#include "support/support.hpp"

using namespace pceslam::drivers;
using pceslam::test::decode_capture;
using pceslam::test::read_capture;
using pceslam::test::require_pinned;
using pceslam::test::shared_data;

namespace {

/// Sends each datagram to 127.0.0.1 on its stream's port, in bursts with short pauses.
void send_all(const std::vector<Datagram>& all, std::uint16_t data_port, std::uint16_t position_port) {
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
  std::size_t i = 0;
  for (const auto& d : all) {
    if (d.stream == Stream::other) continue;
    to.sin_port = htons(d.stream == Stream::data ? data_port : position_port);
    sendto(fd, d.bytes.data(), d.size, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
    if (++i % 64 == 0) std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  close(fd);
}

}  // namespace

TEST_CASE("Live UDP on loopback receives the same sweeps as the pcap source", "[integration][udp]") {
  const auto pcap = shared_data("velodyne-mrpt-testdata/sample_velodyne_vlp16_gps.pcap");
  require_pinned(pcap, "d5fbb7373aba06181e9085698598c3f05a376dbacc53a68f829feb68a0209a6a");
  const auto expected = decode_capture(pcap, AssemblerConfig{});
  REQUIRE(expected.sweeps.size() == 3);

  UdpConfig uc;
  uc.bind_address = "127.0.0.1";
  uc.ports.data_port = 0;      // ephemeral: tests never collide with a real sensor or each other
  uc.ports.position_port = 0;
  auto src = std::make_unique<UdpSource>(uc);
  const std::uint16_t dport = src->data_port();
  const std::uint16_t pport = src->position_port();
  REQUIRE(dport != 0);
  REQUIRE(pport != 0);
  SensorDriverConfig dc;
  SensorDriver driver(std::move(src), dc);

  const auto all = read_capture(pcap);
  std::jthread sender([&] { send_all(all, dport, pport); });
  std::vector<Sweep> got;
  Sweep s;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (got.size() < expected.sweeps.size() && std::chrono::steady_clock::now() < until) {
    if (driver.next_sweep(s, std::chrono::milliseconds(100))) got.push_back(std::move(s));
  }
  sender.join();
  driver.stop();
  REQUIRE(got.size() == expected.sweeps.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    CHECK(got[i].points.size() == expected.sweeps[i].points.size());
    // The sensor stamps decide time, not the receive time: equal to the capture's decode
    // (both anchored on the GPS hour).
    CHECK(got[i].start_ns == expected.sweeps[i].start_ns);
    CHECK(got[i].points.front().x == expected.sweeps[i].points.front().x);
  }
  const auto st = driver.stats();
  CHECK(st.valid_fixes >= 50);
  CHECK(st.drops[DropReason::queue_full] == 0);
  GpsFix f;
  CHECK(driver.next_fix(f));
}

TEST_CASE("UDP source errors name the address and port", "[integration][udp]") {
  UdpConfig uc;
  uc.bind_address = "not-an-address";
  CHECK_THROWS_WITH(UdpSource(uc), Catch::Contains("not-an-address"));
  // A port already bound without SO_REUSEADDR on the other socket: bind fails with EADDRINUSE.
  const int fd = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  REQUIRE(bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0);
  socklen_t len = sizeof addr;
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  UdpConfig b;
  b.bind_address = "127.0.0.1";
  b.ports.data_port = ntohs(addr.sin_port);
  b.ports.position_port = 0;
  CHECK_THROWS_WITH(UdpSource(b), Catch::Contains("127.0.0.1:" + std::to_string(b.ports.data_port)));
  close(fd);
}

TEST_CASE("UDP source stops promptly from another thread", "[integration][udp]") {
  UdpConfig a;
  a.bind_address = "127.0.0.1";
  a.ports.data_port = 0;
  a.ports.position_port = 0;
  UdpSource src(a);
  std::vector<Datagram> batch(8);
  std::jthread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    src.stop();
  });
  while (!src.at_end()) (void)src.read(batch);
  CHECK(src.at_end());
}


TEST_CASE("Live UDP: every bad datagram is counted once, and the counts are seen while no sweep completes",
          "[integration][udp][counters]") {
  UdpConfig uc;
  uc.bind_address = "127.0.0.1";
  uc.ports.data_port = 0;
  uc.ports.position_port = 0;
  auto src = std::make_unique<UdpSource>(uc);
  const std::uint16_t dport = src->data_port();
  const std::uint16_t pport = src->position_port();
  SensorDriver driver(std::move(src), SensorDriverConfig{});
  pceslam::test::send_datagrams(dport, 300, 3000);  // oversized: dropped by the source
  pceslam::test::send_datagrams(dport, 500, 100);   // short: dropped by the decoder
  pceslam::test::send_datagrams(dport, 100, 0);     // empty
  pceslam::test::send_datagrams(pport, 200, 100);   // a position packet of the wrong size
  const std::uint64_t injected = 300 + 500 + 100 + 200;
  DriverStats st;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (std::chrono::steady_clock::now() < until) {
    st = driver.stats();
    if (st.drops[DropReason::bad_size] >= injected) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  CHECK(st.sweeps == 0);
  CHECK(st.drops[DropReason::bad_size] == injected);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  st = driver.stats();
  CHECK(st.drops[DropReason::bad_size] == injected);  // counted once, not again with each report
  std::uint64_t others = 0;
  for (std::size_t i = 0; i < kDropReasonCount; ++i) {
    if (static_cast<DropReason>(i) != DropReason::bad_size) others += st.drops.by_reason[i];
  }
  CHECK(others == 0);
  driver.stop();
  CHECK(driver.stats().drops[DropReason::bad_size] == injected);
}
