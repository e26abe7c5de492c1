#pragma once
/// Building VLP-16 packets and writing captures: for the simulator, tests and fuzz seeds.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "pceslam/drivers/data_packet.hpp"
#include "pceslam/drivers/position_packet.hpp"

struct pcap;
struct pcap_dumper;

namespace pceslam::drivers {

/// A 1206-byte data packet, filled field by field (all flags set, all distances 0).
class DataPacketBuilder {
 public:
  DataPacketBuilder(ReturnMode mode, std::uint8_t product);
  void set_azimuth(std::size_t block, std::uint16_t azimuth_cdeg);
  /// `channel` 0..31 of `block`; `raw` in 2 mm units.
  void set_return(std::size_t block, std::size_t channel, std::uint16_t raw, std::uint8_t reflectivity);
  void set_stamp(std::uint32_t stamp_us);
  [[nodiscard]] const std::array<std::uint8_t, kDataPacketSize>& bytes() const noexcept { return bytes_; }
  [[nodiscard]] std::array<std::uint8_t, kDataPacketSize>& bytes() noexcept { return bytes_; }

 private:
  std::array<std::uint8_t, kDataPacketSize> bytes_{};
};

/// "$" + body + "*HH\r\n" with the NMEA checksum of `body` (the text between $ and *).
[[nodiscard]] std::string nmea_sentence(std::string_view body);

/// A 512-byte position packet in the VLP-16 layout.
[[nodiscard]] std::array<std::uint8_t, kPositionPacketSize> build_position_packet(std::uint32_t stamp_us, PpsStatus pps,
                                                                                  std::string_view nmea);

/// Writes a classic pcap (Ethernet, nanosecond stamps) of UDP datagrams as a VLP-16 sends
/// them: source 192.168.1.201, to 255.255.255.255, source port = destination port.
class PcapWriter {
 public:
  /// Throws std::runtime_error naming the path when it cannot be created. `link_type` is a
  /// libpcap DLT; write_udp() needs the default, Ethernet.
  explicit PcapWriter(const std::filesystem::path& path, int link_type = 1);
  ~PcapWriter();
  PcapWriter(const PcapWriter&) = delete;
  PcapWriter& operator=(const PcapWriter&) = delete;

  void write_udp(std::int64_t stamp_ns, std::uint16_t port, Bytes payload);
  /// Writes a frame as is (for tests of odd link layers use the right DLT file).
  void write_frame(std::int64_t stamp_ns, Bytes frame, std::uint32_t wire_length);
  void flush();

 private:
  pcap* dead_ = nullptr;
  pcap_dumper* dumper_ = nullptr;
  std::uint16_t ip_id_ = 0;
};

}  // namespace pceslam::drivers
