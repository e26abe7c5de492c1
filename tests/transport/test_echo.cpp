// pceslam-echo, the real binary, against a Publisher or MapPublisher in this process.
#include <pcl/PCLPointCloud2.h>
#include <pcl/io/pcd_io.h>

#include <catch2/catch.hpp>
#include <cstring>
#include <functional>
#include <map>
#include <regex>
#include <thread>

#include "helpers.hpp"
#include "support/support.hpp"

namespace tr = pceslam::transport;
using namespace pceslam::test::transport;
using Catch::Matchers::Contains;

namespace {

const std::string echo_exe = PCESLAM_BINARY_DIR "/tools/echo/pceslam-echo";

/// "1700000001.200000123": whole seconds, then exactly 9 decimals (stamps here are positive).
std::string seconds_text(std::int64_t stamp_ns) {
  return std::to_string(stamp_ns / 1'000'000'000) + "." + std::to_string(stamp_ns % 1'000'000'000 + 1'000'000'000).substr(1);
}

std::string echo_args(const tr::DdsConfig& cfg) {
  return echo_exe + " --domain " + std::to_string(cfg.domain_id) + " --partition " + cfg.partition + " --interface lo";
}

/// Calls publish(n) for n = 1, 2, ... every 20 ms until destroyed (a pose with sweep n, ...).
class Feed {
 public:
  explicit Feed(std::function<void(std::uint64_t)> publish)
      : thread_([publish = std::move(publish)](std::stop_token stop) {
          for (std::uint64_t n = 1; !stop.stop_requested(); ++n) {
            publish(n);
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
          }
        }) {}

 private:
  std::jthread thread_;
};

using Key = std::pair<std::int32_t, std::int32_t>;

/// `dir` holds exactly one tile_<x>_<y>.pcd per key of `latest` (no temporary file left), each
/// with that tile's points at the version given, de-quantised to world metres.
void check_tile_pcds(const std::filesystem::path& dir, const std::map<Key, std::uint64_t>& latest) {
  std::size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    INFO(entry.path());
    CHECK(entry.path().extension() == ".pcd");
    ++files;
  }
  CHECK(files == latest.size());
  for (const auto& [key, version] : latest) {
    const auto path = dir / ("tile_" + std::to_string(key.first) + "_" + std::to_string(key.second) + ".pcd");
    INFO(path << " version " << version);
    pcl::PCLPointCloud2 cloud;
    REQUIRE(pcl::PCDReader().read(path.string(), cloud) == 0);
    REQUIRE(cloud.fields.size() == 4);
    for (std::size_t f = 0; f < 4; ++f) {
      CHECK(cloud.fields[f].name == std::array{"x", "y", "z", "intensity"}[f]);
      CHECK(cloud.fields[f].datatype == pcl::PCLPointField::FLOAT32);
      CHECK(cloud.fields[f].offset == 4 * f);
    }
    const tr::MapTileSample t = test_tile(key.first, key.second, version);
    REQUIRE(std::size_t{cloud.width} * cloud.height == t.intensity.size());
    for (std::size_t i = 0; i < t.intensity.size(); ++i) {
      std::array<float, 4> p{};
      std::memcpy(p.data(), cloud.data.data() + i * cloud.point_step, sizeof p);
      // Within a tenth of a quantum: float's rounding 6 km out is 0.5 mm.
      CHECK(p[0] == Approx(key.first * 50.0 + t.xyz[3 * i] * 0.01).margin(1e-3));
      CHECK(p[1] == Approx(key.second * 50.0 + t.xyz[3 * i + 1] * 0.01).margin(1e-3));
      CHECK(p[2] == Approx((t.z_base + t.xyz[3 * i + 2]) * 0.01).margin(1e-3));
      CHECK(p[3] == static_cast<float>(t.intensity[i]));
    }
  }
}

}  // namespace

