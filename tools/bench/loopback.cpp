#include "loopback.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>

#include "pceslam/drivers/pcap_source.hpp"
#include "process.hpp"

namespace pceslam::bench {

namespace drv = pceslam::drivers;

namespace {

/// Microseconds past the hour of a data packet's first firing (bytes 1200-1203, little endian).
std::optional<std::uint32_t> packet_stamp_us(const drv::Datagram& d) {
  if (d.size != 1206) return std::nullopt;
  const auto* b = d.bytes.data() + 1200;
  return static_cast<std::uint32_t>(b[0]) | static_cast<std::uint32_t>(b[1]) << 8U |
         static_cast<std::uint32_t>(b[2]) << 16U | static_cast<std::uint32_t>(b[3]) << 24U;
}

}  // namespace

std::vector<std::string> loopback_daemon_args(std::uint16_t data_port, std::uint16_t position_port,
                                              std::uint32_t domain) {
  return {find_program("pceslamd", "daemon").string(),
          "--set",
          "source.type=udp",
          "--set",
          "source.udp.bind=127.0.0.1",
          "--set",
          "source.udp.data_port=" + std::to_string(data_port),
          "--set",
          "source.udp.position_port=" + std::to_string(position_port),
          "--set",
          "dds.interface=lo",
          "--set",
          "dds.domain_id=" + std::to_string(domain)};
}

void SendLog::add(const drv::Datagram& d, std::int64_t sent_ns) {
  if (d.stream != drv::Stream::data) return;
  const auto us = packet_stamp_us(d);
  if (!us) return;
  const std::scoped_lock lock(mutex_);
  max_stamp_us_.push_back(max_stamp_us_.empty() ? *us : std::max(*us, max_stamp_us_.back()));
  sent_ns_.push_back(sent_ns);
}

std::optional<std::int64_t> SendLog::sweep_sent_ns(std::int64_t pose_stamp_ns) const {
  const auto end_us = static_cast<std::uint32_t>((pose_stamp_ns / 1000) % 3'600'000'000LL);
  const std::scoped_lock lock(mutex_);
  const auto first_after = std::lower_bound(max_stamp_us_.begin(), max_stamp_us_.end(), end_us);
  if (first_after == max_stamp_us_.begin()) return std::nullopt;
  return sent_ns_[static_cast<std::size_t>(first_after - max_stamp_us_.begin()) - 1];
}

std::size_t send_capture(const std::filesystem::path& capture, double rate, std::uint16_t data_port,
                         std::uint16_t position_port, SendLog& log, const std::stop_token& stop) {
  drv::PcapConfig pc;
  pc.path = capture.string();
  pc.rate = rate;
  drv::PcapSource src(pc);
  const std::stop_callback interrupt(stop, [&src] { src.stop(); });  // it may be pacing a long pause
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::vector<drv::Datagram> batch(32);
  std::size_t sent = 0;
  while (!src.at_end() && !stop.stop_requested()) {
    const std::size_t n = src.read(batch);
    for (std::size_t i = 0; i < n; ++i) {
      const auto& d = batch[i];
      if (d.stream == drv::Stream::other) continue;
      to.sin_port = htons(d.stream == drv::Stream::data ? data_port : position_port);
      // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
      ::sendto(fd, d.bytes.data(), d.size, 0, reinterpret_cast<const sockaddr*>(&to), sizeof(to));
      log.add(d, realtime_ns());
      ++sent;
    }
  }
  ::close(fd);
  return sent;
}

}  // namespace pceslam::bench
