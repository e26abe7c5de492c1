#pragma once
/// Live UDP input: the VLP-16's data and position ports, batched recvmmsg, kernel timestamps.
#include <atomic>
#include <string>
#include <vector>

#include "pceslam/drivers/packet_source.hpp"

struct mmsghdr;
struct iovec;

namespace pceslam::drivers {

struct UdpConfig {
  std::string bind_address = "0.0.0.0";  ///< IPv4 address to bind; 0.0.0.0 also receives the sensor's broadcast
  PortConfig ports;                      ///< a port of 0 binds an ephemeral one (tests)
  int receive_buffer_bytes = 16 << 20;   ///< SO_RCVBUF(FORCE); 16 MiB holds 10 s of VLP-16 data
  std::size_t batch = 64;                ///< datagrams per recvmmsg call
};

/// Now, ns since the Unix epoch (CLOCK_REALTIME): the clock a datagram's kernel timestamp is on,
/// and the one the programs stamp a pose's arrival and a packet's departure with.
[[nodiscard]] std::int64_t realtime_ns() noexcept;
/// A UDP port on 127.0.0.1 that was free a moment ago (bound to 0, read back, closed): for the
/// tests and benchmarks that start a pceslamd on loopback.
[[nodiscard]] std::uint16_t free_udp_port();

/// Receives from any source address. Throws std::runtime_error naming the address, port and
/// errno text when a socket cannot be opened or bound.
class UdpSource final : public PacketSource {
 public:
  explicit UdpSource(const UdpConfig& config);
  ~UdpSource() override;

  std::size_t read(std::span<Datagram> out) override;
  [[nodiscard]] bool at_end() const override { return stopped_; }
  void stop() override;
  [[nodiscard]] SourceStats stats() const override { return stats_; }

  [[nodiscard]] std::uint16_t data_port() const noexcept { return bound_.data_port; }
  [[nodiscard]] std::uint16_t position_port() const noexcept { return bound_.position_port; }
  /// The receive buffer the kernel granted (it may cap the request).
  [[nodiscard]] int receive_buffer_bytes() const noexcept { return granted_rcvbuf_; }

 private:
  int open_socket(std::uint16_t port, std::uint16_t& bound_port);
  std::size_t drain(int fd, Stream stream, std::uint16_t port, std::span<Datagram> out);

  UdpConfig config_;
  PortConfig bound_;
  int data_fd_ = -1, position_fd_ = -1, wake_fd_ = -1;
  int granted_rcvbuf_ = 0;
  std::atomic<bool> stopped_{false};
  SourceStats stats_;
  std::vector<mmsghdr> msgs_;
  std::vector<iovec> iovs_;
  std::vector<std::array<char, 64>> controls_;
};

}  // namespace pceslam::drivers
