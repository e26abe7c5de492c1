// The PCD reader: what PCL writes (binary, binary_compressed, ascii) reads back as PCL's own reader
// reads it, and a damaged file is refused with its line and the reason instead of the crash PCL's
// reader has on some of them.
#include <pcl/io/pcd_io.h>

#include <catch2/catch.hpp>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "pceslam/drivers/pcd.hpp"
#include "pceslam/drivers/sweep_source.hpp"

using namespace pceslam::drivers;
namespace fs = std::filesystem;
using Catch::Matchers::Contains;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / "pceslam-tests" / "pcd";
  fs::create_directories(d);
  return d / name;
}

/// x y z (float32), intensity (uint8), ring (uint16), t (float64), normal (3 x float32), id (int32).
pcl::PCLPointCloud2 sample_cloud(std::uint32_t n) {
  pcl::PCLPointCloud2 c;
  std::uint32_t off = 0;
  const auto field = [&](const char* name, std::uint8_t type, std::uint32_t size, std::uint32_t count) {
    pcl::PCLPointField f;
    f.name = name;
    f.offset = off;
    f.datatype = type;
    f.count = count;
    c.fields.push_back(f);
    off += size * count;
  };
  field("x", pcl::PCLPointField::FLOAT32, 4, 1);
  field("y", pcl::PCLPointField::FLOAT32, 4, 1);
  field("z", pcl::PCLPointField::FLOAT32, 4, 1);
  field("intensity", pcl::PCLPointField::UINT8, 1, 1);
  field("ring", pcl::PCLPointField::UINT16, 2, 1);
  field("t", pcl::PCLPointField::FLOAT64, 8, 1);
  field("normal", pcl::PCLPointField::FLOAT32, 4, 3);
  field("id", pcl::PCLPointField::INT32, 4, 1);
  c.point_step = off;
  c.width = n;
  c.height = 1;
  c.row_step = c.point_step * n;
  c.data.resize(static_cast<std::size_t>(c.row_step));
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-80.0F, 80.0F);
  for (std::uint32_t i = 0; i < n; ++i) {
    std::uint8_t* p = c.data.data() + static_cast<std::size_t>(i) * c.point_step;
    const float xyz[3] = {u(rng), u(rng), u(rng) / 8.0F};
    const auto intensity = static_cast<std::uint8_t>(i % 256);
    const auto ring = static_cast<std::uint16_t>(i % 16);
    const double t = 1.7e9 + 1e-5 * i;
    const float normal[3] = {0.0F, 0.6F, -0.8F};
    const auto id = static_cast<std::int32_t>(i) - 500;
    std::memcpy(p + 0, xyz, 12);
    std::memcpy(p + 12, &intensity, 1);
    std::memcpy(p + 13, &ring, 2);
    std::memcpy(p + 15, &t, 8);
    std::memcpy(p + 23, normal, 12);
    std::memcpy(p + 35, &id, 4);
  }
  return c;
}

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream all;
  all << in.rdbuf();
  return all.str();
}

void require_same_layout(const pcl::PCLPointCloud2& a, const pcl::PCLPointCloud2& b) {
  REQUIRE(a.fields.size() == b.fields.size());
  for (std::size_t i = 0; i < a.fields.size(); ++i) {
    CHECK(a.fields[i].name == b.fields[i].name);
    CHECK(a.fields[i].offset == b.fields[i].offset);
    CHECK(a.fields[i].datatype == b.fields[i].datatype);
    CHECK(a.fields[i].count == b.fields[i].count);
  }
  CHECK(a.point_step == b.point_step);
  CHECK(a.width == b.width);
  CHECK(a.height == b.height);
}

}  // namespace

