#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <algorithm>
#include <array>

#include <sstream>

#include "pceslam/drivers/files.hpp"
#include "pceslam/drivers/sweep_source.hpp"
#include "support/small_disk.hpp"

using namespace pceslam::drivers;
namespace fs = std::filesystem;

namespace {
fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / "pceslam-tests" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}
}  // namespace

TEST_CASE("KITTI bin: points, ring from elevation, time from azimuth, times.txt", "[files]") {
  const fs::path seq = temp_dir("kitti");
  fs::create_directories(seq / "velodyne");
  // 4 rings (elevations -3, -1, 1, 3 deg) x 360 azimuths, 10 m away.
  std::vector<float> v;
  for (int ring = 0; ring < 4; ++ring) {
    const double e = (-3.0 + 2.0 * ring) * M_PI / 180.0;
    for (int a = 0; a < 360; ++a) {
      const double yaw = -a * M_PI / 180.0;  // clockwise from forward
      v.insert(v.end(), {static_cast<float>(10 * std::cos(e) * std::cos(yaw)),
                         static_cast<float>(10 * std::cos(e) * std::sin(yaw)), static_cast<float>(10 * std::sin(e)),
                         0.5F});
    }
  }
  for (const char* name : {"000000.bin", "000001.bin"}) {
    std::ofstream f(seq / "velodyne" / name, std::ios::binary);
    f.write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * sizeof(float)));
  }
  std::ofstream(seq / "times.txt") << "0.000000e+00\n1.036000e-01\n";
  SweepFileConfig cfg;
  cfg.rings = 4;
  KittiSource src(seq, cfg);
  REQUIRE(src.size() == 2);
  Sweep s;
  REQUIRE(src.next(s));
  REQUIRE(s.points.size() == 1440);
  std::array<int, 4> per_ring{};
  for (const auto& p : s.points) per_ring[p.ring]++;
  CHECK(per_ring == std::array<int, 4>{360, 360, 360, 360});
  CHECK(s.points.front().intensity == 128);
  // Time order = clockwise from forward: the point 90 deg to the right is a quarter turn in.
  for (const auto& p : s.points) {
    if (std::abs(static_cast<double>(p.y) + 10 * std::cos(-1 * M_PI / 180)) < 0.01 && std::abs(static_cast<double>(p.x)) < 0.01) {
      CHECK(static_cast<double>(p.stamp_ns - s.start_ns) == Approx(0.025e9).margin(1e5));
    }
  }
  REQUIRE(src.next(s));
  CHECK(s.start_ns == 103'600'000);
  CHECK_FALSE(src.next(s));

  std::ofstream(seq / "velodyne" / "000002.bin", std::ios::binary) << "abc";
  KittiSource bad(seq, cfg);
  REQUIRE(bad.next(s));
  REQUIRE(bad.next(s));
  CHECK_THROWS_WITH(bad.next(s), Catch::Contains("000002.bin"));
}

TEST_CASE("KITTI bin: rings from the beams' order in the file, not from elevation bins", "[files]") {
  // The published layout: beams one after another, top first, each one turn from forward with the
  // yaw increasing. The elevations are uneven (as the HDL-64E's two blocks are): equal elevation
  // bins would put the top two beams into one ring.
  const std::array<double, 4> elevation_deg{3.0, 2.5, -10.0, -20.0};
  const fs::path seq = temp_dir("kitti-lines");
  fs::create_directories(seq / "velodyne");
  std::vector<float> v;
  for (const double e_deg : elevation_deg) {
    const double e = e_deg * M_PI / 180.0;
    // Its second point jitters a hair below yaw 0 (into the fourth quadrant) and back: no new beam.
    for (int a = 0; a < 360; ++a) {
      const double yaw = (a == 1 ? -0.001 : a) * M_PI / 180.0;
      v.insert(v.end(), {static_cast<float>(10 * std::cos(e) * std::cos(yaw)),
                         static_cast<float>(10 * std::cos(e) * std::sin(yaw)), static_cast<float>(10 * std::sin(e)), 0.0F});
    }
  }
  {
    std::ofstream f(seq / "velodyne" / "000000.bin", std::ios::binary);
    f.write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * sizeof(float)));
  }
  SweepFileConfig cfg;
  cfg.rings = 4;
  KittiSource src(seq, cfg);
  Sweep s;
  REQUIRE(src.next(s));
  REQUIRE(s.points.size() == 1440);
  for (const auto& p : s.points) {
    const double e = std::atan2(static_cast<double>(p.z), std::hypot(static_cast<double>(p.x), static_cast<double>(p.y))) * 180.0 / M_PI;
    const auto beam = static_cast<std::size_t>(
        std::min_element(elevation_deg.begin(), elevation_deg.end(),
                         [e](double a, double b) { return std::abs(a - e) < std::abs(b - e); }) -
        elevation_deg.begin());
    REQUIRE(p.ring == 3 - beam);  // ring 0 is the lowest beam
  }
  for (std::size_t i = 1; i < s.points.size(); ++i) REQUIRE(s.points[i - 1].stamp_ns <= s.points[i].stamp_ns);

  // Three beams found where four are configured: no guess from the order, elevation bins instead.
  std::vector<Point> pts(s.points.begin(), s.points.end());
  for (auto& p : pts) p.ring = 99;
  cfg.rings = 5;
  std::vector<Point> ordered;
  for (std::size_t i = 0; i + 3 < v.size(); i += 4) ordered.push_back(Point{v[i], v[i + 1], v[i + 2], 0, 0, 99, 0});
  CHECK_FALSE(assign_rings_by_scan_line(ordered, 5));
  CHECK(std::all_of(ordered.begin(), ordered.end(), [](const Point& p) { return p.ring == 99; }));
  CHECK(assign_rings_by_scan_line(ordered, 4));
  CHECK(ordered.front().ring == 3);
  CHECK(ordered.back().ring == 0);
}

