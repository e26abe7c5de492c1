// pceslam-replay: sends a capture's Velodyne data and position datagrams over UDP with their
// recorded timing, so that pceslamd (or anything listening) sees what the sensor sent.
//
// Exit status: 0 done (also when stopped by SIGINT/SIGTERM), 1 bad input (the capture cannot be
// opened, is not a capture, or is cut short), 2 bad arguments, 3 some datagrams could not be sent.
#include <unistd.h>

#include <CLI/CLI.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pceslam/drivers/pcap_source.hpp"
#include "signal_watcher.hpp"
#include "udp_sender.hpp"

namespace drv = pceslam::drivers;
namespace rp = pceslam::replay;
using Clock = std::chrono::steady_clock;

namespace {

struct Options {
  std::string path;
  std::string to = "127.0.0.1";
  std::uint16_t data_port = 2368;      ///< where data datagrams are sent
  std::uint16_t position_port = 8308;  ///< where position datagrams are sent
  drv::PortConfig capture_ports;       ///< destination ports in the capture that pick the streams
  double rate = 1.0;
  bool loop = false;
  bool count_only = false;
};

/// Parses the command line; an exit status when main() is to return at once.
std::optional<int> parse(int argc, char** argv, Options& o) {
  CLI::App app{"Send a capture's Velodyne data and position packets over UDP with their recorded timing"};
  app.add_option("file", o.path, "capture file (pcap)")->required();
  app.add_option("--to", o.to, "IPv4 or IPv6 address to send to")->capture_default_str();
  app.add_option("--data-port", o.data_port, "UDP port data packets are sent to")
      ->check(CLI::Range(1, 65535))
      ->capture_default_str();
  app.add_option("--position-port", o.position_port, "UDP port position packets are sent to")
      ->check(CLI::Range(1, 65535))
      ->capture_default_str();
  app.add_option("--capture-data-port", o.capture_ports.data_port,
                 "destination port of the data packets in the capture")
      ->check(CLI::Range(1, 65535))
      ->capture_default_str();
  app.add_option("--capture-position-port", o.capture_ports.position_port,
                 "destination port of the position packets in the capture")
      ->check(CLI::Range(1, 65535))
      ->capture_default_str();
  app.add_option("--rate", o.rate, "1 = as recorded, N = N times faster, 0 = as fast as possible")
      ->capture_default_str();
  auto* loop = app.add_flag("--loop", o.loop, "start over at the end of the capture (until SIGINT/SIGTERM)");
  app.add_flag("--count-only", o.count_only, "read the whole capture as fast as possible, send nothing, print the counts")
      ->excludes(loop);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;  // --help is fine; every parse error is "bad arguments"
  }
  if (!std::isfinite(o.rate) || o.rate < 0.0) {
    std::cerr << "pceslam-replay: --rate: expected a finite number >= 0, got " << o.rate << "\n";
    return 2;
  }
  return std::nullopt;
}

const char* signal_name(int sig) { return sig == SIGINT ? "SIGINT" : sig == SIGTERM ? "SIGTERM" : "none"; }

/// One progress line on stderr, rewritten in place.
void print_progress(double fraction, const rp::ReplayCounts& c, double elapsed_s) {
  if (fraction >= 0.0) std::fprintf(stderr, "\rpceslam-replay: %5.1f %%", fraction * 100.0);
  std::fprintf(stderr, "  data %llu  position %llu  %.1f s ", static_cast<unsigned long long>(c.data),
               static_cast<unsigned long long>(c.position), elapsed_s);
}

