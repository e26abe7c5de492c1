#pragma once
/// Absolute time from the sensor's microseconds-past-the-hour counter.
#include <cstdint>
#include <optional>

namespace pceslam::drivers {

inline constexpr std::int64_t kNsPerHour = 3'600'000'000'000LL;

/// Chooses the hour for each stamp: the one that puts it within +-30 min of a reference
/// (velodyne_decoder's rule). The reference is the previous resolved stamp, so time stays
/// monotonic across the hour rollover; it starts from the GPS UTC time once a valid fix
/// has been seen, otherwise from the host clock (the receive time, or the capture time on replay).
class TimeResolver {
 public:
  /// Absolute ns since the epoch of `stamp_us`; `host_ns` stands in for the reference when none
  /// exists. Does not move the reference: call accept() once the stamp is taken as good.
  [[nodiscard]] std::int64_t resolve(std::uint32_t stamp_us, std::int64_t host_ns) const noexcept;
  /// Moves the reference forward to `t_ns` (it never moves back).
  void accept(std::int64_t t_ns) noexcept;
  /// Anchors the hour on GPS time: `stamp_us` of a position packet whose sentence gave `utc_ns`.
  /// Returns true when the hour changed (the host clock was off by an hour or more).
  bool anchor_gps(std::uint32_t stamp_us, std::int64_t utc_ns) noexcept;
  [[nodiscard]] bool gps_anchored() const noexcept { return gps_anchored_; }
  /// Resets to the host clock (after a time jump was accepted).
  void reset() noexcept { reference_ns_.reset(); }

  /// The hour-aligned time of `stamp_us` nearest to `reference_ns`.
  [[nodiscard]] static std::int64_t nearest(std::uint32_t stamp_us, std::int64_t reference_ns) noexcept;

 private:
  std::optional<std::int64_t> reference_ns_;
  bool gps_anchored_ = false;
};

}  // namespace pceslam::drivers