TEST_CASE("PCD files PCL writes read back as PCL's own reader reads them", "[files][pcd]") {
  const auto cloud = sample_cloud(1000);
  pcl::PCDWriter writer;
  const fs::path bin = scratch("binary.pcd");
  const fs::path packed = scratch("compressed.pcd");
  const fs::path text = scratch("ascii.pcd");
  REQUIRE(writer.writeBinary(bin.string(), cloud) == 0);
  REQUIRE(writer.writeBinaryCompressed(packed.string(), cloud) == 0);
  REQUIRE(writer.writeASCII(text.string(), cloud, Eigen::Vector4f::Zero(), Eigen::Quaternionf::Identity(), 17) == 0);
  for (const auto& path : {bin, packed, text}) {
    INFO(path.filename().string());
    pcl::PCLPointCloud2 theirs;
    REQUIRE(pcl::PCDReader().read(path.string(), theirs) == 0);
    const auto ours = read_pcd(path);
    require_same_layout(ours, theirs);
    require_same_layout(ours, cloud);
    CHECK(ours.data == theirs.data);
    CHECK(ours.data == cloud.data);
  }
  // pcd_binary_bytes (the tiles' writer) round trip.
  const auto again = parse_pcd(pcd_binary_bytes(cloud), "memory");
  require_same_layout(again, cloud);
  CHECK(again.data == cloud.data);
  REQUIRE(find_pcd_field(again, "normal") != nullptr);
  CHECK(find_pcd_field(again, "normal")->count == 3);
  CHECK(find_pcd_field(again, "missing") == nullptr);
}

TEST_CASE("An empty cloud and a .PCD v.5 header (POINTS only) are read", "[files][pcd]") {
  const auto empty = parse_pcd("VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 0\nHEIGHT 1\nPOINTS 0\nDATA binary\n", "empty");
  CHECK(empty.width == 0);
  CHECK(empty.data.empty());
  const auto old = parse_pcd("# .PCD v.5\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 2\nDATA ascii\n1 2 3\n\n4 5 nan\n", "old");
  REQUIRE(old.width == 2);
  REQUIRE(old.data.size() == 24);
  float v[6];
  std::memcpy(v, old.data.data(), sizeof v);
  CHECK(v[0] == 1.0F);
  CHECK(v[4] == 5.0F);
  CHECK(std::isnan(v[5]));
}

TEST_CASE("A damaged PCD file is refused with its line and the reason", "[files][pcd][bad-input]") {
  const std::string head = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n";
  struct Case {
    std::string bytes;
    std::string reason;
  };
  const std::vector<Case> cases = {
      {"", "no DATA line"},
      {head + "WIDTH 2\n", "no DATA line"},
      {"FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA binary\n", "line 2: SIZE has 2 entries for 3 fields"},
      {"FIELDS x\nSIZE 3\nTYPE F\nWIDTH 1\nDATA binary\n", "line 3: field x: TYPE F with SIZE 3 is no PCD type"},
      {"FIELDS x\nSIZE 4\nTYPE Q\nWIDTH 1\nDATA binary\n", "TYPE Q with SIZE 4 is no PCD type"},
      {"FIELDS x\nSIZE 4\nTYPE F\nCOUNT 0\nWIDTH 1\nDATA binary\n", "field x: COUNT 0"},
      {head + "WIDTH 2\nWIDTH 3\nDATA binary\n", "line 5: WIDTH is given twice"},
      {head + "WIDTH -1\nDATA binary\n", "WIDTH \"-1\" is not a number"},
      {head + "WIDTH 99999999999\nDATA binary\n", "WIDTH \"99999999999\" is not a number of its range"},
      {head + "WIDTH 2\nHEIGHT 3\nPOINTS 5\nDATA binary\n", "POINTS 5 is not WIDTH x HEIGHT = 6"},
      {head + "HEIGHT 3\nDATA binary\n", "no WIDTH or POINTS line"},
      {head + "WIDTH 2\nDATA binary\n" + std::string(23, '\0'), "2 points need 24 bytes of data, the file has 23"},
      {head + "WIDTH 4294967295\nHEIGHT 4294967295\nDATA binary\n", "18446744065119617025 points of 12 bytes: more than any file holds"},
      {head + "WIDTH 1\nDATA xml\n", "DATA xml is none of ascii, binary, binary_compressed"},
      {head + "WIDTH 1\nCOLOR red\nDATA binary\n", "line 5: \"COLOR\" is not a PCD header line"},
      {head + "WIDTH 2\nDATA ascii\n1 2 3\n", "ascii data ends after 1 of 2 points"},
      {head + "WIDTH 1\nDATA ascii\n1 2\n", "point 0 (data line 1) has 2 of 3 values"},
      {head + "WIDTH 1\nDATA ascii\n1 2 zz\n", "field z: \"zz\" is not a value of its type"},
      {head + "WIDTH 1\nDATA ascii\n1 2 1e39\n", "field z: \"1e39\" is not a value of its type"},
      {"FIELDS r\nSIZE 1\nTYPE U\nWIDTH 1\nDATA ascii\n256\n", "field r: \"256\" is not a value of its type"},
      {head + "WIDTH 1\nDATA binary_compressed\n\x01", "binary_compressed data without its two sizes"},
      {head + "WIDTH 1\nDATA binary_compressed\n" + std::string("\x40\0\0\0\x0c\0\0\0", 8), "compressed size 64 beyond the end of the file"},
      {head + "WIDTH 1\nDATA binary_compressed\n" + std::string("\x01\0\0\0\x10\0\0\0\0", 9), "uncompressed size 16 is not the 12 bytes of 1 points"},
      {head + "WIDTH 100\nDATA binary_compressed\n" + std::string("\x01\0\0\0\xb0\x04\0\0\0", 9), "1 compressed bytes cannot hold 1200"},
      // A back reference before the start of the output.
      {head + "WIDTH 1\nDATA binary_compressed\n" + std::string("\x02\0\0\0\x0c\0\0\0\xe0\x05", 10), "does not decompress to 12 bytes: damaged"},
  };
  for (const auto& c : cases) {
    INFO(c.bytes.substr(0, 200));
    try {
      (void)parse_pcd(c.bytes, "t.pcd");
      FAIL("accepted");
    } catch (const std::runtime_error& e) {
      CHECK_THAT(e.what(), Contains("t.pcd: ") && Contains(c.reason));
    }
  }
}

