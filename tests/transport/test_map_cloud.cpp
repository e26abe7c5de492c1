// rt/pceslam/map: ROS 2 sensor_msgs/PointCloud2. Round trip, the type name and byte layout a
// ROS 2 node sees, and clouds from other writers with fields we cannot read.
#include <catch2/catch.hpp>
#include <cstring>
#include <string>

#include "helpers.hpp"
#include "raw_dds.hpp"
#include "ros2.h"

namespace tr = pceslam::transport;
using namespace pceslam::test::transport;
using Catch::Matchers::Contains;
using std::chrono::milliseconds;

namespace {

void require_same_cloud(const tr::MapCloudSample& got, const tr::MapCloudSample& sent) {
  CHECK(got.stamp_ns == sent.stamp_ns);
  CHECK(got.frame_id == sent.frame_id);
  CHECK(got.points == sent.points);
  CHECK(got.intensity == sent.intensity);
}

/// Publishes `warmup` until `sub` receives one (rt/pceslam/map is VOLATILE: nothing written
/// before the match arrives), then drains what is queued. False after 20 s.
bool wait_until_matched(tr::MapPublisher& pub, tr::Subscriber& sub) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  const tr::MapCloudSample warmup = test_cloud(1, 0);
  tr::MapCloudSample got;
  bool matched = false;
  while (!matched && std::chrono::steady_clock::now() < deadline) {
    pub.publish(warmup);
    matched = sub.take(got, milliseconds(100));
  }
  while (matched && sub.take(got, milliseconds(300))) {
  }
  return matched;
}

/// XCDR1, little-endian, each primitive aligned to its size from the start of the body: the
/// layout rmw_cyclonedds reads, written by hand from the ROS 2 message definitions.
struct Cdr {
  std::vector<std::uint8_t> body;
  Cdr& raw(const void* p, std::size_t n) {
    const auto* b = static_cast<const std::uint8_t*>(p);
    body.insert(body.end(), b, b + n);
    return *this;
  }
  Cdr& u8(std::uint8_t v) { return raw(&v, 1); }
  Cdr& u32(std::uint32_t v) { return align4().raw(&v, 4); }
  Cdr& i32(std::int32_t v) { return align4().raw(&v, 4); }
  /// Length with the terminating NUL, the characters, the NUL.
  Cdr& str(const std::string& s) { return u32(static_cast<std::uint32_t>(s.size() + 1)).raw(s.c_str(), s.size() + 1); }

 private:
  Cdr& align4() {
    body.resize((body.size() + 3) / 4 * 4, 0);
    return *this;
  }
};

/// A PointCloud2 as another program might write it: fields, sizes and data as given.
struct RawCloud {
  std::vector<sensor_msgs_msg_dds__PointField_> fields;
  std::vector<std::uint8_t> data;
  sensor_msgs_msg_dds__PointCloud2_ msg{};

  void field(const char* name, std::uint32_t offset, std::uint8_t datatype = 7, std::uint32_t count = 1) {
    fields.push_back({const_cast<char*>(name), offset, datatype, count});
  }
  /// Points to `fields` and `data`: call after the last change to either.
  const sensor_msgs_msg_dds__PointCloud2_& finish(std::uint32_t width, std::uint32_t height, std::uint32_t point_step,
                                                  std::uint32_t row_step) {
    msg.header_.stamp_ = {1'700'000'000, 5};
    msg.header_.frame_id_ = const_cast<char*>("velodyne");
    msg.width_ = width;
    msg.height_ = height;
    msg.point_step_ = point_step;
    msg.row_step_ = row_step;
    const auto nf = static_cast<std::uint32_t>(fields.size());
    msg.fields_ = {nf, nf, fields.data(), false};
    const auto nd = static_cast<std::uint32_t>(data.size());
    msg.data_ = {nd, nd, data.data(), false};
    return msg;
  }
};

/// x y z intensity, float32 at 0 4 8 12, data for 2 points: the shape of ours, to break one thing of.
RawCloud good_shape() {
  RawCloud c;
  c.field("x", 0);
  c.field("y", 4);
  c.field("z", 8);
  c.field("intensity", 12);
  c.data.assign(32, 0);
  return c;
}

}  // namespace

