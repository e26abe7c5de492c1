#include "replay_support.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <sstream>
#include <thread>

#include "pceslam/drivers/udp_source.hpp"

namespace pceslam::test::replay {

std::string replay_binary() { return std::string(PCESLAM_BINARY_DIR) + "/tools/replay/pceslam-replay"; }

Delivery deliver(const std::filesystem::path& pcap, const std::string& args, const std::string& prefix) {
  drivers::UdpConfig uc;
  uc.bind_address = "127.0.0.1";  // loopback only: a test never sends anywhere else
  uc.ports.data_port = 0;
  uc.ports.position_port = 0;
  drivers::UdpSource source(uc);
  const std::string cmd = prefix + " '" + replay_binary() + "' '" + pcap.string() + "' --to 127.0.0.1 --data-port " +
                          std::to_string(source.data_port()) + " --position-port " +
                          std::to_string(source.position_port()) + " " + args;
  Delivery out;
  std::atomic<bool> finished{false};
  std::jthread runner([&] {
    const auto t0 = std::chrono::steady_clock::now();
    out.command = run_command(cmd);
    out.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    finished = true;
  });
  std::vector<drivers::Datagram> batch(64);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    const bool was_finished = finished;
    const std::size_t n = source.read(batch);  // waits at most 100 ms
    out.received.insert(out.received.end(), batch.begin(), batch.begin() + static_cast<std::ptrdiff_t>(n));
    // Loopback delivers within sendmmsg: once the sender is gone, an empty read means no more.
    if (was_finished && n == 0) break;
  }
  runner.join();
  // The source reads its two sockets in turn; the kernel's receive stamps give the arrival order.
  std::stable_sort(out.received.begin(), out.received.end(),
                   [](const drivers::Datagram& a, const drivers::Datagram& b) { return a.receive_ns < b.receive_ns; });
  out.summary = parse_summary(out.command.out);
  return out;
}

std::vector<drivers::Datagram> sendable(const std::filesystem::path& pcap) {
  auto all = read_capture(pcap);
  std::erase_if(all, [](const drivers::Datagram& d) { return d.stream == drivers::Stream::other; });
  return all;
}

}  // namespace pceslam::test::replay
