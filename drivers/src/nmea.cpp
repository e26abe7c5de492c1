#include "pceslam/drivers/nmea.hpp"

#include <array>
#include <charconv>
#include <cmath>

namespace pceslam::drivers {
namespace {

constexpr std::size_t kMaxFields = 24;
constexpr double kKnotToMps = 1852.0 / 3600.0;
constexpr std::int64_t kNsPerSecond = 1'000'000'000;

int hex_value(char c) noexcept {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

bool is_digit(char c) noexcept { return c >= '0' && c <= '9'; }

/// A field that must be all digits (optionally one '.'), parsed as double.
std::optional<double> parse_number(std::string_view f) noexcept {
  if (f.empty()) return std::nullopt;
  std::size_t i = (f[0] == '-' || f[0] == '+') ? 1 : 0;
  if (i == f.size()) return std::nullopt;
  bool dot = false;
  for (; i < f.size(); ++i) {
    if (f[i] == '.') {
      if (dot) return std::nullopt;
      dot = true;
    } else if (!is_digit(f[i])) {
      return std::nullopt;
    }
  }
  const char* first = f.data() + (f[0] == '+' ? 1 : 0);
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(first, f.data() + f.size(), v);
  if (ec != std::errc{} || ptr != f.data() + f.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

int two_digits(std::string_view f, std::size_t at) noexcept { return (f[at] - '0') * 10 + (f[at + 1] - '0'); }

/// hhmmss[.s...] to ns since midnight.
std::optional<std::int64_t> parse_time(std::string_view f) noexcept {
  if (f.size() < 6) return std::nullopt;
  for (std::size_t i = 0; i < 6; ++i) if (!is_digit(f[i])) return std::nullopt;
  const int hh = two_digits(f, 0), mm = two_digits(f, 2), ss = two_digits(f, 4);
  if (hh > 23 || mm > 59 || ss > 60) return std::nullopt;  // 60: a leap second
  std::int64_t frac_ns = 0;
  if (f.size() > 6) {
    if (f[6] != '.' || f.size() == 7 || f.size() > 16) return std::nullopt;
    std::int64_t scale = kNsPerSecond;
    for (std::size_t i = 7; i < f.size(); ++i) {
      if (!is_digit(f[i])) return std::nullopt;
      scale /= 10;
      frac_ns += (f[i] - '0') * scale;
    }
  }
  return ((hh * 60LL + mm) * 60LL + ss) * kNsPerSecond + frac_ns;
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's days_from_civil).
std::int64_t days_from_civil(int y, int m, int d) noexcept {
  y -= m <= 2 ? 1 : 0;
  const int era = (y >= 0 ? y : y - 399) / 400;
  const int yoe = y - era * 400;
  const int doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const int doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return static_cast<std::int64_t>(era) * 146097 + doe - 719468;
}

/// ddmmyy to days since the epoch; two-digit years 80-99 are 19xx (GPS began in 1980).
std::optional<std::int64_t> parse_date(std::string_view f) noexcept {
  if (f.size() != 6) return std::nullopt;
  for (char c : f) if (!is_digit(c)) return std::nullopt;
  const int dd = two_digits(f, 0), mo = two_digits(f, 2), yy = two_digits(f, 4);
  if (dd < 1 || dd > 31 || mo < 1 || mo > 12) return std::nullopt;
  return days_from_civil(yy >= 80 ? 1900 + yy : 2000 + yy, mo, dd);
}

/// ddmm.mmm / dddmm.mmm with hemisphere to signed degrees. Both empty: no value;
/// one of the two empty or out of range: malformed.
bool parse_coordinate(std::string_view value, std::string_view hemi, char positive, char negative, double limit,
                      std::optional<double>& out) noexcept {
  if (value.empty() && hemi.empty()) return true;
  const auto v = parse_number(value);
  if (!v || *v < 0.0 || hemi.size() != 1 || (hemi[0] != positive && hemi[0] != negative)) return false;
  const double degrees = std::floor(*v / 100.0);
  const double minutes = *v - degrees * 100.0;
  if (minutes >= 60.0) return false;
  double deg = degrees + minutes / 60.0;
  if (deg > limit) return false;
  out = hemi[0] == negative ? -deg : deg;
  return true;
}

/// An optional number: empty is fine (nullopt), garbage is malformed.
bool optional_number(std::string_view f, std::optional<double>& out) noexcept {
  if (f.empty()) return true;
  out = parse_number(f);
  return out.has_value();
}

Result<NmeaSentence> parse_rmc(const std::array<std::string_view, kMaxFields>& f, std::size_t n) noexcept {
  // $xxRMC,time,status,lat,N,lon,E,knots,course,ddmmyy,magvar,E[,mode[,navstatus]]
  if (n < 12 || n > 14) return DropReason::nmea_malformed;
  RmcSentence r;
  if (!f[1].empty()) {
    r.time_of_day_ns = parse_time(f[1]);
    if (!r.time_of_day_ns) return DropReason::nmea_malformed;
  }
  if (f[2] != "A" && f[2] != "V") return DropReason::nmea_malformed;
  r.valid = f[2] == "A";
  if (!parse_coordinate(f[3], f[4], 'N', 'S', 90.0, r.latitude_deg)) return DropReason::nmea_malformed;
  if (!parse_coordinate(f[5], f[6], 'E', 'W', 180.0, r.longitude_deg)) return DropReason::nmea_malformed;
  std::optional<double> knots;
  if (!optional_number(f[7], knots) || !optional_number(f[8], r.course_deg)) return DropReason::nmea_malformed;
  if (knots) {
    if (*knots < 0.0) return DropReason::nmea_malformed;
    r.speed_mps = *knots * kKnotToMps;
  }
  if (r.course_deg && (*r.course_deg < 0.0 || *r.course_deg > 360.0)) return DropReason::nmea_malformed;
  if (!f[9].empty()) {
    const auto days = parse_date(f[9]);
    if (!days) return DropReason::nmea_malformed;
    if (r.time_of_day_ns) r.utc_ns = *days * 86400LL * kNsPerSecond + *r.time_of_day_ns;
  }
  if (!optional_number(f[10], r.magnetic_variation_deg)) return DropReason::nmea_malformed;
  if (r.magnetic_variation_deg) {
    if (f[11] == "W") {
      r.magnetic_variation_deg = -*r.magnetic_variation_deg;
    } else if (f[11] != "E") {
      return DropReason::nmea_malformed;
    }
  }
  if (n >= 13 && !f[12].empty()) {
    if (f[12].size() != 1) return DropReason::nmea_malformed;
    r.mode = f[12][0];
    // Mode N (not valid) overrides status A (NMEA 2.3).
    if (r.mode == 'N') r.valid = false;
  }
  if (r.valid && (!r.latitude_deg || !r.longitude_deg)) r.valid = false;
  return NmeaSentence{r};
}

Result<NmeaSentence> parse_gga(const std::array<std::string_view, kMaxFields>& f, std::size_t n) noexcept {
  // $xxGGA,time,lat,N,lon,E,quality,sats,hdop,alt,M,sep,M,age,station
  if (n != 15) return DropReason::nmea_malformed;
  GgaSentence g;
  if (!f[1].empty()) {
    g.time_of_day_ns = parse_time(f[1]);
    if (!g.time_of_day_ns) return DropReason::nmea_malformed;
  }
  if (!parse_coordinate(f[2], f[3], 'N', 'S', 90.0, g.latitude_deg)) return DropReason::nmea_malformed;
  if (!parse_coordinate(f[4], f[5], 'E', 'W', 180.0, g.longitude_deg)) return DropReason::nmea_malformed;
  if (!f[6].empty()) {
    if (f[6].size() != 1 || f[6][0] < '0' || f[6][0] > '8') return DropReason::nmea_malformed;
    g.quality = static_cast<FixQuality>(f[6][0] - '0');
  }
  std::optional<double> sats;
  if (!optional_number(f[7], sats) || !optional_number(f[8], g.hdop) || !optional_number(f[9], g.altitude_msl_m) ||
      !optional_number(f[11], g.geoid_separation_m)) {
    return DropReason::nmea_malformed;
  }
  if (sats) {
    if (*sats < 0.0 || *sats > 99.0 || *sats != std::floor(*sats)) return DropReason::nmea_malformed;
    g.satellites = static_cast<int>(*sats);
  }
  if (g.hdop && *g.hdop < 0.0) return DropReason::nmea_malformed;
  if (g.quality != FixQuality::invalid && (!g.latitude_deg || !g.longitude_deg)) return DropReason::nmea_malformed;
  return NmeaSentence{g};
}

}  // namespace

Result<NmeaSentence> parse_nmea(std::string_view s) noexcept {
  // Trailing CR, LF, NUL and spaces are padding; anything else after *HH is not.
  while (!s.empty() && (s.back() == '\r' || s.back() == '\n' || s.back() == '\0' || s.back() == ' ')) s.remove_suffix(1);
  while (!s.empty() && s.front() == ' ') s.remove_prefix(1);
  if (s.empty()) return DropReason::nmea_empty;
  if (s.front() != '$' || s.size() > 200) return DropReason::nmea_malformed;
  const std::size_t star = s.rfind('*');
  if (star == std::string_view::npos || star + 3 != s.size()) return DropReason::nmea_malformed;
  const int hi = hex_value(s[star + 1]), lo = hex_value(s[star + 2]);
  if (hi < 0 || lo < 0) return DropReason::nmea_malformed;
  std::uint8_t sum = 0;
  for (std::size_t i = 1; i < star; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c > 0x7E || c == '$' || c == '*') return DropReason::nmea_malformed;
    sum = static_cast<std::uint8_t>(sum ^ c);
  }
  if (sum != hi * 16 + lo) return DropReason::nmea_bad_checksum;

  const std::string_view body = s.substr(1, star - 1);
  std::array<std::string_view, kMaxFields> fields{};
  std::size_t n = 0;
  std::size_t begin = 0;
  for (std::size_t i = 0; i <= body.size(); ++i) {
    if (i == body.size() || body[i] == ',') {
      if (n == kMaxFields) return DropReason::nmea_malformed;
      fields[n++] = body.substr(begin, i - begin);
      begin = i + 1;
    }
  }
  const std::string_view address = fields[0];
  if (address.size() != 5) {
    // Proprietary ($P...) and query sentences have other address lengths: well formed, not ours.
    return address.empty() ? DropReason::nmea_malformed : DropReason::nmea_other;
  }
  const std::string_view type = address.substr(2);
  if (type == "RMC") return parse_rmc(fields, n);
  if (type == "GGA") return parse_gga(fields, n);
  return DropReason::nmea_other;
}

}  // namespace pceslam::drivers
