// pceslam-sim as a user runs it: same seed same bytes, a run reproduced from its scenario.yaml, errors.
#include <catch2/catch.hpp>

#include <fstream>

#include "pceslam/sim/config.hpp"
#include "support/support.hpp"

using pceslam::test::run_command;
using pceslam::test::scratch_dir;
using pceslam::test::sha256_file;
namespace fs = std::filesystem;

namespace {

const std::string kSim = std::string(PCESLAM_BINARY_DIR) + "/tools/sim/pceslam-sim --quiet ";
const std::vector<std::string> kFiles{"drive.pcap", "groundtruth.tum", "sweeps.csv", "groundtruth_geo.csv", "scenario.yaml",
                                      "overview.png"};

}  // namespace

TEST_CASE("pceslam-sim: the same seed gives the same bytes, another seed other bytes", "[sim][cli]") {
  const auto root = scratch_dir("sim-cli");
  auto r = run_command(kSim + "--scenario demo --seed 5 --duration 1.5 --out " + (root / "a").string());
  INFO(r.out);
  REQUIRE(r.status == 0);
  CHECK(r.out.find("data_packets=1130") != std::string::npos);
  CHECK(r.out.find("realtime_factor=") != std::string::npos);
  r = run_command(kSim + "--scenario demo --seed 5 --duration 1.5 --out " + (root / "b").string());
  REQUIRE(r.status == 0);
  for (const auto& f : kFiles) {
    INFO(f);
    REQUIRE(fs::file_size(root / "a" / f) > 0);
    CHECK(sha256_file(root / "a" / f) == sha256_file(root / "b" / f));
  }
  r = run_command(kSim + "--scenario demo --seed 6 --duration 1.5 --out " + (root / "c").string());
  REQUIRE(r.status == 0);
  CHECK(sha256_file(root / "a" / "drive.pcap") != sha256_file(root / "c" / "drive.pcap"));
  // A run reproduced from its scenario.yaml alone.
  r = run_command(kSim + "--config " + (root / "a" / "scenario.yaml").string() + " --out " + (root / "d").string());
  REQUIRE(r.status == 0);
  for (const auto& f : kFiles) CHECK(sha256_file(root / "a" / f) == sha256_file(root / "d" / f));
  // The PNG is a PNG.
  std::ifstream png(root / "a" / "overview.png", std::ios::binary);
  char sig[8]{};
  png.read(sig, 8);
  CHECK(std::string(sig + 1, 3) == "PNG");
}

TEST_CASE("pceslam-sim --profile: real (the default) adds the imperfections, ideal is the scenario's exact geometry", "[sim][cli]") {
  const auto config = [](const std::string& args) {
    const auto r = run_command(kSim + "--scenario urban-loop " + args + " --print-config");
    REQUIRE(r.status == 0);
    return r.out;
  };
  const std::string by_default = config(""), real = config("--profile real"), ideal = config("--profile ideal");
  CHECK(by_default == real);
  CHECK(real != ideal);
  for (const char* line : {"elevation_error_deg: 0.1", "azimuth_error_deg: 0.05", "mount_pitch_deg: -1.5", "vibration_deg: 0.05"}) {
    INFO(line);
    CHECK(real.find(line) != std::string::npos);
    CHECK(ideal.find(line) == std::string::npos);
  }
  // ideal is the library's scenario defaults, value for value.
  CHECK(ideal == pceslam::sim::to_yaml(*pceslam::sim::scenario_defaults("urban-loop")));
  // A --set still wins over the profile.
  CHECK(config("--set sensor.elevation_error_deg=0.2").find("elevation_error_deg: 0.2") != std::string::npos);
  const auto bad = run_command(kSim + "--scenario demo --profile moon --print-config");
  CHECK(bad.status != 0);
  CHECK(bad.out.find("moon") != std::string::npos);
}

TEST_CASE("pceslam-sim: bad parameters stop it with exit code 2 and say what is wrong", "[sim][cli]") {
  const auto root = scratch_dir("sim-cli-bad");
  const std::string out = " --out " + (root / "x").string();
  auto r = run_command(kSim + "--scenario moon" + out);
  CHECK(r.status == 2);
  CHECK(r.out.find("unknown scenario 'moon'") != std::string::npos);
  r = run_command(kSim + "--set sensor.rpm=2000" + out);
  CHECK(r.status == 2);
  CHECK(r.out.find("sensor.rpm: 2000 is out of range [300, 1200]") != std::string::npos);
  r = run_command(kSim + "--set sensor.spin=2" + out);
  CHECK(r.status == 2);
  CHECK(r.out.find("unknown key 'sensor.spin'") != std::string::npos);
  r = run_command(kSim + "--set sensor.rpm" + out);
  CHECK(r.status == 2);
  std::ofstream(root / "bad.yaml") << "scenario: parking\nroute:\n  max_speed_mps: -3\n";
  r = run_command(kSim + "--config " + (root / "bad.yaml").string() + out);
  CHECK(r.status == 2);
  CHECK(r.out.find("bad.yaml:3:18: route.max_speed_mps: -3 is out of range [0, 40]") != std::string::npos);
  r = run_command(kSim + "--scenario demo");
  CHECK(r.status == 2);
  CHECK(r.out.find("--out") != std::string::npos);
  r = run_command(kSim + "--scenario parking --set route.max_speed_mps=0" + out);
  CHECK(r.status == 1);
  CHECK(r.out.find("duration_s") != std::string::npos);
  CHECK_FALSE(fs::exists(root / "x" / "drive.pcap"));
  // What only the scenario's layout forbids is refused before any world is built, --print-config too.
  r = run_command(kSim + "--scenario urban-loop --set route.length_m=300" + out);
  CHECK(r.status == 2);
  CHECK(r.out.find("route.length_m: urban-loop needs at least 450 m") != std::string::npos);
  r = run_command(kSim + "--scenario tunnel --set world.tunnel_length_m=900 --print-config");
  CHECK(r.status == 2);
  CHECK(r.out.find("route.length_m: tunnel needs at least 1060 m") != std::string::npos);
  CHECK(r.out.find("seed:") == std::string::npos);
  r = run_command(kSim + "--scenario demo --set route.corner_radius_m=15 --print-config");
  CHECK(r.status == 2);
  CHECK(r.out.find("route.corner_radius_m: at most 12 m") != std::string::npos);
  r = run_command(kSim + "--set start_time=2080-03-01T00:00:00Z" + out);
  CHECK(r.status == 2);
  CHECK(r.out.find("1980 to 2079") != std::string::npos);
  r = run_command(kSim + "--list");
  CHECK(r.status == 0);
  CHECK(r.out.find("gps.sigma_h_m") != std::string::npos);
}
