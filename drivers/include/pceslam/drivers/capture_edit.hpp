#pragma once
/// Lost data made to order: a copy of a capture with some of its packets removed, as a network
/// switch, a loose cable or a sensor that stops would remove them (for tests and benches).
#include <cstdint>
#include <filesystem>
#include <string>

namespace pceslam::drivers {

struct PacketLoss {
  enum class Kind {
    burst,    ///< `count` consecutive data packets every `every_s` (from `at_s` on)
    random,   ///< each data packet with `probability` (seeded: the same file every time)
    window,   ///< all data packets for `duration_s` every `every_s` (from `at_s` on)
    silence,  ///< every packet, data and position, for `duration_s` once at `at_s`: a sensor that stops
  };
  Kind kind = Kind::burst;
  std::size_t count = 0;
  double every_s = 0.0, duration_s = 0.0, at_s = 0.0;  ///< times from the capture's first packet
  double probability = 0.0;
  std::uint64_t seed = 1;
};

/// "burst:COUNT/EVERY_S[@AT_S]", "random:P[/SEED]", "window:DURATION_S/EVERY_S[@AT_S]" or
/// "silence:DURATION_S@AT_S"; std::invalid_argument naming the part that is wrong.
[[nodiscard]] PacketLoss parse_packet_loss(const std::string& spec);

struct PacketLossStats {
  std::uint64_t data_packets = 0;       ///< in the input
  std::uint64_t data_removed = 0;
  std::uint64_t position_removed = 0;
};

/// Copies the classic pcap `in` (Ethernet, IPv4, UDP) to `out` without the packets `loss`
/// takes; data packets are the 1206-byte payloads, position packets the 512-byte ones.
/// std::runtime_error naming the file on a read or write failure or another link layer.
PacketLossStats remove_packets(const std::filesystem::path& in, const std::filesystem::path& out, const PacketLoss& loss);

}  // namespace pceslam::drivers
