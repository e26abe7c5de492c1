#pragma once
/// Why a datagram, a point or a sentence was dropped, and how often.
#include <array>
#include <cstdint>
#include <string_view>

namespace pceslam::drivers {

/// Every reason the driver drops something. Values index DropCounters.
enum class DropReason : std::uint8_t {
  // datagrams
  bad_size,          ///< data packet not 1206 bytes or position packet not 512 bytes
  bad_flag,          ///< a block flag is not 0xFFEE
  bad_azimuth,       ///< a block azimuth above 35999 (0.01 degree)
  bad_timestamp,     ///< microseconds past the hour above 3600 s
  unknown_port,      ///< a datagram on neither the data nor the position port
  not_udp,           ///< a capture record that is not IPv4/IPv6 UDP (ARP, TCP, fragments, ...)
  truncated_record,  ///< a capture record shorter than its own headers say
  duplicate,         ///< a data packet whose stamp was already seen
  late,              ///< a data packet older than what has already left the reorder window
  model_unresolved,  ///< no model from config, product byte or packet timing
  queue_full,        ///< an SPSC queue was full under the drop policy
  // points
  zero_range,        ///< distance 0: no return
  below_min_range,   ///< closer than the configured minimum
  above_max_range,   ///< farther than the configured maximum
  // sweeps
  partial_sweep,     ///< the first sweep (and a trailing one at end of input) did not cover 360 degrees
  // NMEA
  nmea_empty,        ///< position packet without a sentence
  nmea_bad_checksum, ///< the *HH checksum does not match
  nmea_malformed,    ///< framing or a field that does not parse
  nmea_other,        ///< a well-formed sentence other than RMC or GGA (skipped)
  count_
};

inline constexpr std::size_t kDropReasonCount = static_cast<std::size_t>(DropReason::count_);

[[nodiscard]] std::string_view to_string(DropReason r) noexcept;

/// Plain counters, owned by one thread; copy them out to report.
struct DropCounters {
  std::array<std::uint64_t, kDropReasonCount> by_reason{};
  void add(DropReason r, std::uint64_t n = 1) noexcept { by_reason[static_cast<std::size_t>(r)] += n; }
  [[nodiscard]] std::uint64_t operator[](DropReason r) const noexcept {
    return by_reason[static_cast<std::size_t>(r)];
  }
  DropCounters& operator+=(const DropCounters& o) noexcept {
    for (std::size_t i = 0; i < kDropReasonCount; ++i) by_reason[i] += o.by_reason[i];
    return *this;
  }
};

}  // namespace pceslam::drivers