TEST_CASE("map cloud: PointCloud2 round trip on rt/pceslam/map", "[transport][map]") {
  const auto cfg = loopback_config("map-cloud");
  tr::Subscriber sub(cfg, tr::Topic::map_cloud);
  tr::MapPublisher pub(cfg);
  REQUIRE(wait_until_matched(pub, sub));
  // Empty, small, and 100 000 points (1.6 MB: fragmented on the wire).
  for (const std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{17}, std::size_t{100'000}}) {
    INFO(n << " points");
    tr::MapCloudSample sent = test_cloud(n, n + 1);
    sent.frame_id = "map_" + std::to_string(n);
    pub.publish(sent);
    tr::MapCloudSample got;
    REQUIRE(sub.take(got, milliseconds(10000)));
    require_same_cloud(got, sent);
  }
  tr::MapCloudSample bad = test_cloud(3, 1);
  bad.intensity.pop_back();
  CHECK_THROWS_AS(pub.publish(bad), std::invalid_argument);
}

TEST_CASE("map: the ROS 2 type names and PointCloud2's byte layout", "[transport][map]") {
  const auto cfg = loopback_config("map-typename");
  RawDomain raw(cfg);
  const auto qos = map_cloud_qos();
  const dds_entity_t reader = raw.reader("rt/pceslam/map", sensor_msgs_msg_dds__PointCloud2__desc, qos.get());
  tr::MapPublisher pub(cfg);
  const auto types = raw.writer_types(2, std::chrono::seconds(20));
  CHECK(types.at("rt/pceslam/map") == "sensor_msgs::msg::dds_::PointCloud2_");
  CHECK(types.at("pceslam/map_tile") == "pceslam::msg::MapTile");

  tr::MapCloudSample sent = test_cloud(2, 9);
  sent.stamp_ns = -1'500'000'001;  // before 1970: sec -2, nanosec 499999999 in ROS's representation
  std::vector<std::uint8_t> bytes;
  for (int i = 0; i < 200 && bytes.empty(); ++i) {
    pub.publish(sent);
    bytes = take_serialized(reader, milliseconds(100));
  }
  Cdr want;
  want.i32(-2).u32(499'999'999).str("map");  // header: stamp (sec, nanosec), frame_id
  want.u32(1).u32(2);                        // height, width
  want.u32(4);                               // fields: name, offset, datatype (FLOAT32), count
  for (const auto& [name, offset] : {std::pair{"x", 0U}, {"y", 4U}, {"z", 8U}, {"intensity", 12U}})
    want.str(name).u32(offset).u8(7).u32(1);
  want.u8(0).u32(16).u32(32);  // is_bigendian, point_step, row_step
  want.u32(32);                // data
  for (std::size_t i = 0; i < 2; ++i) want.raw(sent.points[i].data(), 12).raw(&sent.intensity[i], 4);
  want.u8(1);  // is_dense
  REQUIRE(bytes.size() >= 4 + want.body.size());
  CHECK(bytes[0] == 0x00);  // CDR_LE
  CHECK(bytes[1] == 0x01);
  CHECK(std::vector<std::uint8_t>(bytes.begin() + 4, bytes.begin() + 4 + static_cast<long>(want.body.size())) ==
        want.body);
  CHECK(bytes.size() - 4 - want.body.size() < 4);  // at most the padding to 4
}

TEST_CASE("map cloud: fields found by name, wherever they are", "[transport][map]") {
  const auto cfg = loopback_config("map-cloud-foreign");
  RawDomain raw(cfg);
  const auto qos = map_cloud_qos();
  const dds_entity_t writer = raw.writer("rt/pceslam/map", sensor_msgs_msg_dds__PointCloud2__desc, qos.get());
  tr::Subscriber sub(cfg, tr::Topic::map_cloud);
  REQUIRE(wait_for_reader(writer, std::chrono::seconds(20)));
  // Another driver's layout: extra fields, x y z out of order, 2 rows of 3 with 4 bytes of row padding.
  RawCloud c;
  c.field("ring", 0, 4);
  c.field("intensity", 4);
  c.field("z", 8);
  c.field("x", 12);
  c.field("y", 16);
  c.field("time", 20, 8);
  constexpr std::uint32_t step = 28, row = 3 * step + 4;
  c.data.assign(2 * row, 0xAB);
  for (std::uint32_t r = 0; r < 2; ++r) {
    for (std::uint32_t k = 0; k < 3; ++k) {
      const float v = static_cast<float>(10 * r + k);
      const std::array<float, 4> izxy = {v + 0.5f, -v, v * 2, v * 3};
      std::memcpy(c.data.data() + r * row + k * step + 4, izxy.data(), sizeof izxy);
    }
  }
  REQUIRE(dds_write(writer, &c.finish(3, 2, step, row)) == DDS_RETCODE_OK);
  tr::MapCloudSample got;
  REQUIRE(sub.take(got, milliseconds(5000)));
  CHECK(got.stamp_ns == 1'700'000'000'000'000'005);
  CHECK(got.frame_id == "velodyne");
  REQUIRE(got.points.size() == 6);
  for (std::size_t i = 0; i < 6; ++i) {
    const float v = static_cast<float>(10 * (i / 3) + i % 3);
    CHECK(got.points[i] == std::array<float, 3>{v * 2, v * 3, -v});
    CHECK(got.intensity[i] == v + 0.5f);
  }
}

TEST_CASE("map cloud: a PointCloud2 we cannot read is a clear error, not a crash", "[transport][map]") {
  const auto cfg = loopback_config("map-cloud-bad");
  RawDomain raw(cfg);
  const auto qos = map_cloud_qos();
  const dds_entity_t writer = raw.writer("rt/pceslam/map", sensor_msgs_msg_dds__PointCloud2__desc, qos.get());
  tr::Subscriber sub(cfg, tr::Topic::map_cloud);
  REQUIRE(wait_for_reader(writer, std::chrono::seconds(20)));
  const auto expect_error = [&](const sensor_msgs_msg_dds__PointCloud2_& msg, const std::string& reason) {
    INFO(reason);
    REQUIRE(dds_write(writer, &msg) == DDS_RETCODE_OK);
    tr::MapCloudSample got;
    CHECK_THROWS_AS(sub.take(got, milliseconds(5000)), std::runtime_error);
    // The same again, for the message: the first take consumed the sample.
    REQUIRE(dds_write(writer, &msg) == DDS_RETCODE_OK);
    CHECK_THROWS_WITH(sub.take(got, milliseconds(5000)), Contains("rt/pceslam/map") && Contains(reason));
  };
  RawCloud no_intensity = good_shape();
  no_intensity.fields.pop_back();
  expect_error(no_intensity.finish(2, 1, 16, 32), "no field 'intensity' (fields: x, y, z)");
  RawCloud doubles = good_shape();
  doubles.fields[0].datatype_ = 8;
  expect_error(doubles.finish(2, 1, 16, 32), "field 'x' has datatype 8 and count 1, not FLOAT32 (7) and 1");
  RawCloud vector = good_shape();
  vector.fields[2].count_ = 3;
  expect_error(vector.finish(2, 1, 16, 32), "field 'z' has datatype 7 and count 3");
  RawCloud outside = good_shape();
  outside.fields[3].offset_ = 14;
  expect_error(outside.finish(2, 1, 16, 32), "field 'intensity' at offset 14 does not fit in point_step 16");
  RawCloud big_endian = good_shape();
  big_endian.finish(2, 1, 16, 32);
  big_endian.msg.is_bigendian_ = true;
  expect_error(big_endian.msg, "big-endian");
  RawCloud short_data = good_shape();
  short_data.data.resize(31);
  expect_error(short_data.finish(2, 1, 16, 32), "data has 31 bytes, height 1 x width 2 points need 32");
  RawCloud short_rows = good_shape();
  expect_error(short_rows.finish(2, 1, 16, 16), "row_step 16 is less than width 2 x point_step 16");
  RawCloud huge = good_shape();
  expect_error(huge.finish(0x10000, 0x10000, 16, 0x100000), "data has 32 bytes");

  // And the subscriber goes on: a good cloud after all that.
  RawCloud good = good_shape();
  REQUIRE(dds_write(writer, &good.finish(2, 1, 16, 32)) == DDS_RETCODE_OK);
  tr::MapCloudSample got;
  REQUIRE(sub.take(got, milliseconds(5000)));
  CHECK(got.points.size() == 2);
}
