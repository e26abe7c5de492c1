// Shared memory (iceoryx through RouDi). Stopping RouDi sends SIGTERM to every process still
// registered with it, and a process stays registered until it exits once Cyclone has enabled
// shared memory in it. So this test binary never enables shared memory while a RouDi runs: the
// shared-memory publisher and subscriber are child processes (transport_test_publisher and
// pceslam-echo), and the RouDi is one the test starts and stops itself.
#include <catch2/catch.hpp>
#include <csignal>
#include <filesystem>
#include <thread>

#include "helpers.hpp"
#include "support/support.hpp"

namespace tr = pceslam::transport;
using namespace pceslam::test::transport;
using Catch::Matchers::Contains;
using std::chrono::milliseconds;

TEST_CASE("shared memory without RouDi: the publisher starts with a warning and uses the network", "[transport][shm]") {
  const IceoryxLock lock;
  if (tr::roudi_running()) {
    WARN("not run: an iceoryx RouDi runs on this host, so RouDi cannot be absent");
    return;
  }
  auto cfg = loopback_config("shm-absent");
  SECTION("shared_memory: true") { cfg.shared_memory = true; }
  SECTION("SharedMemory enabled by the shipped config/cyclonedds-shm.xml") {
    cfg.config_file = PCESLAM_SOURCE_DIR "/config/cyclonedds-shm.xml";
  }
  tr::Subscriber sub(cfg, tr::Topic::pose);
  // A hang check, not a performance figure: iceoryx would wait ~60 s for RouDi, then abort.
  const auto start = std::chrono::steady_clock::now();
  tr::Publisher pub(cfg);
  CHECK(std::chrono::steady_clock::now() - start < std::chrono::seconds(10));
  CHECK_FALSE(pub.shared_memory());
  CHECK_FALSE(sub.shared_memory());
  CHECK_THAT(pub.warning(), Contains("RouDi"));
  CHECK_THAT(sub.warning(), Contains("RouDi"));
  REQUIRE(wait_until_matched(pub, sub));
  for (std::uint64_t sweep = 1; sweep <= 5; ++sweep) {
    pub.publish(test_pose(sweep));
    tr::PoseSample got;
    REQUIRE(sub.take(got, milliseconds(5000)));
    CHECK(got.sweep == sweep);
    CHECK(got.position == test_pose(sweep).position);
  }
}

TEST_CASE("shared memory through a RouDi started by the test", "[transport][shm]") {
  const IceoryxLock lock;
  const std::string roudi_exe = find_in_path("iox-roudi");
  if (roudi_exe.empty()) {
    WARN("not run: iox-roudi is not installed (Debian package iceoryx)");
    return;
  }
  const auto dir = pceslam::test::scratch_dir("transport-shm");
  std::optional<Child> roudi;
  if (tr::roudi_running()) {
    WARN("a RouDi not started by this test runs on this host; testing against it");
  } else {
    REQUIRE_FALSE(std::filesystem::exists("/dev/shm/iceoryx_mgmt"));
    roudi.emplace(std::vector<std::string>{roudi_exe, "-c", PCESLAM_SOURCE_DIR "/config/roudi.toml"}, dir / "roudi.log");
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (!tr::roudi_running() && roudi->running() && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(milliseconds(50));
    INFO("RouDi's log: " << dir / "roudi.log");
    REQUIRE(tr::roudi_running());
  }

  // No partition: Cyclone 0.10.2 would not keep partitions apart in shared memory, so the
  // transport does not use it with one (checked below); the domain from the pid isolates.
  auto cfg = loopback_config("shm");
  cfg.partition.clear();
  const std::string domain = std::to_string(cfg.domain_id);
  {
    Child publisher({PCESLAM_TEST_PUBLISHER, "--domain", domain, "--interface", "lo", "--shm", "--tiles", "3"},
                    dir / "publisher.log");
    const std::string echo_exe = PCESLAM_BINARY_DIR "/tools/echo/pceslam-echo";
    const auto tum = dir / "poses.tum";
    const auto echo = pceslam::test::run_command(echo_exe + " --domain " + domain +
                                                 " --interface lo --shm --count 5 --timeout 60 --tum " + tum.string());
    INFO(echo.out);
    CHECK(echo.status == 0);
    CHECK_THAT(echo.out, Contains("shared memory: yes"));
    CHECK(read_lines(tum).size() == 5);
    // The map tiles of that shared-memory publisher still arrive, over the network, the big one too.
    const auto tiles = pceslam::test::run_command(echo_exe + " --domain " + domain +
                                                  " --interface lo --shm --topic map_tile --count 3 --timeout 60");
    INFO(tiles.out);
    CHECK(tiles.status == 0);
    CHECK_THAT(tiles.out, Contains("shared memory: no"));
    CHECK_THAT(tiles.out, Contains("tile=0,0 version=1 points=40000"));
    CHECK_THAT(tiles.out, Contains("tile=2,0 version=1"));
    CHECK(publisher.stop(SIGTERM, std::chrono::seconds(10)) == 0);
    // Cyclone's own notes on stderr share the log.
    bool shm = false;
    for (const auto& line : read_lines(dir / "publisher.log")) shm = shm || line == "shared_memory=1";
    CHECK(shm);
  }

  {
    // With a partition shared memory stays off, so this process never registers with RouDi
    // (were it to, stopping RouDi below would end this test binary with SIGTERM).
    auto with_partition = loopback_config("shm-partition");
    with_partition.shared_memory = true;
    tr::Publisher pub(with_partition);
    CHECK_FALSE(pub.shared_memory());
    CHECK_THAT(pub.warning(), Contains("partition"));
  }

  if (roudi) {
    // SIGTERM, not SIGKILL: RouDi then removes its /dev/shm segments and /tmp/roudi.
    roudi->stop(SIGTERM, std::chrono::seconds(20));
    CHECK_FALSE(tr::roudi_running());
    CHECK_FALSE(std::filesystem::exists("/dev/shm/iceoryx_mgmt"));
    CHECK_FALSE(std::filesystem::exists("/tmp/roudi"));
  }
}