TEST_CASE("pceslam-echo prints poses and writes a TUM trajectory", "[transport][echo]") {
  const auto cfg = loopback_config("echo-pose");
  const auto dir = pceslam::test::scratch_dir("transport-echo");
  const auto tum = dir / "poses.tum";
  tr::Publisher pub(cfg);
  const Feed feed([&pub](std::uint64_t n) { pub.publish(test_pose(n)); });
  const auto r = pceslam::test::run_command(echo_args(cfg) + " --count 5 --timeout 60 --tum " + tum.string());
  INFO(r.out);
  REQUIRE(r.status == 0);
  CHECK_THAT(r.out, Contains("shared memory: no"));

  // Five consecutive sweeps, each line with the values test_pose() gave that sweep.
  std::vector<std::uint64_t> sweeps;
  const std::regex line_re(R"(sweep=(\d+) t=(\S+) x=(\S+) y=(\S+) z=(\S+) qx=(\S+) qy=(\S+) qz=(\S+) qw=(\S+) flags=(\d+))");
  std::istringstream out(r.out);
  for (std::string line; std::getline(out, line);) {
    std::smatch m;
    if (!std::regex_match(line, m, line_re)) continue;
    const auto sweep = std::stoull(m[1]);
    const auto p = test_pose(sweep);
    CHECK(m[2] == seconds_text(p.stamp_ns));
    CHECK(std::stod(m[3]) == Approx(p.position[0]).margin(1e-6));
    CHECK(std::stod(m[4]) == Approx(p.position[1]).margin(1e-6));
    CHECK(std::stod(m[8]) == Approx(p.orientation[2]).margin(1e-9));
    CHECK(std::stod(m[9]) == Approx(p.orientation[3]).margin(1e-9));
    CHECK(std::stoul(m[10]) == p.flags);
    sweeps.push_back(sweep);
  }
  REQUIRE(sweeps.size() == 5);
  for (std::size_t i = 1; i < sweeps.size(); ++i) CHECK(sweeps[i] == sweeps[i - 1] + 1);

  // TUM: "t x y z qx qy qz qw", t in seconds with 9 decimals, the same five poses.
  const auto lines = read_lines(tum);
  REQUIRE(lines.size() == 5);
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const auto p = test_pose(sweeps[i]);
    std::istringstream fields(lines[i]);
    std::string t;
    double x = 0, y = 0, z = 0, qx = 0, qy = 0, qz = 0, qw = 0;
    fields >> t >> x >> y >> z >> qx >> qy >> qz >> qw;
    REQUIRE(fields);
    CHECK(t == seconds_text(p.stamp_ns));
    CHECK(x == Approx(p.position[0]).margin(1e-9));
    CHECK(y == Approx(p.position[1]).margin(1e-9));
    CHECK(z == Approx(p.position[2]).margin(1e-9));
    CHECK(qz == Approx(p.orientation[2]).margin(1e-9));
    CHECK(qw == Approx(p.orientation[3]).margin(1e-9));
  }
}

TEST_CASE("pceslam-echo reads ROS 2 odometry and status", "[transport][echo]") {
  SECTION("odometry") {
    const auto cfg = loopback_config("echo-odometry");
    tr::Publisher pub(cfg);
    const Feed feed([&pub](std::uint64_t n) { pub.publish(test_pose(n)); });
    const auto r = pceslam::test::run_command(echo_args(cfg) + " --topic odometry --count 3 --timeout 60");
    INFO(r.out);
    REQUIRE(r.status == 0);
    // Odometry carries no sweep index or flags.
    CHECK(std::regex_search(r.out, std::regex(R"(sweep=0 t=\d+\.\d{9} x=\S+ .* flags=0)")));
  }
  SECTION("status") {
    const auto cfg = loopback_config("echo-status");
    tr::Publisher pub(cfg);
    const Feed feed([&pub](std::uint64_t n) { pub.publish(test_status(n)); });
    const auto r = pceslam::test::run_command(echo_args(cfg) + " --topic status --count 3 --timeout 60");
    INFO(r.out);
    REQUIRE(r.status == 0);
    CHECK(std::regex_search(
        r.out, std::regex(R"(state=running \d+ uptime_s=\S+ sweeps=\d+ .*rpm=600\.5 sensor=vlp16 return_mode=strongest gps=locked satellites=9 map=not_saving map_unsaved=\d+ shm=1 drops=queue_full:\d+,bad_packet:\d+)")));
  }
}

