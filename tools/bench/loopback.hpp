#pragma once
// A capture sent to a pceslamd child on loopback, as pceslam-replay sends it (at the recorded
// rate, times a factor), with the time each data packet left; and from those times the end-to-end
// latency of a pose: its sweep's last packet sent -> the pose received.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <mutex>
#include <optional>
#include <stop_token>
#include <string>
#include <vector>

#include "pceslam/drivers/packet_source.hpp"
#include "pceslam/drivers/udp_source.hpp"

namespace pceslam::bench {

using drivers::free_udp_port;  // (udp_source.hpp)
using drivers::realtime_ns;    ///< the clock a pose's arrival and a packet's departure are read on

/// pceslamd and its --sets to receive on 127.0.0.1 at the two ports and to publish on lo in
/// DDS domain `domain`; the caller appends its own.
std::vector<std::string> loopback_daemon_args(std::uint16_t data_port, std::uint16_t position_port,
                                              std::uint32_t domain);

/// When each data packet left, by its stamp (microseconds past the hour of its first firing), in
/// the order sent. Safe to add to on one thread while another asks.
///
/// A pose's stamp is its sweep's end, the first firing of the next sweep; the sweep's last
/// packet is the last one sent before the first one stamped at or after that. Stamps are taken
/// as they are within the hour: a capture that crosses the full hour is matched wrongly after it.
class SendLog {
 public:
  /// Notes that d left at sent_ns (ns since the epoch); position packets and packets without a
  /// stamp (not 1206 bytes) are not noted.
  void add(const drivers::Datagram& d, std::int64_t sent_ns);
  /// When the last packet of the sweep that ends at pose_stamp_ns (ns since the epoch) left;
  /// nullopt when no packet sent so far is before it.
  [[nodiscard]] std::optional<std::int64_t> sweep_sent_ns(std::int64_t pose_stamp_ns) const;

 private:
  mutable std::mutex mutex_;
  // The running maximum of the stamps (a binary search in it finds the first packet stamped at or
  // after a time, as a scan from the start would), and the send times.
  std::vector<std::uint32_t> max_stamp_us_;
  std::vector<std::int64_t> sent_ns_;
};

/// Sends the capture to 127.0.0.1 (data packets to data_port, position packets to
/// position_port) at `rate` times the recorded rate, noting each data packet in `log`, until the
/// capture ends or stop is requested. Returns the datagrams sent. Throws std::runtime_error when
/// the capture cannot be opened.
std::size_t send_capture(const std::filesystem::path& capture, double rate, std::uint16_t data_port,
                         std::uint16_t position_port, SendLog& log, const std::stop_token& stop = {});

}  // namespace pceslam::bench
