#pragma once
// What the pceslamd tests share: the binaries, the capture, free ports, and one run of the whole
// chain on loopback (pceslam-replay -> pceslamd -> DDS -> pceslam-echo).
#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <fstream>
#include <regex>
#include <sstream>

#include "notify_socket.hpp"
#include "pceslam/drivers/udp_source.hpp"
#include "support/child.hpp"
#include "support/support.hpp"

namespace pceslam::test::daemon {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

inline const std::string kDaemon = PCESLAM_BINARY_DIR "/daemon/pceslamd";
inline const std::string kReplay = PCESLAM_BINARY_DIR "/tools/replay/pceslam-replay";
inline const std::string kEcho = PCESLAM_BINARY_DIR "/tools/echo/pceslam-echo";
inline const std::string kRun = PCESLAM_BINARY_DIR "/tools/run/pceslam-run";

/// 50 sweeps of a VLP-16 indoors (VeloView's test data), about 5 s.
inline fs::path capture() {
  const auto p = pceslam::test::shared_data("velodyne-veloview-testdata/vlp-16-test-90deg-1-50-frames.pcap");
  pceslam::test::require_pinned(p, "a38739e33308fb6e5344a29cb117552dbd1477127a773e9010910b53d2645d8b");
  return p;
}

/// A DDS domain of this test process: parallel test processes do not hear each other.
inline std::string domain() { return std::to_string(20 + getpid() % 200); }

using drivers::free_udp_port;  // (udp_source.hpp)

inline std::vector<std::string> daemon_args(const std::vector<std::string>& sets) {
  std::vector<std::string> a{kDaemon, "--set", "dds.interface=lo", "--set", "dds.domain_id=" + domain(), "--set",
                             "logging.status_interval_s=1"};
  for (const auto& s : sets) {
    a.push_back("--set");
    a.push_back(s);
  }
  return a;
}

struct Tum {
  std::vector<std::array<double, 8>> rows;
};

inline Tum read_tum(const fs::path& p) {
  Tum t;
  std::ifstream in(p);
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    std::array<double, 8> r{};
    for (auto& v : r) s >> v;
    if (s) t.rows.push_back(r);
  }
  return t;
}

/// Waits for READY=1 on the notify socket; the messages seen on the way in `seen`.
inline bool wait_ready(NotifySocket& n, std::vector<std::string>& seen, std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until) {
    if (auto m = n.next(100ms)) {
      seen.push_back(*m);
      if (m->find("READY=1") != std::string::npos) return true;
    }
  }
  return false;
}

/// pceslamd live (udp source) on two free loopback ports, started and waited for until READY.
struct LiveDaemon {
  LiveDaemon(const fs::path& dir, const std::vector<std::string>& sets = {}, const std::vector<std::string>& env = {})
      : notify(dir / "notify.sock"), child(args(sets), with(env, notify.env()), dir / "pceslamd.log") {
    std::vector<std::string> seen;
    ready = wait_ready(notify, seen, std::chrono::seconds(15));
  }
  std::uint16_t data = free_udp_port(), position = free_udp_port();
  NotifySocket notify;
  Child child;
  bool ready = false;

 private:
  std::vector<std::string> args(std::vector<std::string> sets) const {
    sets.insert(sets.begin(), {"source.udp.bind=127.0.0.1", "source.udp.data_port=" + std::to_string(data),
                               "source.udp.position_port=" + std::to_string(position)});
    return daemon_args(sets);
  }
  static std::vector<std::string> with(std::vector<std::string> env, std::string more) {
    env.push_back(std::move(more));
    return env;
  }
};

/// Waits until the child's output matches `pattern`, at most `timeout`; whether it did.
inline bool wait_output(const Child& c, const std::regex& pattern, std::chrono::milliseconds timeout) {
  const auto until = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < until) {
    if (std::regex_search(c.output(), pattern)) return true;
    std::this_thread::sleep_for(100ms);
  }
  return std::regex_search(c.output(), pattern);
}

/// pceslamd in udp mode on loopback, pceslam-replay sending the capture, pceslam-echo
/// receiving; returns echo's trajectory and the daemon's log.
struct EndToEnd {
  Tum poses;
  std::string daemon_log, echo_log;
  int echo_status = -1, daemon_status = -1;
};

inline EndToEnd run_end_to_end(const fs::path& dir, bool shared_memory, std::size_t expect) {
  EndToEnd out;
  const std::uint16_t data = free_udp_port(), position = free_udp_port();
  NotifySocket notify(dir / "notify.sock");
  Child d(daemon_args({"source.udp.bind=127.0.0.1", "source.udp.data_port=" + std::to_string(data),
                       "source.udp.position_port=" + std::to_string(position),
                       std::string("dds.shared_memory=") + (shared_memory ? "true" : "false")}),
          {notify.env()}, dir / "pceslamd.log");
  std::vector<std::string> seen;
  if (!wait_ready(notify, seen, 15s)) {
    out.daemon_log = d.output();
    return out;
  }
  std::vector<std::string> echo_args{kEcho, "--domain", domain(), "--interface", "lo", "--topic", "pose", "--count",
                                     std::to_string(expect), "--tum", (dir / "echo.tum").string(), "--timeout", "40"};
  if (shared_memory) echo_args.emplace_back("--shm");
  Child echo(echo_args, {}, dir / "echo.log");
  std::this_thread::sleep_for(1500ms);  // discovery: the reader must match before the first pose
  const auto replay = pceslam::test::run_command(kReplay + " " + capture().string() + " --to 127.0.0.1 --data-port " +
                                                 std::to_string(data) + " --position-port " + std::to_string(position) +
                                                 " --rate 2 2>&1");
  INFO(replay.out);
  CHECK(replay.status == 0);
  const auto es = echo.wait(45s);
  out.echo_status = es.value_or(-1);
  d.signal(SIGTERM);
  out.daemon_status = d.wait(5s).value_or(-1);
  out.poses = read_tum(dir / "echo.tum");
  out.daemon_log = d.output();
  out.echo_log = echo.output();
  return out;
}

inline void check_equal_to_pceslam_run(const EndToEnd& e, const fs::path& dir) {
  const auto run = pceslam::test::run_command(kRun + " --input pcap:" + capture().string() + " --out " + (dir / "run.tum").string() +
                                              " --quiet 2>&1");
  REQUIRE(run.status == 0);
  const Tum ref = read_tum(dir / "run.tum");
  INFO("daemon:\n" << e.daemon_log << "\necho:\n" << e.echo_log);
  CHECK(e.echo_status == 0);
  CHECK(e.daemon_status == 0);
  REQUIRE(ref.rows.size() == 50);
  REQUIRE(e.poses.rows.size() == ref.rows.size());
  double worst = 0;
  for (std::size_t i = 0; i < ref.rows.size(); ++i) {
    for (std::size_t k = 1; k < 8; ++k) worst = std::max(worst, std::abs(e.poses.rows[i][k] - ref.rows[i][k]));
  }
  CHECK(worst < 1e-6);
}


}  // namespace pceslam::test::daemon
