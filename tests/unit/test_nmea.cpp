#include <catch2/catch.hpp>

#include "pceslam/drivers/nmea.hpp"
#include "pceslam/drivers/packet_writer.hpp"

using namespace pceslam::drivers;

namespace {
const RmcSentence& rmc_of(const Result<NmeaSentence>& r) { return std::get<RmcSentence>(r.value()); }
const GgaSentence& gga_of(const Result<NmeaSentence>& r) { return std::get<GgaSentence>(r.value()); }
}  // namespace

TEST_CASE("Garmin RMC from the VLP-16 manual parses fully", "[nmea]") {
  const auto r = parse_nmea("$GPRMC,214106,A,3707.8178,N,12139.2690,W,010.3,188.2,230715,013.8,E,D*05\r\n");
  REQUIRE(r.ok());
  const auto& m = rmc_of(r);
  CHECK(m.valid);
  CHECK(*m.latitude_deg == Approx(37.0 + 7.8178 / 60.0).epsilon(1e-12));
  CHECK(*m.longitude_deg == Approx(-(121.0 + 39.2690 / 60.0)).epsilon(1e-12));
  CHECK(*m.speed_mps == Approx(10.3 * 1852.0 / 3600.0));
  CHECK(*m.course_deg == Approx(188.2));
  CHECK(*m.magnetic_variation_deg == Approx(13.8));
  CHECK(m.mode == 'D');
  // 2015-07-23 21:41:06 UTC
  CHECK(*m.utc_ns == 1437687666LL * 1'000'000'000LL);
}

TEST_CASE("High-precision RMC with fractional seconds (MRPT capture)", "[nmea]") {
  const auto r = parse_nmea("$GPRMC,081802.00,A,3649.7478558,N,00224.4542928,W,0.034,212.5,210116,0.0,E,A*2E");
  REQUIRE(r.ok());
  const auto& m = rmc_of(r);
  CHECK(*m.latitude_deg == Approx(36.0 + 49.7478558 / 60.0).epsilon(1e-13));
  CHECK(*m.longitude_deg == Approx(-(2.0 + 24.4542928 / 60.0)).epsilon(1e-13));
  CHECK(*m.utc_ns == 1453364282LL * 1'000'000'000LL);  // 2016-01-21 08:18:02
}

TEST_CASE("u-blox GGA gives quality, satellites, HDOP and ellipsoid height", "[nmea]") {
  const auto r = parse_nmea("$GPGGA,054423.00,3746.79275,N,12224.40754,W,1,05,2.58,73.0,M,-29.7,M,,*58");
  REQUIRE(r.ok());
  const auto& g = gga_of(r);
  CHECK(g.quality == FixQuality::gps);
  CHECK(*g.satellites == 5);
  CHECK(*g.hdop == Approx(2.58));
  CHECK(*g.altitude_msl_m == Approx(73.0));
  CHECK(*g.ellipsoid_height_m() == Approx(43.3));
  CHECK(*g.time_of_day_ns == (5LL * 3600 + 44 * 60 + 23) * 1'000'000'000LL);
}

TEST_CASE("Any talker: GNRMC from a MediaTek receiver with empty magnetic variation", "[nmea]") {
  const auto r = parse_nmea("$GNRMC,105440.000,A,6012.5669,N,02449.6536,E,0.00,0.00,061112,,,D*70");
  REQUIRE(r.ok());
  CHECK(rmc_of(r).valid);
  CHECK(*rmc_of(r).latitude_deg == Approx(60.0 + 12.5669 / 60.0));
  CHECK_FALSE(rmc_of(r).magnetic_variation_deg.has_value());
}

TEST_CASE("Checksum, framing and content errors are told apart", "[nmea]") {
  CHECK(parse_nmea("").error() == DropReason::nmea_empty);
  CHECK(parse_nmea("\r\n\0\0").error() == DropReason::nmea_empty);
  CHECK(parse_nmea("$GPRMC,214106,A,3707.8178,N,12139.2690,W,010.3,188.2,230715,013.8,E,D*06").error() ==
        DropReason::nmea_bad_checksum);
  CHECK(parse_nmea("GPRMC,214106,A*05").error() == DropReason::nmea_malformed);
  CHECK(parse_nmea("$GPRMC,214106,A,3707.8178,N").error() == DropReason::nmea_malformed);  // no checksum
  CHECK(parse_nmea(nmea_sentence("GPGSV,3,1,11,03,03,111,00")).error() == DropReason::nmea_other);
  CHECK(parse_nmea(nmea_sentence("PGRMZ,246,f,3")).error() == DropReason::nmea_other);
  // Well framed, impossible contents.
  CHECK(parse_nmea(nmea_sentence("GPRMC,256106,A,3707.8178,N,12139.2690,W,0,0,230715,,")).error() ==
        DropReason::nmea_malformed);  // hour 25
  CHECK(parse_nmea(nmea_sentence("GPRMC,214106,A,3767.8178,N,12139.2690,W,0,0,230715,,")).error() ==
        DropReason::nmea_malformed);  // 67 minutes
  CHECK(parse_nmea(nmea_sentence("GPRMC,214106,A,3707.8178,X,12139.2690,W,0,0,230715,,")).error() ==
        DropReason::nmea_malformed);  // hemisphere
  CHECK(parse_nmea(nmea_sentence("GPRMC,214106,A,3707.8178,N,12139.2690,W,1e3,0,230715,,")).error() ==
        DropReason::nmea_malformed);  // exponent is no NMEA number
  CHECK(parse_nmea(nmea_sentence("GPRMC,214106,A,3707.8178,N,12139.2690,W,0,0,320715,,")).error() ==
        DropReason::nmea_malformed);  // 32nd day
  CHECK(parse_nmea(nmea_sentence("GPGGA,054423.00,3746.79275,N,12224.40754,W,9,05,2.58,73.0,M,-29.7,M,,")).error() ==
        DropReason::nmea_malformed);  // quality 9
}

TEST_CASE("Warning status and empty fields are parsed but not valid", "[nmea]") {
  const auto v = parse_nmea(nmea_sentence("GPRMC,214106,V,,,,,,,230715,,,N"));
  REQUIRE(v.ok());
  CHECK_FALSE(rmc_of(v).valid);
  CHECK_FALSE(rmc_of(v).latitude_deg.has_value());
  // Status A but mode N (NMEA 2.3): not valid.
  const auto n = parse_nmea(nmea_sentence("GPRMC,214106,A,3707.8178,N,12139.2690,W,0,0,230715,,,N"));
  REQUIRE(n.ok());
  CHECK_FALSE(rmc_of(n).valid);
  // 14 fields (NMEA 4.1 navigation status) are accepted.
  CHECK(parse_nmea(nmea_sentence("GNRMC,214106,A,3707.8178,N,12139.2690,W,0,0,230715,,,A,V")).ok());
  const auto g = parse_nmea(nmea_sentence("GPGGA,,,,,,0,00,99.99,,,,,,"));
  REQUIRE(g.ok());
  CHECK(gga_of(g).quality == FixQuality::invalid);
}

TEST_CASE("nmea_sentence computes the XOR checksum", "[nmea]") {
  CHECK(nmea_sentence("GPRMC,214106,A,3707.8178,N,12139.2690,W,010.3,188.2,230715,013.8,E,D") ==
        "$GPRMC,214106,A,3707.8178,N,12139.2690,W,010.3,188.2,230715,013.8,E,D*05\r\n");
}
