// world_seed: one static world driven twice with other noise and traffic (a localisation test
// maps the first drive and localises the second in it), and 0 keeps the bytes of before.
#include <catch2/catch.hpp>

#include <fstream>
#include <string>
#include <vector>

#include "config_errors.hpp"
#include "pceslam/sim/drive.hpp"
#include "support/support.hpp"

namespace sim = pceslam::sim;
using pceslam::test::load_error;
using pceslam::test::set_error;
namespace fs = std::filesystem;
using pceslam::test::run_command;
using pceslam::test::scratch_dir;
using pceslam::test::sha256_file;

namespace {

sim::SimConfig demo(std::uint64_t seed, std::uint64_t world_seed, double duration_s) {
  auto c = *sim::scenario_defaults("demo");
  c.seed = seed;
  c.world_seed = world_seed;
  c.duration_s = duration_s;
  return c;
}

/// What the static scene returns to a fan of rays from points along the route: distance and
/// material, or -1 for no hit. Movers are left out (none passed).
std::vector<std::pair<double, int>> static_casts(const sim::Drive& d) {
  std::vector<std::pair<double, int>> out;
  const double length = d.trajectory().path().length();
  for (double s = 0; s < length; s += length / 12) {
    const sim::PathState st = d.trajectory().path().at(s);
    const Eigen::Vector3d o(st.position.x(), st.position.y(), 2.0);
    for (int k = 0; k < 72; ++k) {
      const double az = 2 * 3.14159265358979 * k / 72;
      for (const double dz : {-0.3, -0.05, 0.1, 0.4}) {
        const Eigen::Vector3d dir = Eigen::Vector3d(std::cos(az), std::sin(az), dz).normalized();
        const auto h = d.world().cast(o, dir, 100.0);
        out.emplace_back(h ? h->distance : -1.0, h ? static_cast<int>(h->material) : -1);
      }
    }
  }
  return out;
}

/// groundtruth.tum's poses on the 100 Hz grid (the lines at sweep starts move with the start azimuth).
std::vector<std::string> grid_poses(const fs::path& tum) {
  std::ifstream in(tum);
  std::vector<std::string> out;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    const auto dot = line.find('.');
    if (line.compare(dot + 3, 7, "0000000") == 0) out.push_back(line);
  }
  return out;
}

}  // namespace

TEST_CASE("world_seed: the same static world and path under another seed, with other noise and traffic",
          "[sim][world_seed]") {
  const auto root = scratch_dir("sim-world-seed");
  const sim::Drive a(demo(21, 7, 1.0)), b(demo(22, 7, 1.0));
  // The static scene: the same mesh, bit for bit, and the same answer to every ray.
  CHECK(a.world().triangles() == b.world().triangles());
  CHECK(a.world().geometry_hash() == b.world().geometry_hash());
  CHECK(static_casts(a) == static_casts(b));
  CHECK(a.world().terrain().height(37.0, -12.0) == b.world().terrain().height(37.0, -12.0));
  // The same road driven the same way: the route, its stops and the pose at any time.
  CHECK(a.trajectory().duration() == b.trajectory().duration());
  CHECK(a.trajectory().stops().size() == b.trajectory().stops().size());
  for (double t = 0; t < a.trajectory().duration(); t += 0.37) {
    INFO("t = " << t);
    CHECK(a.sensor_pose(t).p == b.sensor_pose(t).p);
    CHECK(a.sensor_pose(t).q.coeffs() == b.sensor_pose(t).q.coeffs());
  }
  // Other traffic: the same lanes, but other phases and speeds.
  REQUIRE(a.world().movers().size() == b.world().movers().size());
  REQUIRE_FALSE(a.world().movers().empty());
  CHECK(a.world().movers()[0].phase_m != b.world().movers()[0].phase_m);
  CHECK(a.world().movers()[0].speed != b.world().movers()[0].speed);
  // The files: other packets (noise, dropouts, start azimuth), the same geodetic truth and picture.
  a.write(root / "a");
  b.write(root / "b");
  CHECK(sha256_file(root / "a" / "drive.pcap") != sha256_file(root / "b" / "drive.pcap"));
  CHECK(sha256_file(root / "a" / "groundtruth_geo.csv") == sha256_file(root / "b" / "groundtruth_geo.csv"));
  CHECK(sha256_file(root / "a" / "overview.png") == sha256_file(root / "b" / "overview.png"));
  const auto pa = grid_poses(root / "a" / "groundtruth.tum");
  CHECK(pa.size() == 100);  // 0 to 0.99 s at 100 Hz (753 packets end at 0.9993 s)
  CHECK(pa == grid_poses(root / "b" / "groundtruth.tum"));
}

TEST_CASE("world_seed: another world_seed builds another world on the same route", "[sim][world_seed]") {
  const sim::Drive a(demo(21, 7, 1.0)), c(demo(21, 8, 1.0));
  CHECK(a.world().geometry_hash() != c.world().geometry_hash());
  const auto ca = static_casts(a), cc = static_casts(c);
  REQUIRE(ca.size() == cc.size());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < ca.size(); ++i) differ += static_cast<std::size_t>(ca[i] != cc[i]);
  CHECK(differ > ca.size() / 4);  // other buildings, trees and cars; the road's plan is the same
  // The route's plan and timing are the configuration's; the ground under it is the world's.
  CHECK(a.trajectory().path().length() == c.trajectory().path().length());
  CHECK(a.trajectory().duration() == c.trajectory().duration());
  CHECK(a.trajectory().state(30.0).position == c.trajectory().state(30.0).position);
  CHECK(a.sensor_pose(30.0).p.z() != c.sensor_pose(30.0).p.z());
  // The same traffic (the seed's), in another world.
  REQUIRE(a.world().movers().size() == c.world().movers().size());
  CHECK(a.world().movers()[0].phase_m == c.world().movers()[0].phase_m);
}

