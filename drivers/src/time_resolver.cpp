#include "pceslam/drivers/time_resolver.hpp"

#include <cmath>

namespace pceslam::drivers {

std::int64_t TimeResolver::nearest(std::uint32_t stamp_us, std::int64_t reference_ns) noexcept {
  const std::int64_t stamp_ns = static_cast<std::int64_t>(stamp_us) * 1000;
  // floor((reference - stamp) / hour + 1/2), in integers so that negative times work too.
  const std::int64_t d = reference_ns - stamp_ns + kNsPerHour / 2;
  std::int64_t hours = d / kNsPerHour;
  if (d % kNsPerHour < 0) --hours;
  return hours * kNsPerHour + stamp_ns;
}

std::int64_t TimeResolver::resolve(std::uint32_t stamp_us, std::int64_t host_ns) const noexcept {
  return nearest(stamp_us, reference_ns_.value_or(host_ns));
}

void TimeResolver::accept(std::int64_t t_ns) noexcept {
  if (!reference_ns_ || t_ns > *reference_ns_) reference_ns_ = t_ns;
}

bool TimeResolver::anchor_gps(std::uint32_t stamp_us, std::int64_t utc_ns) noexcept {
  const std::int64_t t = nearest(stamp_us, utc_ns);
  const bool changed = reference_ns_ && nearest(stamp_us, *reference_ns_) != t;
  if (!reference_ns_ || changed) reference_ns_ = t;
  gps_anchored_ = true;
  return changed;
}

}  // namespace pceslam::drivers
