// KITTI odometry scans (HDL-64E) as a sweep source: counts from MANIFEST.txt, SHA-256 pinned.
#include <catch2/catch.hpp>
#include <algorithm>
#include <fstream>
#include <map>
#include <sstream>

#include "pceslam/drivers/sweep_source.hpp"
#include "support/support.hpp"

using namespace pceslam::drivers;
using pceslam::test::require_pinned;
using pceslam::test::shared_data;

TEST_CASE("KITTI snippets: every scan, its point count and its time", "[regression][kitti]") {
  const auto root = shared_data("kitti-odometry-frames");
  require_pinned(root / "MANIFEST.txt", "570860dda66219500a6b12c70c39b8ff2feba9f7c21a6eb51403105149f393da");
  std::ifstream manifest(root / "MANIFEST.txt");
  std::map<std::string, std::pair<std::size_t, std::string>> expected;  // path -> points, sha
  std::string line;
  while (std::getline(manifest, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    std::string path, sha;
    std::size_t bytes = 0, points = 0;
    ss >> path >> bytes >> points >> sha;
    expected[path] = {points, sha};
  }
  REQUIRE(expected.size() == 50);
  for (const char* seq : {"00", "01", "04", "07", "10"}) {
    KittiSource src(root / "sequences" / seq, SweepFileConfig{});
    REQUIRE(src.size() == 10);
    Sweep s;
    std::size_t i = 0;
    while (src.next(s)) {
      char rel[64];
      std::snprintf(rel, sizeof rel, "sequences/%s/velodyne/%06zu.bin", seq, i);
      INFO(rel);
      const auto& [points, sha] = expected.at(rel);
      require_pinned(root / rel, sha);
      CHECK(s.points.size() == points);
      CHECK(s.end_ns - s.start_ns == 100'000'000);
      std::array<std::size_t, 64> per_ring{};
      for (const auto& p : s.points) per_ring.at(p.ring)++;
      // Elevation binning spreads the 64 beams over all rings.
      CHECK(std::count(per_ring.begin(), per_ring.end(), 0U) < 8);
      ++i;
    }
  }
  // 00/000000 is the well-known 124,668-point scan; times come from times_first10.txt.
  KittiSource s00(root / "sequences" / "00", SweepFileConfig{});
  Sweep s;
  REQUIRE(s00.next(s));
  CHECK(s.points.size() == 124668);
  REQUIRE(s00.next(s));
  CHECK(s.start_ns == 103'735'900);
}
