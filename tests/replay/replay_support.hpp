#pragma once
// Runs the real pceslam-replay binary against a UdpSource on 127.0.0.1 (ephemeral ports).
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pceslam/drivers/packet_source.hpp"
#include "support/support.hpp"

namespace pceslam::test::replay {

/// PCESLAM_BINARY_DIR/tools/replay/pceslam-replay.
std::string replay_binary();

using pceslam::test::parse_summary;

/// What one run delivered.
struct Delivery {
  CommandResult command;                    ///< the binary's status and output (stdout + stderr)
  std::map<std::string, std::string> summary;
  std::vector<drivers::Datagram> received;  ///< data and position datagrams, ordered by kernel receive time
  double wall_s = 0.0;                      ///< the command's run time, measured here
};

/// Runs `prefix pceslam-replay 'pcap' --to 127.0.0.1 --data-port P --position-port Q args` with P and
/// Q the ports of a fresh UdpSource on 127.0.0.1, and collects everything that arrives until the
/// command has ended and nothing more comes (at most 60 s).
Delivery deliver(const std::filesystem::path& pcap, const std::string& args, const std::string& prefix = "");

/// The data and position datagrams of a capture (what a replay should send), in file order.
std::vector<drivers::Datagram> sendable(const std::filesystem::path& pcap);

}  // namespace pceslam::test::replay