TEST_CASE("sort_by_stamp orders as std::stable_sort does, ties and outliers included", "[files]") {
  std::mt19937_64 rng(7);
  const std::int64_t start = 1'000'000'000;
  const std::int64_t period = 100'000'000;
  for (const std::size_t n : {0UL, 1UL, 2UL, 17UL, 5000UL, 130000UL}) {
    std::vector<Point> pts(n);
    std::uniform_int_distribution<std::int64_t> t(start, start + period);
    std::uniform_int_distribution<int> coarse(0, 99);
    for (std::size_t i = 0; i < n; ++i) {
      pts[i].x = static_cast<float>(i);  // the original position, to see the order of ties
      // Half the stamps fall on 100 values (many ties); a few lie outside the period.
      pts[i].stamp_ns = (i % 2 == 0) ? t(rng) : start + coarse(rng) * (period / 100);
      if (i % 997 == 0) pts[i].stamp_ns = start - 5'000'000 + static_cast<std::int64_t>(i);
      if (i % 991 == 0) pts[i].stamp_ns = start + 3 * period;
    }
    std::vector<Point> expected = pts;
    std::stable_sort(expected.begin(), expected.end(), [](const Point& a, const Point& b) { return a.stamp_ns < b.stamp_ns; });
    std::vector<Point> scratch;
    sort_by_stamp(pts, start, period, scratch);
    REQUIRE(pts.size() == expected.size());
    for (std::size_t i = 0; i < n; ++i) {
      REQUIRE(pts[i].stamp_ns == expected[i].stamp_ns);
      REQUIRE(pts[i].x == expected[i].x);
    }
  }
}

TEST_CASE("PCD round trip keeps x y z, intensity, ring and time", "[files]") {
  const fs::path d = temp_dir("pcd");
  Sweep s;
  s.start_ns = 1'600'000'000'000'000'000LL;
  for (int i = 0; i < 100; ++i) {
    Point p;
    p.x = static_cast<float>(i) * 0.5F;
    p.y = -1.25F;
    p.z = 0.125F * static_cast<float>(i % 7);
    p.intensity = static_cast<std::uint8_t>(i);
    p.ring = static_cast<std::uint16_t>(i % 16);
    p.stamp_ns = s.start_ns + i * 1'000'000;
    s.points.push_back(p);
  }
  write_sweep_pcd(d / "a.pcd", s);
  SweepFileConfig cfg;
  cfg.first_stamp_ns = s.start_ns;
  PcdDirSource src(d, cfg);
  Sweep r;
  REQUIRE(src.next(r));
  REQUIRE(r.points.size() == 100);
  for (std::size_t i = 0; i < 100; ++i) {
    CHECK(r.points[i].x == s.points[i].x);
    CHECK(r.points[i].z == s.points[i].z);
    CHECK(r.points[i].intensity == s.points[i].intensity);
    CHECK(r.points[i].ring == s.points[i].ring);
    CHECK(std::abs(r.points[i].stamp_ns - s.points[i].stamp_ns) < 1000);
  }
}

TEST_CASE("an atomic write that runs out of space in the middle leaves the old file and no temporary one", "[files][disk]") {
  const fs::path dir = temp_dir("atomic-full");
  pceslam::test::SmallDisk disk(dir / "disk", 256 * 1024);
  if (!disk.mounted()) {
    WARN("not run: " << disk.why_not());
    return;
  }
  const fs::path target = disk.dir() / "a.bin";
  write_file_atomic(target, std::string(10000, 'a'));
  disk.fill(64 * 1024);
  const std::string big(200 * 1024, 'b');  // more than is left: the disk fills during the write
  try {
    write_file_atomic(target, big);
    FAIL("the write did not fail");
  } catch (const std::system_error& e) {
    CHECK(is_disk_full(e.code()));
    INFO(e.what());
    CHECK_THAT(e.what(), Catch::Contains("a.bin.tmp") && Catch::Contains("of 204800 bytes written"));
    CHECK_THAT(e.what(), !Catch::Contains("(0 of"));  // it did fill in the middle
  }
  CHECK_FALSE(fs::exists(disk.dir() / "a.bin.tmp"));
  std::ifstream in(target, std::ios::binary);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  CHECK(bytes.str() == std::string(10000, 'a'));
  disk.unfill();
  write_file_atomic(target, big);
  CHECK(fs::file_size(target) == big.size());
  // Errors that are not a full disk say so too.
  CHECK_THROWS_AS(write_file_atomic(disk.dir() / "no" / "such" / "dir", "x"), std::system_error);
  try {
    write_file_atomic(disk.dir() / "no" / "x", "x");
  } catch (const std::system_error& e) {
    CHECK_FALSE(is_disk_full(e.code()));
    CHECK_THAT(e.what(), Catch::Contains("cannot create") && Catch::Contains("no/x.tmp"));
  }
}
