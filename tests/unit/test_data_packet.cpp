#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "pceslam/drivers/data_packet.hpp"
#include "pceslam/drivers/packet_writer.hpp"

using namespace pceslam::drivers;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Expected {
  double x, y, z;
};

/// The sensor-frame point of a return (x forward, y left), from the manual's formulas.
Expected expected_point(double range_m, double elevation_deg, double azimuth_cdeg, double offset_m) {
  const double w = elevation_deg * kDeg;
  const double a = azimuth_cdeg / 100.0 * kDeg;
  return {range_m * std::cos(w) * std::cos(a), -range_m * std::cos(w) * std::sin(a), range_m * std::sin(w) + offset_m};
}

void check_point(const Point& p, const Expected& e) {
  CHECK(std::abs(static_cast<double>(p.x) - e.x) < 1e-3);
  CHECK(std::abs(static_cast<double>(p.y) - e.y) < 1e-3);
  CHECK(std::abs(static_cast<double>(p.z) - e.z) < 1e-3);
}

}  // namespace

TEST_CASE("VLP-16 single return: position, ring and time of hand-built returns", "[packet]") {
  DataPacketBuilder b(ReturnMode::strongest, 0x22);
  for (std::size_t blk = 0; blk < 12; ++blk) {
    b.set_azimuth(blk, static_cast<std::uint16_t>((35900 + 40 * blk) % 36000));  // crosses 0 inside the packet
    for (std::size_t c = 0; c < 32; ++c) b.set_return(blk, c, static_cast<std::uint16_t>(5000 + 100 * c), static_cast<std::uint8_t>(c));
  }
  b.set_stamp(123'456'789);
  const auto h = parse_data_packet(b.bytes());
  REQUIRE(h.ok());
  CHECK(h->return_mode == ReturnMode::strongest);
  DataPacketDecoder dec(SensorModel::vlp16, DecoderConfig{});
  std::vector<Point> pts;
  DropCounters drops;
  const std::int64_t t0 = 1'000'000'000'000LL;
  dec.decode(h.value(), b.bytes(), t0, 0, 12, pts, drops);
  REQUIRE(pts.size() == 384);
  for (std::size_t i = 1; i < pts.size(); ++i) REQUIRE(pts[i].stamp_ns > pts[i - 1].stamp_ns);

  // Block 0, channel 0: laser 0 (-15 deg, ring 0, +11.2 mm), at the block azimuth, at the stamp.
  const Point& p0 = pts[0];
  CHECK(p0.ring == 0);
  CHECK(p0.stamp_ns == t0);
  CHECK(p0.intensity == 0);
  check_point(p0, expected_point(10.0, -15.0, 35900.0, 0.0112));

  // Block 0, channel 17: laser 1 (+1 deg, ring 8, -0.7 mm) of the second firing sequence,
  // 55.296 + 2.304 us after the stamp, azimuth interpolated over the 40 cdeg block gap.
  const Point& p17 = pts[17];
  CHECK(p17.ring == 8);
  CHECK(p17.stamp_ns == t0 + 57'600);
  check_point(p17, expected_point((5000 + 1700) * 0.002, 1.0, 35900.0 + 40.0 * 57.6 / 110.592, -0.0007));

  // Block 11, channel 31: laser 15 (+15 deg, ring 15): 11 x 110.592 + 55.296 + 15 x 2.304 = 1306.368 us;
  // the last block reuses the previous gap.
  const Point& last = pts.back();
  CHECK(last.ring == 15);
  CHECK(last.stamp_ns == t0 + 1'306'368);
  check_point(last, expected_point((5000 + 3100) * 0.002, 15.0, (35900.0 + 440.0 + 40.0 * (55.296 + 34.56) / 110.592) - 36000.0, -0.0112));
}

TEST_CASE("Range limits and zero returns are dropped and counted", "[packet]") {
  DataPacketBuilder b(ReturnMode::last, 0x22);
  for (std::size_t blk = 0; blk < 12; ++blk) b.set_azimuth(blk, static_cast<std::uint16_t>(100 * blk));
  b.set_return(0, 0, 0, 1);         // no return
  b.set_return(0, 1, 100, 1);       // 0.2 m: below 0.4
  b.set_return(0, 2, 65000, 1);     // 130 m: above 120
  b.set_return(0, 3, 1000, 7);      // 2 m: kept
  const auto h = parse_data_packet(b.bytes());
  REQUIRE(h.ok());
  DecoderConfig cfg;
  cfg.max_range_m = 120.0;
  DataPacketDecoder dec(SensorModel::vlp16, cfg);
  std::vector<Point> pts;
  DropCounters drops;
  dec.decode(h.value(), b.bytes(), 0, 0, 1, pts, drops);
  REQUIRE(pts.size() == 1);
  CHECK(pts[0].intensity == 7);
  CHECK(pts[0].return_type == static_cast<std::uint8_t>(ReturnFlag::last));
  CHECK(drops[DropReason::zero_range] == 29);
  CHECK(drops[DropReason::below_min_range] == 1);
  CHECK(drops[DropReason::above_max_range] == 1);
}

TEST_CASE("VLP-16 dual return keeps both returns where they differ and marks them", "[packet][dual]") {
  DataPacketBuilder b(ReturnMode::dual, 0x22);
  for (std::size_t blk = 0; blk < 12; ++blk) b.set_azimuth(blk, static_cast<std::uint16_t>(1000 + 40 * (blk / 2)));
  // Channel 0: last weak (block 0), strongest far brighter (block 1).
  b.set_return(0, 0, 1000, 10);
  b.set_return(1, 0, 2000, 90);
  // Channel 1: a single return, repeated in both blocks.
  b.set_return(0, 1, 3000, 40);
  b.set_return(1, 1, 3000, 40);
  // Channel 2: the last return is also the strongest; block 1 holds the second strongest.
  b.set_return(0, 2, 4000, 80);
  b.set_return(1, 2, 1500, 20);
  // Channel 3: two returns of equal reflectivity: the odd block is the strongest.
  b.set_return(0, 3, 5000, 30);
  b.set_return(1, 3, 2000, 30);
  // Channel 4: the odd block is empty: the last return is the only one.
  b.set_return(0, 4, 6000, 60);
  // Pair 1 (blocks 2, 3), channel 16: one return, 110.592 + 55.296 us after the stamp.
  b.set_return(2, 16, 2500, 5);
  b.set_return(3, 16, 2500, 5);
  const auto h = parse_data_packet(b.bytes());
  REQUIRE(h.ok());
  REQUIRE(h->return_mode == ReturnMode::dual);
  DataPacketDecoder dec(SensorModel::vlp16, DecoderConfig{});
  std::vector<Point> pts;
  DropCounters drops;
  dec.decode(h.value(), b.bytes(), 0, 0, 12, pts, drops);
  REQUIRE(pts.size() == 9);
  CHECK(pts[0].return_type == static_cast<std::uint8_t>(ReturnFlag::last));
  CHECK(pts[0].stamp_ns == 0);
  CHECK(pts[1].return_type == static_cast<std::uint8_t>(ReturnFlag::strongest));
  CHECK(pts[1].stamp_ns == 0);
  check_point(pts[1], expected_point(4.0, -15.0, 1000.0, 0.0112));
  CHECK(pts[2].return_type == (ReturnFlag::last | ReturnFlag::strongest));
  CHECK(pts[2].ring == 8);
  CHECK(pts[3].return_type == (ReturnFlag::last | ReturnFlag::strongest));
  CHECK(pts[4].return_type == static_cast<std::uint8_t>(ReturnFlag::second_strongest));
  CHECK(pts[4].intensity == 20);
  CHECK(pts[5].return_type == static_cast<std::uint8_t>(ReturnFlag::last));
  CHECK(pts[5].intensity == 30);
  CHECK(pts[6].return_type == static_cast<std::uint8_t>(ReturnFlag::strongest));
  CHECK(pts[7].return_type == (ReturnFlag::last | ReturnFlag::strongest));
  CHECK(pts[7].intensity == 60);
  CHECK(pts[8].stamp_ns == 110'592 + 55'296);
  // Dual-mode gaps run pair to pair: 40 cdeg over one firing of 110.592 us.
  check_point(pts[8], expected_point(5.0, -15.0, 1040.0 + 40.0 * 55.296 / 110.592, 0.0112));
}

TEST_CASE("VLP-16 Hi-Res geometry: +-10 degrees", "[packet]") {
  DataPacketBuilder b(ReturnMode::strongest, 0x24);
  for (std::size_t blk = 0; blk < 12; ++blk) b.set_azimuth(blk, static_cast<std::uint16_t>(9000 + 40 * blk));
  b.set_return(0, 1, 10000, 1);   // laser 1: +0.667 deg, -0.9 mm
  b.set_return(0, 15, 10000, 1);  // laser 15: +10 deg, -7.4 mm
  const auto h = parse_data_packet(b.bytes());
  REQUIRE(h.ok());
  REQUIRE(model_from_product(h->product_byte) == SensorModel::vlp16_hires);
  DataPacketDecoder dec(SensorModel::vlp16_hires, DecoderConfig{});
  std::vector<Point> pts;
  DropCounters drops;
  dec.decode(h.value(), b.bytes(), 0, 0, 12, pts, drops);
  REQUIRE(pts.size() == 2);
  check_point(pts[0], expected_point(20.0, 0.667, 9000.0 + 40.0 * 2.304 / 110.592, -0.0009));
  CHECK(pts[0].ring == 8);
  check_point(pts[1], expected_point(20.0, 10.0, 9000.0 + 40.0 * 34.56 / 110.592, -0.0074));
  CHECK(pts[1].ring == 15);
  CHECK(pts[1].stamp_ns == 34'560);
}

TEST_CASE("HDL-32E: 32 lasers per block, 46.08 us per firing, 1.152 us per laser", "[packet]") {
  DataPacketBuilder b(ReturnMode::strongest, 0x21);
  for (std::size_t blk = 0; blk < 12; ++blk) b.set_azimuth(blk, static_cast<std::uint16_t>(18000 + 16 * blk));
  b.set_return(3, 0, 5000, 1);   // laser 0: -30.67 deg, ring 0
  b.set_return(3, 31, 5000, 2);  // laser 31: +10.67 deg, ring 31
  b.set_return(3, 15, 5000, 3);  // laser 15: 0 deg, ring 23
  const auto h = parse_data_packet(b.bytes());
  REQUIRE(h.ok());
  DecoderConfig cfg;
  DataPacketDecoder dec(SensorModel::hdl32e, cfg);
  std::vector<Point> pts;
  DropCounters drops;
  dec.decode(h.value(), b.bytes(), 0, 0, 12, pts, drops);
  REQUIRE(pts.size() == 3);
  CHECK(pts[0].ring == 0);
  CHECK(pts[0].stamp_ns == 3 * 46'080);
  check_point(pts[0], expected_point(10.0, -30.67, 18048.0, 0.0));
  CHECK(pts[1].ring == 23);
  CHECK(pts[1].stamp_ns == 3 * 46'080 + 15 * 1'152);
  check_point(pts[1], expected_point(10.0, 0.0, 18048.0 + 16.0 * 15 * 1.152 / 46.08, 0.0));
  CHECK(pts[2].ring == 31);
  check_point(pts[2], expected_point(10.0, 10.67, 18048.0 + 16.0 * 31 * 1.152 / 46.08, 0.0));
}

TEST_CASE("Malformed data packets are rejected with a reason", "[packet]") {
  DataPacketBuilder b(ReturnMode::strongest, 0x22);
  CHECK(parse_data_packet(Bytes(b.bytes().data(), 1205)).error() == DropReason::bad_size);
  std::vector<std::uint8_t> big(b.bytes().begin(), b.bytes().end());
  big.push_back(0);
  CHECK(parse_data_packet(big).error() == DropReason::bad_size);
  CHECK(parse_data_packet(Bytes{}).error() == DropReason::bad_size);
  auto flag = b;
  flag.bytes()[500] = 0x00;  // block 5's flag
  CHECK(parse_data_packet(flag.bytes()).error() == DropReason::bad_flag);
  auto az = b;
  az.set_azimuth(7, 36000);
  CHECK(parse_data_packet(az.bytes()).error() == DropReason::bad_azimuth);
  auto st = b;
  st.set_stamp(3'600'000'000U);
  CHECK(parse_data_packet(st.bytes()).error() == DropReason::bad_timestamp);
}

TEST_CASE("Old firmware without factory bytes: dual mode inferred from paired azimuths", "[packet]") {
  DataPacketBuilder b(ReturnMode::strongest, 0x00);
  b.bytes()[kReturnModeOffset] = 0;
  for (std::size_t blk = 0; blk < 12; ++blk) b.set_azimuth(blk, static_cast<std::uint16_t>(40 * (blk / 2)));
  CHECK(parse_data_packet(b.bytes())->return_mode == ReturnMode::dual);
  for (std::size_t blk = 0; blk < 12; ++blk) b.set_azimuth(blk, static_cast<std::uint16_t>(40 * blk));
  CHECK(parse_data_packet(b.bytes())->return_mode == ReturnMode::strongest);
}