void print_summary(const Options& o, const rp::ReplayCounts& c, const drv::SourceStats& src, double capture_s,
                   double elapsed_s, int sig) {
  const auto u = [](std::uint64_t v) { return static_cast<unsigned long long>(v); };
  std::printf("file=%s\n", o.path.c_str());
  std::printf("to=%s\n", o.count_only ? "none" : o.to.c_str());
  std::printf("data_port=%u\nposition_port=%u\n", o.data_port, o.position_port);
  std::printf("rate=%g\n", o.count_only ? 0.0 : o.rate);
  std::printf("data_datagrams=%llu\nposition_datagrams=%llu\n", u(c.data), u(c.position));
  std::printf("data_sent=%llu\nposition_sent=%llu\n", u(c.data_sent), u(c.position_sent));
  std::printf("other_skipped=%llu\nincomplete_skipped=%llu\n", u(c.other_skipped), u(c.incomplete_skipped));
  std::printf("records_not_udp=%llu\nrecords_truncated=%llu\n", u(src.drops[drv::DropReason::not_udp]),
              u(src.drops[drv::DropReason::truncated_record]));
  std::printf("send_errors=%llu\n", u(c.send_errors));
  if (c.send_errors > 0) std::printf("first_send_error=%s\n", c.first_send_error.c_str());
  std::printf("capture_s=%.6f\nelapsed_s=%.6f\n", capture_s, elapsed_s);
  std::printf("interrupted=%s\n", signal_name(sig));
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  rp::block_stop_signals();  // before any thread: the watcher alone takes SIGINT and SIGTERM
  Options o;
  if (const auto rc = parse(argc, argv, o)) return *rc;

  const auto to = rp::parse_destination(o.to, o.data_port, o.position_port);
  if (!to) {
    std::cerr << "pceslam-replay: --to '" << o.to << "': not an IPv4 or IPv6 address\n";
    return 2;
  }
  std::unique_ptr<rp::UdpSender> sender;
  if (!o.count_only) {
    try {
      sender = std::make_unique<rp::UdpSender>(*to);
    } catch (const std::exception& e) {
      std::cerr << "pceslam-replay: " << e.what() << "\n";
      return 1;
    }
  }
  std::unique_ptr<drv::PcapSource> source;
  try {
    source = std::make_unique<drv::PcapSource>(
        drv::PcapConfig{o.path, o.capture_ports, o.count_only ? 0.0 : o.rate, o.loop});
  } catch (const std::exception& e) {
    std::cerr << "pceslam-replay: " << e.what() << "\n";
    return 1;
  }
  rp::SignalWatcher watcher(*source);

  // Paced, one datagram per read: the source sleeps until each is due, and a batch would hold
  // the early ones back until the last is due. Unpaced, batches make fewer system calls.
  std::vector<drv::Datagram> batch(o.rate > 0.0 && !o.count_only ? 1 : 64);
  rp::ReplayCounts counts;
  const bool tty = isatty(STDERR_FILENO) != 0;
  std::int64_t first_ns = std::numeric_limits<std::int64_t>::max();
  std::int64_t last_ns = std::numeric_limits<std::int64_t>::min();
  const auto start = Clock::now();
  auto next_progress = start;
  const auto seconds_since_start = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  while (!source->at_end()) {
    const std::size_t n = source->read(batch);
    const std::span<const drv::Datagram> got(batch.data(), n);
    for (const drv::Datagram& d : got) {
      first_ns = std::min(first_ns, d.receive_ns);
      last_ns = std::max(last_ns, d.receive_ns);
    }
    if (sender) {
      sender->send(got, counts);
    } else {
      rp::count_only(got, counts);
    }
    if (tty && Clock::now() >= next_progress) {
      print_progress(source->progress(), counts, seconds_since_start());
      next_progress = Clock::now() + std::chrono::milliseconds(250);
    }
  }
  const double elapsed_s = seconds_since_start();
  if (tty) std::fprintf(stderr, "\n");

  const drv::SourceStats src = source->stats();
  const double capture_s = last_ns >= first_ns ? static_cast<double>(last_ns - first_ns) * 1e-9 : 0.0;
  print_summary(o, counts, src, capture_s, elapsed_s, watcher.signal());
  if (!src.error.empty()) {
    std::cerr << "pceslam-replay: " << src.error << "\n";
    return 1;
  }
  if (!src.warning.empty()) {
    // libpcap reports a capture cut off mid-record only once it reaches the cut.
    std::cerr << "pceslam-replay: " << src.warning << "\n";
    return 1;
  }
  if (counts.send_errors > 0) {
    std::cerr << "pceslam-replay: " << counts.send_errors << " datagrams not sent, the first: "
              << counts.first_send_error << "\n";
    return 3;
  }
  return 0;
}