TEST_CASE("The header that crashed PCL's reader (found by fuzz_map) is refused", "[files][pcd][bad-input]") {
  // tests/fuzz/regressions/map/pcl-reader-segv without its first byte (the fuzz target's selector).
  const fs::path input = fs::path(PCESLAM_SOURCE_DIR) / "tests/fuzz/regressions/map/pcl-reader-segv";
  const std::string bytes = file_bytes(input);
  REQUIRE(bytes.size() > 1);
  const fs::path p = scratch("pcl-reader-segv.pcd");
  {
    std::ofstream out(p, std::ios::binary);
    out << bytes.substr(1);
  }
  CHECK_THROWS_WITH(read_pcd(p), Contains("pcl-reader-segv.pcd: line 3: \"7.FE0IDS\" is not a PCD header line"));
  CHECK_THROWS_WITH(read_pcd(scratch("missing.pcd")), Contains("missing.pcd: cannot read"));
}

TEST_CASE("A sweep PCD with NaN intensity and ring reads, and a point with no valid time is refused", "[files][pcd][bad-input]") {
  // Found by fuzz_map: a NaN cast to an integer (undefined behaviour) in read_sweep_pcd.
  const fs::path p = scratch("nan-fields.pcd");
  const auto write = [&p](const std::string& rows) {
    std::ofstream out(p, std::ios::binary);
    out << "FIELDS x y z intensity ring time\nSIZE 4 4 4 4 4 4\nTYPE F F F F F F\nWIDTH 2\nDATA ascii\n" << rows;
  };
  write("1 2 3 nan nan 0.01\n4 5 6 300 -2 0.02\n");
  const Sweep s = read_sweep_pcd(p, SweepFileConfig{}, 0);
  REQUIRE(s.points.size() == 2);
  CHECK(s.points[0].intensity == 0);
  CHECK(s.points[0].ring == 0);
  CHECK(s.points[1].intensity == 255);
  CHECK(s.points[1].ring == 0);
  CHECK(s.points[1].stamp_ns - s.start_ns == 20'000'000);
  write("1 2 3 10 1 0.01\n4 5 6 10 1 nan\n");
  CHECK_THROWS_WITH(read_sweep_pcd(p, SweepFileConfig{}, 0), Contains("nan-fields.pcd: point 1 has no valid time"));
  write("1 2 3 10 1 0.01\n4 5 6 10 1 1e30\n");
  CHECK_THROWS_WITH(read_sweep_pcd(p, SweepFileConfig{}, 0), Contains("point 1 has no valid time"));
}
