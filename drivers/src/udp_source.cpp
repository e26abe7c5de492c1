#include "pceslam/drivers/udp_source.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <stdexcept>

namespace pceslam::drivers {

std::int64_t realtime_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000LL + ts.tv_nsec;
}

std::uint16_t free_udp_port() {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  ::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof(a));
  socklen_t len = sizeof(a);
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

namespace {

[[noreturn]] void fail(const std::string& what, const std::string& address, std::uint16_t port) {
  throw std::runtime_error(what + " " + address + ":" + std::to_string(port) + ": " + std::strerror(errno));
}

}  // namespace

UdpSource::UdpSource(const UdpConfig& config) : config_(config) {
  if (config_.batch == 0) config_.batch = 1;
  wake_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (wake_fd_ < 0) throw std::runtime_error(std::string("eventfd: ") + std::strerror(errno));
  try {
    data_fd_ = open_socket(config_.ports.data_port, bound_.data_port);
    position_fd_ = open_socket(config_.ports.position_port, bound_.position_port);
  } catch (...) {
    if (data_fd_ >= 0) close(data_fd_);
    close(wake_fd_);
    throw;
  }
  msgs_.resize(config_.batch);
  iovs_.resize(config_.batch);
  controls_.resize(config_.batch);
}

UdpSource::~UdpSource() {
  for (int fd : {data_fd_, position_fd_, wake_fd_}) {
    if (fd >= 0) close(fd);
  }
}

int UdpSource::open_socket(std::uint16_t port, std::uint16_t& bound_port) {
  const int fd = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) fail("socket for", config_.bind_address, port);
  const int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  // Kernel receive timestamps: the time the datagram reached the host, not when we read it.
  setsockopt(fd, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one);
  // SO_RCVBUFFORCE passes net.core.rmem_max when we have CAP_NET_ADMIN; otherwise the capped one.
  const int want = config_.receive_buffer_bytes;
  if (setsockopt(fd, SOL_SOCKET, SO_RCVBUFFORCE, &want, sizeof want) != 0) {
    setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &want, sizeof want);
  }
  int got = 0;
  socklen_t len = sizeof got;
  getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &got, &len);
  granted_rcvbuf_ = got;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  if (inet_pton(AF_INET, config_.bind_address.c_str(), &addr.sin_addr) != 1) {
    close(fd);
    errno = EINVAL;
    fail("bad bind address", config_.bind_address, port);
  }
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  if (bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    const int e = errno;
    close(fd);
    errno = e;
    fail("cannot bind", config_.bind_address, port);
  }
  sockaddr_in actual{};
  socklen_t alen = sizeof actual;
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  getsockname(fd, reinterpret_cast<sockaddr*>(&actual), &alen);
  bound_port = ntohs(actual.sin_port);
  return fd;
}

void UdpSource::stop() {
  stopped_ = true;
  const std::uint64_t one = 1;
  [[maybe_unused]] const auto r = write(wake_fd_, &one, sizeof one);
}

std::size_t UdpSource::drain(int fd, Stream stream, std::uint16_t port, std::span<Datagram> out) {
  const std::size_t want = std::min(out.size(), msgs_.size());
  for (std::size_t i = 0; i < want; ++i) {
    iovs_[i].iov_base = out[i].bytes.data();
    iovs_[i].iov_len = out[i].bytes.size();
    msghdr& h = msgs_[i].msg_hdr;
    h = msghdr{};
    h.msg_iov = &iovs_[i];
    h.msg_iovlen = 1;
    h.msg_control = controls_[i].data();
    h.msg_controllen = controls_[i].size();
    msgs_[i].msg_len = 0;
  }
  // MSG_TRUNC: msg_len reports the real length of an oversized datagram.
  const int got = recvmmsg(fd, msgs_.data(), static_cast<unsigned>(want), MSG_DONTWAIT | MSG_TRUNC, nullptr);
  if (got <= 0) return 0;
  const std::int64_t now = realtime_ns();
  std::size_t kept = 0;
  for (std::size_t i = 0; i < static_cast<std::size_t>(got); ++i) {
    const std::uint32_t len = msgs_[i].msg_len;
    if (len > kMaxDatagram || (msgs_[i].msg_hdr.msg_flags & MSG_TRUNC) != 0) {
      stats_.drops.add(DropReason::bad_size);
      continue;
    }
    std::int64_t t = now;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msgs_[i].msg_hdr); c != nullptr; c = CMSG_NXTHDR(&msgs_[i].msg_hdr, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPNS) {
        timespec ts{};
        std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
        t = static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000LL + ts.tv_nsec;
      }
    }
    Datagram& d = out[kept];
    if (kept != i) d.bytes = out[i].bytes;  // close the hole left by a dropped one
    d.size = len;
    d.wire_size = len;
    d.dst_port = port;
    d.stream = stream;
    d.receive_ns = t;
    ++kept;
  }
  stats_.datagrams += kept;
  return kept;
}

std::size_t UdpSource::read(std::span<Datagram> out) {
  if (stopped_ || out.empty()) return 0;
  std::array<pollfd, 3> fds{{{data_fd_, POLLIN, 0}, {position_fd_, POLLIN, 0}, {wake_fd_, POLLIN, 0}}};
  const int ready = poll(fds.data(), fds.size(), 100);
  if (ready <= 0 || stopped_) return 0;
  std::size_t n = 0;
  if ((fds[1].revents & POLLIN) != 0) n += drain(position_fd_, Stream::position, bound_.position_port, out);
  if ((fds[0].revents & POLLIN) != 0) n += drain(data_fd_, Stream::data, bound_.data_port, out.subspan(n));
  return n;
}

}  // namespace pceslam::drivers