TEST_CASE("world_seed 0 (or equal to seed) writes the bytes the simulator wrote before it existed",
          "[sim][world_seed]") {
  // Pinned from pceslam-sim built before world_seed was added (Debian 12, x86-64, its Embree 3 and
  // libm): `pceslam-sim --scenario S [--seed N] --duration D`. Every scenario draws its terrain and
  // static objects from one stream, repeated-streets its districts from a second one.
  struct Pin {
    const char* scenario;
    std::uint64_t seed;
    double duration_s;
    const char* pcap;
    const char* tum;
  };
  const std::vector<Pin> pins{
      {"demo", 5, 1.5, "7bc5ba20152182fe8e9ea988236c18db69db8b44ff6eaeade6b4555fdbf9b2aa",
       "70afc92c0162dd1ad548b350a9f39415c1301eb29dc94f19ea496a00c24080b8"},
      {"urban-loop", 1, 1.0, "2953f807b752ed874ff037e02f15a02bf1c988feb8a69a150108e8a85a2530aa",
       "cbe97960608fd25d55ef7884b4c5f174670da392e09466407767131ea669e5b4"},
      {"repeated-streets", 1, 1.0, "8cd1d2f622fbf890ca08a5e488a9a8ea17da3b534c36966c831deb9902f59aaf",
       "50650de822591c4924e07a49e90095adb4b228b5f7453159eb196182207015cd"},
  };
  const auto root = scratch_dir("sim-world-seed-pinned");
  for (const Pin& p : pins) {
    for (const std::uint64_t world_seed : {std::uint64_t{0}, p.seed}) {
      auto c = *sim::scenario_defaults(p.scenario);
      c.seed = p.seed;
      c.world_seed = world_seed;
      c.duration_s = p.duration_s;
      const auto dir = root / (std::string(p.scenario) + "-" + std::to_string(world_seed));
      sim::Drive(c).write(dir);
      INFO(p.scenario << " seed " << p.seed << " world_seed " << world_seed);
      CHECK(sha256_file(dir / "drive.pcap") == p.pcap);
      CHECK(sha256_file(dir / "groundtruth.tum") == p.tum);
    }
  }
}

TEST_CASE("world_seed: a parameter in scenario.yaml, --set and --world-seed", "[sim][world_seed][config]") {
  sim::SimConfig c;
  CHECK(c.world_seed == 0);
  CHECK(sim::world_seed_of(c) == c.seed);
  CHECK(set_error(c, "world_seed", "18446744073709551615").empty());
  CHECK(sim::world_seed_of(c) == 18446744073709551615ULL);
  CHECK(set_error(c, "world_seed", "-1").find("world_seed: -1 is out of range [0, 18446744073709551615]") != std::string::npos);
  CHECK(set_error(c, "world_seed", "1.5").find("not a whole number") != std::string::npos);
  CHECK(c.world_seed == 18446744073709551615ULL);
  bool listed = false;
  for (const auto& p : sim::parameter_table().keys()) listed = listed || (p.key == "world_seed" && p.type == "integer");
  CHECK(listed);
  CHECK(sim::to_yaml(c).find("\n# seed of the static world (terrain, buildings, kerbs, poles, trees, parked cars), 0 to 2^64-1; 0 = seed (integer [0, 18446744073709551615])\nworld_seed: 18446744073709551615\n") != std::string::npos);

  const auto root = scratch_dir("sim-world-seed-cli");
  const std::string sim_bin = std::string(PCESLAM_BINARY_DIR) + "/tools/sim/pceslam-sim --quiet ";
  auto r = run_command(sim_bin + "--scenario demo --seed 3 --world-seed 9 --print-config");
  REQUIRE(r.status == 0);
  CHECK(r.out.find("\nworld_seed: 9\n") != std::string::npos);
  std::ofstream(root / "ws.yaml") << r.out;
  const auto back = sim::load_yaml(root / "ws.yaml");
  CHECK(back.seed == 3);
  CHECK(back.world_seed == 9);
  r = run_command(sim_bin + "--scenario demo --set world_seed=4 --print-config");
  REQUIRE(r.status == 0);
  CHECK(r.out.find("\nworld_seed: 4\n") != std::string::npos);
  r = run_command(sim_bin + "--scenario demo --seed 3 --world-seed 9 --duration 0.2 --out " + (root / "run").string());
  REQUIRE(r.status == 0);
  CHECK(r.out.find("\nseed=3\nworld_seed=9\n") != std::string::npos);
  r = run_command(sim_bin + "--scenario demo --seed 3 --duration 0.2 --out " + (root / "run0").string());
  REQUIRE(r.status == 0);
  CHECK(r.out.find("\nworld_seed=3\n") != std::string::npos);  // the summary says which world was built
}