TEST_CASE("pceslam-echo exits 1 when --timeout passes with fewer than --count samples", "[transport][echo]") {
  const auto cfg = loopback_config("echo-timeout");  // nobody publishes here
  const auto r = pceslam::test::run_command(echo_args(cfg) + " --count 1 --timeout 1");
  INFO(r.out);
  CHECK(r.status == 1);
  CHECK_THAT(r.out, Contains("timed out after 0 of 1 samples"));
}

TEST_CASE("pceslam-echo rejects --tum and --pcd with topics that have no such output", "[transport][echo]") {
  auto r = pceslam::test::run_command(echo_exe + " --topic status --tum /dev/null");
  CHECK(r.status == 2);
  CHECK_THAT(r.out, Contains("--tum"));
  r = pceslam::test::run_command(echo_exe + " --topic map_tile --tum /dev/null");
  CHECK(r.status == 2);
  r = pceslam::test::run_command(echo_exe + " --topic map --pcd /tmp");
  CHECK(r.status == 2);
  CHECK_THAT(r.out, Contains("--pcd needs --topic map_tile"));
}

TEST_CASE("pceslam-echo --topic map_tile --pcd writes each tile as a PCD in world metres", "[transport][echo][map]") {
  const auto cfg = loopback_config("echo-tiles");
  const auto pcd = pceslam::test::scratch_dir("transport-echo-tiles") / "tiles";
  tr::MapPublisher pub(cfg);
  std::map<Key, std::uint64_t> latest;
  for (const Key& key : {Key{0, 0}, Key{1, 0}, Key{-1, 0}, Key{0, -1}, Key{-3, 2}, Key{120, -45}}) {
    pub.publish(test_tile(key.first, key.second, 1));
    latest[key] = 1;
  }
  pub.publish(test_tile(-1, 0, 2));
  pub.publish(test_tile(120, -45, 3));
  latest[{-1, 0}] = 2;
  latest[{120, -45}] = 3;

  // Each run joins late: TRANSIENT_LOCAL hands it the six tiles' current versions.
  const auto run_echo = [&] {
    const auto r = pceslam::test::run_command(echo_args(cfg) + " --topic map_tile --count 6 --timeout 60 --pcd " +
                                              pcd.string());
    INFO(r.out);
    REQUIRE(r.status == 0);
    const std::regex line_re(R"(tile=(-?\d+),(-?\d+) version=(\d+) points=(\d+) bytes=(\d+) t=\d+\.\d{9})");
    std::size_t lines = 0;
    for (auto it = std::sregex_iterator(r.out.begin(), r.out.end(), line_re); it != std::sregex_iterator(); ++it) {
      const auto& m = *it;
      const Key key{std::stoi(m[1]), std::stoi(m[2])};
      const auto t = test_tile(key.first, key.second, latest.at(key));
      CHECK(std::stoull(m[3]) == t.version);
      CHECK(std::stoull(m[4]) == t.intensity.size());
      CHECK(std::stoull(m[5]) == tr::serialized_size_bytes(t));
      ++lines;
    }
    CHECK(lines == 6);
  };
  run_echo();
  check_tile_pcds(pcd, latest);
  // A newer version of a tile replaces its file.
  pub.publish(test_tile(0, 0, 5));
  latest[{0, 0}] = 5;
  run_echo();
  check_tile_pcds(pcd, latest);
}

TEST_CASE("pceslam-echo --topic map prints the ROS 2 point clouds", "[transport][echo][map]") {
  const auto cfg = loopback_config("echo-cloud");
  tr::MapPublisher pub(cfg);
  const Feed feed([&pub](std::uint64_t n) { pub.publish(test_cloud(5, n)); });
  const auto r = pceslam::test::run_command(echo_args(cfg) + " --topic map --count 3 --timeout 60");
  INFO(r.out);
  REQUIRE(r.status == 0);
  // The feed's clouds are stamped from 1700000000 s on, 0.1 s apart; which one arrives first
  // depends on how long discovery took.
  CHECK(std::regex_search(r.out, std::regex(R"(t=17000000\d\d\.\d{9} frame=map points=5)")));
}
