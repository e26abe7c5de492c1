#include "pceslam/drivers/packet_writer.hpp"

#include <pcap/pcap.h>

#include <cstdio>
#include <stdexcept>
#include <vector>

namespace pceslam::drivers {

DataPacketBuilder::DataPacketBuilder(ReturnMode mode, std::uint8_t product) {
  for (std::size_t b = 0; b < kBlocksPerPacket; ++b) write_u16_le(bytes_, b * kBlockSize, kBlockFlag);
  bytes_[kReturnModeOffset] = static_cast<std::uint8_t>(mode);
  bytes_[kProductOffset] = product;
}

void DataPacketBuilder::set_azimuth(std::size_t block, std::uint16_t azimuth_cdeg) {
  write_u16_le(bytes_, block * kBlockSize + 2, azimuth_cdeg);
}

void DataPacketBuilder::set_return(std::size_t block, std::size_t channel, std::uint16_t raw, std::uint8_t reflectivity) {
  const std::size_t at = block * kBlockSize + 4 + 3 * channel;
  write_u16_le(bytes_, at, raw);
  bytes_[at + 2] = reflectivity;
}

void DataPacketBuilder::set_stamp(std::uint32_t stamp_us) { write_u32_le(bytes_, kStampOffset, stamp_us); }

std::string nmea_sentence(std::string_view body) {
  std::uint8_t sum = 0;
  for (char c : body) sum = static_cast<std::uint8_t>(sum ^ static_cast<std::uint8_t>(c));
  std::array<char, 8> hex{};
  std::snprintf(hex.data(), hex.size(), "*%02X\r\n", sum);
  std::string out;
  out.reserve(body.size() + 6);
  out.push_back('$');
  out.append(body);
  out.append(hex.data());
  return out;
}

std::array<std::uint8_t, kPositionPacketSize> build_position_packet(std::uint32_t stamp_us, PpsStatus pps,
                                                                    std::string_view nmea) {
  std::array<std::uint8_t, kPositionPacketSize> p{};
  write_u32_le(p, kPositionStampOffset, stamp_us);
  p[kPpsOffset] = static_cast<std::uint8_t>(pps);
  for (std::size_t i = 0; i < nmea.size() && i < kNmeaMaxLength; ++i) p[kNmeaOffset + i] = static_cast<std::uint8_t>(nmea[i]);
  return p;
}

PcapWriter::PcapWriter(const std::filesystem::path& path, int link_type) {
  dead_ = pcap_open_dead_with_tstamp_precision(link_type, 65535, PCAP_TSTAMP_PRECISION_NANO);
  if (dead_ == nullptr) throw std::runtime_error("pcap_open_dead failed");
  dumper_ = pcap_dump_open(dead_, path.c_str());
  if (dumper_ == nullptr) {
    const std::string err = pcap_geterr(dead_);
    pcap_close(dead_);
    throw std::runtime_error("cannot create capture '" + path.string() + "': " + err);
  }
}

PcapWriter::~PcapWriter() {
  if (dumper_ != nullptr) pcap_dump_close(dumper_);
  if (dead_ != nullptr) pcap_close(dead_);
}

void PcapWriter::write_frame(std::int64_t stamp_ns, Bytes frame, std::uint32_t wire_length) {
  pcap_pkthdr h{};
  h.ts.tv_sec = stamp_ns / 1'000'000'000LL;
  h.ts.tv_usec = stamp_ns % 1'000'000'000LL;  // nanoseconds: the dump is nanosecond precision
  h.caplen = static_cast<bpf_u_int32>(frame.size());
  h.len = wire_length;
  pcap_dump(reinterpret_cast<u_char*>(dumper_), &h, frame.data());  // NOLINT: libpcap's API
}

void PcapWriter::write_udp(std::int64_t stamp_ns, std::uint16_t port, Bytes payload) {
  std::vector<std::uint8_t> f(14 + 20 + 8 + payload.size());
  const std::span<std::uint8_t> s(f);
  // Ethernet: broadcast from Velodyne's OUI (60:76:88).
  for (std::size_t i = 0; i < 6; ++i) f[i] = 0xFF;
  const std::array<std::uint8_t, 6> src{0x60, 0x76, 0x88, 0x00, 0x00, 0x01};
  std::copy(src.begin(), src.end(), f.begin() + 6);
  write_u16_be(s, 12, 0x0800);
  // IPv4, no options, don't-fragment, TTL 255, UDP.
  const std::size_t ip = 14;
  f[ip] = 0x45;
  write_u16_be(s, ip + 2, static_cast<std::uint16_t>(20 + 8 + payload.size()));
  write_u16_be(s, ip + 4, ip_id_++);
  write_u16_be(s, ip + 6, 0x4000);
  f[ip + 8] = 255;
  f[ip + 9] = 17;
  const std::array<std::uint8_t, 8> addrs{192, 168, 1, 201, 255, 255, 255, 255};
  std::copy(addrs.begin(), addrs.end(), f.begin() + static_cast<std::ptrdiff_t>(ip + 12));
  std::uint32_t sum = 0;
  for (std::size_t i = 0; i < 20; i += 2) sum += read_u16_be(Bytes(f.data() + ip, 20), i);
  while ((sum >> 16U) != 0) sum = (sum & 0xFFFFU) + (sum >> 16U);
  write_u16_be(s, ip + 10, static_cast<std::uint16_t>(~sum & 0xFFFFU));
  const std::size_t udp = ip + 20;
  write_u16_be(s, udp, port);
  write_u16_be(s, udp + 2, port);
  write_u16_be(s, udp + 4, static_cast<std::uint16_t>(8 + payload.size()));
  std::copy(payload.begin(), payload.end(), f.begin() + static_cast<std::ptrdiff_t>(udp + 8));
  write_frame(stamp_ns, f, static_cast<std::uint32_t>(f.size()));
}

void PcapWriter::flush() { pcap_dump_flush(dumper_); }

}  // namespace pceslam::drivers
