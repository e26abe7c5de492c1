#include "pceslam/drivers/pcap_source.hpp"

#include <pcap/pcap.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <thread>

namespace pceslam::drivers {
namespace {

constexpr std::uint16_t kEtherIpv4 = 0x0800;
constexpr std::uint16_t kEtherIpv6 = 0x86DD;
constexpr std::uint8_t kProtoUdp = 17;
constexpr std::size_t kUdpHeader = 8;

bool is_vlan(std::uint16_t type) noexcept { return type == 0x8100 || type == 0x88A8 || type == 0x9100; }

/// The UDP datagram inside an IPv4 or IPv6 packet.
bool parse_ip(Bytes ip, bool frame_truncated, const PortConfig& ports, Datagram& out, DropReason& reason) noexcept {
  if (ip.empty()) {
    reason = DropReason::truncated_record;
    return false;
  }
  const unsigned version = ip[0] >> 4U;
  Bytes udp;
  if (version == 4) {
    const std::size_t ihl = static_cast<std::size_t>(ip[0] & 0x0FU) * 4;
    if (ihl < 20 || ip.size() < ihl) {
      reason = ip.size() < 20 ? DropReason::truncated_record : DropReason::not_udp;
      return false;
    }
    const std::uint16_t frag = read_u16_be(ip, 6);
    if (ip[9] != kProtoUdp || (frag & 0x3FFFU) != 0) {  // not UDP, or a fragment (MF or offset)
      reason = DropReason::not_udp;
      return false;
    }
    const std::size_t total = read_u16_be(ip, 2);
    if (total < ihl) {
      reason = DropReason::not_udp;
      return false;
    }
    udp = ip.subspan(ihl, std::min(total, ip.size()) - ihl);
    if (total > ip.size()) frame_truncated = true;
  } else if (version == 6) {
    if (ip.size() < 40) {
      reason = DropReason::truncated_record;
      return false;
    }
    std::uint8_t next = ip[6];
    std::size_t offset = 40;
    // Skip hop-by-hop, routing and destination-options headers; a fragment header is not ours.
    while (next == 0 || next == 43 || next == 60) {
      if (ip.size() < offset + 2) {
        reason = DropReason::truncated_record;
        return false;
      }
      next = ip[offset];
      offset += (static_cast<std::size_t>(ip[offset + 1]) + 1) * 8;
    }
    if (next != kProtoUdp || ip.size() < offset) {
      reason = DropReason::not_udp;
      return false;
    }
    const std::size_t payload_len = read_u16_be(ip, 4);
    const std::size_t end = std::min(ip.size(), 40 + payload_len);
    if (end < offset) {
      reason = DropReason::not_udp;
      return false;
    }
    if (40 + payload_len > ip.size()) frame_truncated = true;
    udp = ip.subspan(offset, end - offset);
  } else {
    reason = DropReason::not_udp;
    return false;
  }
  if (udp.size() < kUdpHeader) {
    reason = DropReason::truncated_record;
    return false;
  }
  const std::uint16_t dst_port = read_u16_be(udp, 2);
  const std::size_t udp_len = read_u16_be(udp, 4);
  if (udp_len < kUdpHeader) {
    reason = DropReason::not_udp;
    return false;
  }
  const std::size_t want = udp_len - kUdpHeader;
  const std::size_t have = udp.size() - kUdpHeader;
  if (have < want && frame_truncated) {
    reason = DropReason::truncated_record;  // snaplen or a cut-off last record
    return false;
  }
  const std::size_t n = std::min(want, have);
  out.wire_size = static_cast<std::uint32_t>(want);
  out.size = static_cast<std::uint32_t>(std::min(n, kMaxDatagram));
  std::copy_n(udp.begin() + kUdpHeader, out.size, out.bytes.begin());
  out.dst_port = dst_port;
  out.stream = ports.classify(dst_port);
  return true;
}

}  // namespace

bool PcapSource::parse_frame(int dlt, Bytes f, std::uint32_t wire_length, const PortConfig& ports, Datagram& out,
                             DropReason& reason) noexcept {
  const bool truncated = wire_length > f.size();
  std::size_t offset = 0;
  std::uint16_t ether_type = 0;
  switch (dlt) {
    case DLT_EN10MB: {
      if (f.size() < 14) {
        reason = DropReason::truncated_record;
        return false;
      }
      ether_type = read_u16_be(f, 12);
      offset = 14;
      for (int tags = 0; is_vlan(ether_type) && tags < 4; ++tags) {
        if (f.size() < offset + 4) {
          reason = DropReason::truncated_record;
          return false;
        }
        ether_type = read_u16_be(f, offset + 2);
        offset += 4;
      }
      break;
    }
    case DLT_LINUX_SLL:
      if (f.size() < 16) {
        reason = DropReason::truncated_record;
        return false;
      }
      ether_type = read_u16_be(f, 14);
      offset = 16;
      break;
#ifdef DLT_LINUX_SLL2
    case DLT_LINUX_SLL2:
      if (f.size() < 20) {
        reason = DropReason::truncated_record;
        return false;
      }
      ether_type = read_u16_be(f, 0);
      offset = 20;
      break;
#endif
    case DLT_NULL:
    case DLT_LOOP: {
      if (f.size() < 4) {
        reason = DropReason::truncated_record;
        return false;
      }
      // The family is host order (NULL) or network order (LOOP); 2 is AF_INET everywhere,
      // 24, 28 and 30 are AF_INET6 on the BSDs and macOS.
      const std::uint32_t fam_le = read_u32_le(f, 0);
      const std::uint32_t fam = fam_le > 0xFFFF ? __builtin_bswap32(fam_le) : fam_le;
      ether_type = fam == 2 ? kEtherIpv4 : (fam == 24 || fam == 28 || fam == 30) ? kEtherIpv6 : 0;
      offset = 4;
      break;
    }
    case DLT_RAW:
#ifdef DLT_IPV4
    case DLT_IPV4:
    case DLT_IPV6:
#endif
      offset = 0;
      ether_type = f.empty() ? 0 : ((f[0] >> 4U) == 6 ? kEtherIpv6 : kEtherIpv4);
      break;
    default:
      reason = DropReason::not_udp;
      return false;
  }
  if (ether_type != kEtherIpv4 && ether_type != kEtherIpv6) {
    reason = DropReason::not_udp;
    return false;
  }
  return parse_ip(f.subspan(offset), truncated, ports, out, reason);
}

PcapSource::PcapSource(const PcapConfig& config) : config_(config) { open(); }

PcapSource::~PcapSource() {
  if (handle_ != nullptr) pcap_close(handle_);
}

void PcapSource::open() {
  if (handle_ != nullptr) pcap_close(handle_);
  std::array<char, PCAP_ERRBUF_SIZE> err{};
  handle_ = pcap_open_offline_with_tstamp_precision(config_.path.c_str(), PCAP_TSTAMP_PRECISION_NANO, err.data());
  if (handle_ == nullptr) throw std::runtime_error("cannot open capture '" + config_.path + "': " + err.data());
  dlt_ = pcap_datalink(handle_);
  at_end_ = false;
  std::error_code ec;
  const auto size = std::filesystem::file_size(config_.path, ec);
  file_bytes_ = ec ? 0.0 : static_cast<double>(size);
}

double PcapSource::progress() const {
  if (at_end_) return 1.0;
  if (handle_ == nullptr || file_bytes_ <= 0.0) return -1.0;
  std::FILE* f = pcap_file(handle_);
  if (f == nullptr) return -1.0;
  const auto at = ftello(f);
  return at < 0 ? -1.0 : std::min(1.0, static_cast<double>(at) / file_bytes_);
}

void PcapSource::pace(std::int64_t capture_ns) {
  if (config_.rate <= 0.0) return;
  if (first_capture_ns_ < 0) {
    first_capture_ns_ = capture_ns;
    wall_start_ = std::chrono::steady_clock::now();
    return;
  }
  const double offset_ns = static_cast<double>(capture_ns - first_capture_ns_) / config_.rate;
  if (offset_ns <= 0) return;
  const auto target = wall_start_ + std::chrono::nanoseconds(static_cast<std::int64_t>(offset_ns));
  // Sleep in slices so that stop() is honoured within 100 ms even across a long pause.
  while (!stopped_ && std::chrono::steady_clock::now() < target) {
    std::this_thread::sleep_until(std::min(target, std::chrono::steady_clock::now() + std::chrono::milliseconds(100)));
  }
}

bool PcapSource::due(std::int64_t capture_ns) const {
  if (config_.rate <= 0.0 || first_capture_ns_ < 0) return true;
  const double offset_ns = static_cast<double>(capture_ns - first_capture_ns_) / config_.rate;
  return std::chrono::steady_clock::now() >= wall_start_ + std::chrono::nanoseconds(static_cast<std::int64_t>(offset_ns));
}

std::size_t PcapSource::read(std::span<Datagram> out) {
  std::size_t n = 0;
  if (held_ && !out.empty()) {
    // The datagram that was not due at the end of the last read.
    pace(held_->receive_ns);
    out[0] = *held_;
    held_.reset();
    ++stats_.datagrams;
    n = 1;
  }
  while (n < out.size() && !at_end_) {
    if (stopped_) {
      at_end_ = true;
      break;
    }
    pcap_pkthdr* hdr = nullptr;
    const std::uint8_t* data = nullptr;
    const int rc = pcap_next_ex(handle_, &hdr, &data);
    if (rc == PCAP_ERROR_BREAK || rc == PCAP_ERROR) {
      if (rc == PCAP_ERROR) {
        std::FILE* f = pcap_file(handle_);
        if (f == nullptr || std::feof(f) != 0) {
          // A record cut off by the end of the file (a capture stopped mid-write): counted, and
          // the end of the capture.
          stats_.warning = std::string("capture '") + config_.path + "': " + pcap_geterr(handle_);
          stats_.drops.add(DropReason::truncated_record);
        } else {
          // A record libpcap refuses with file left after it (a length of 2^31, say): the rest
          // of the capture cannot be read, and the source says so rather than end quietly.
          const auto at = ftello(f);
          stats_.error = std::string("capture '") + config_.path + "': a damaged record header ending at byte " + std::to_string(at) +
                         " of " + std::to_string(static_cast<std::uint64_t>(file_bytes_)) + " (" + pcap_geterr(handle_) + "); the remaining " +
                         std::to_string(static_cast<std::int64_t>(file_bytes_) - at) + " bytes are not read";
          at_end_ = true;
          break;
        }
      }
      if (config_.loop && !stopped_ && stats_.datagrams > 0) {
        open();
        first_capture_ns_ = -1;
        continue;
      }
      at_end_ = true;
      break;
    }
    if (rc != 1) continue;
    const std::int64_t t = static_cast<std::int64_t>(hdr->ts.tv_sec) * 1'000'000'000LL +
                           static_cast<std::int64_t>(hdr->ts.tv_usec);  // ns: opened with nanosecond precision
    Datagram& d = out[n];
    DropReason reason{};
    if (!parse_frame(dlt_, Bytes(data, hdr->caplen), hdr->len, config_.ports, d, reason)) {
      stats_.drops.add(reason);
      continue;
    }
    d.receive_ns = t;
    // Paced: hand on what is due now rather than hold the batch back until its last datagram is.
    if (n > 0 && !due(t)) {
      held_ = d;
      break;
    }
    pace(t);
    ++stats_.datagrams;
    ++n;
  }
  return n;
}

}  // namespace pceslam::drivers
