#include <catch2/catch.hpp>

#include "pceslam/drivers/packet_writer.hpp"
#include "pceslam/drivers/position_packet.hpp"

using namespace pceslam::drivers;

TEST_CASE("Position packet: stamp, PPS and the sentence up to the first NUL", "[position]") {
  const std::string nmea = nmea_sentence("GPRMC,214106,A,3707.8178,N,12139.2690,W,010.3,188.2,230715,013.8,E,D");
  const auto bytes = build_position_packet(2467108343U % 3600000000U, PpsStatus::locked, nmea);
  const auto r = parse_position_packet(bytes);
  REQUIRE(r.ok());
  CHECK(r->stamp_us == 2467108343U % 3600000000U);
  CHECK(r->pps == PpsStatus::locked);
  CHECK(r->nmea == nmea);
}

TEST_CASE("Position packet errors", "[position]") {
  auto bytes = build_position_packet(1000, PpsStatus::absent, "");
  CHECK(parse_position_packet(Bytes(bytes.data(), 511)).error() == DropReason::bad_size);
  CHECK(parse_position_packet(bytes)->nmea.empty());
  bytes[kPpsOffset] = 9;
  CHECK(parse_position_packet(bytes)->pps == PpsStatus::error);
  write_u32_le(bytes, kPositionStampOffset, 3'600'000'000U);
  CHECK(parse_position_packet(bytes).error() == DropReason::bad_timestamp);
  // A sentence filling all 128 bytes without a NUL stays inside its field.
  auto full = build_position_packet(1, PpsStatus::locked, std::string(200, 'A'));
  CHECK(parse_position_packet(full)->nmea.size() == kNmeaMaxLength);
}
