#include "pceslam/drivers/tum.hpp"

#include <cinttypes>
#include <cstdio>

namespace pceslam::drivers {

std::string format_seconds(std::int64_t stamp_ns) {
  constexpr std::uint64_t ns_per_s = 1'000'000'000;
  const std::uint64_t magnitude = stamp_ns < 0 ? 0 - static_cast<std::uint64_t>(stamp_ns) : static_cast<std::uint64_t>(stamp_ns);
  char b[32];
  std::snprintf(b, sizeof b, "%s%" PRIu64 ".%09" PRIu64, stamp_ns < 0 ? "-" : "", magnitude / ns_per_s, magnitude % ns_per_s);
  return b;
}

std::string tum_line(std::int64_t stamp_ns, const std::array<double, 3>& position, const std::array<double, 4>& orientation) {
  char b[256];
  std::snprintf(b, sizeof b, " %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n", position[0], position[1], position[2], orientation[0], orientation[1],
                orientation[2], orientation[3]);
  return format_seconds(stamp_ns) + b;
}

}  // namespace pceslam::drivers
