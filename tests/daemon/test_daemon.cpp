// pceslamd as a process: bad configurations, the sd_notify protocol against a test-owned
// NOTIFY_SOCKET, SIGTERM, and the whole chain on loopback: pceslam-replay -> pceslamd ->
// DDS -> pceslam-echo, whose poses must equal pceslam-run's on the same capture.
#include <catch2/catch.hpp>

#include <arpa/inet.h>
#include <netinet/in.h>

#include <cstring>

#include "daemon_fixture.hpp"

using namespace pceslam::test::daemon;
using pceslam::test::Child;
using pceslam::test::NotifySocket;


TEST_CASE("pceslamd: each bad configuration gives its message and exit code", "[daemon][integration]") {
  const fs::path dir = pceslam::test::scratch_dir("daemon-bad-config");
  const auto write = [&dir](const std::string& name, const std::string& text) {
    std::ofstream(dir / name) << text;
    return (dir / name).string();
  };
  struct Case {
    std::string args;
    int status;
    std::string message;
  };
  const std::string unknown = write("unknown.yaml", "source:\n  udp:\n    dataport: 1\n");
  const std::string type = write("type.yaml", "dds:\n  domain_id: one\n");
  const std::string range = write("range.yaml", "source:\n  pcap:\n    rate: 5000\n");
  fs::create_directories(dir / "foreign");
  write("foreign/index.txt", "some other program's index\n");
  const std::string loopback = "--set source.udp.bind=127.0.0.1 --set source.udp.data_port=0 --set source.udp.position_port=0 --set dds.interface=lo ";
  const std::vector<Case> cases = {
      {"--config " + unknown, 2, unknown + ":3:5: unknown key 'source.udp.dataport' (did you mean 'source.udp.data_port'?)"},
      {"--config " + type, 2, type + ":2:14: dds.domain_id: 'one' is not a whole number"},
      {"--config " + range, 2, range + ":3:11: source.pcap.rate: 5000 is out of range [0, 1000]"},
      {"--config " + (dir / "missing.yaml").string(), 2, (dir / "missing.yaml").string() + ": cannot read the file (no such file)"},
      {"--check-config " + unknown, 2, "unknown key 'source.udp.dataport'"},
      {"--set dds.domain_id=999", 2, "--set dds.domain_id=999: dds.domain_id: 999 is out of range [0, 232]"},
      {"--set source.type=pcap", 2, "source.type is pcap but source.pcap.path is empty"},
      {"--set source.type=pcap --set source.pcap.path=" + (dir / "none.pcap").string(), 1,
       "cannot open the pcap source: cannot open capture '" + (dir / "none.pcap").string() + "'"},
      {"--set source.type=pcap --set source.pcap.path=" + unknown, 1, "cannot open the pcap source: cannot open capture '" + unknown + "'"},
      {"--bogus", 2, "--bogus"},
      {"--set map.mode=relocate", 2, "--set map.mode=relocate: map.mode: 'relocate' is not one of map|localize"},
      {"--set pipeline.mapping.ram_radius_m=90", 2, "pipeline.mapping.ram_radius_m must be at least 1.2 times pipeline.mapping.local_radius_m"},
      // The map is opened after the source (any free port on loopback here) and DDS.
      {loopback + "--set map.mode=localize --set map.directory=" + (dir / "empty").string(), 1,
       "cannot open the map: " + (dir / "empty").string() + ": no map to localise in"},
      {loopback + "--set map.mode=localize", 1, "cannot open the map: map.mode is localize but there is no map.directory"},
      {loopback + "--set map.directory=" + (dir / "foreign").string(), 1,
       "cannot open the map: " + (dir / "foreign" / "index.txt").string() + ":1: no end line: not a complete pceslam map index"},
  };
  for (const auto& c : cases) {
    const auto r = pceslam::test::run_command(kDaemon + " " + c.args + " 2>&1");
    INFO(c.args << "\n" << r.out);
    CHECK(r.status == c.status);
    CHECK_THAT(r.out, Catch::Contains(c.message));
  }
  // A port in use: the daemon names it and exits 1.
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  REQUIRE(::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof(a)) == 0);
  socklen_t len = sizeof(a);
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  const std::string port = std::to_string(ntohs(a.sin_port));
  const auto r = pceslam::test::run_command(kDaemon + " --set source.udp.bind=127.0.0.1 --set source.udp.data_port=" + port +
                                            " --set source.udp.position_port=0 --set dds.interface=lo 2>&1");
  ::close(fd);
  INFO(r.out);
  CHECK(r.status == 1);
  CHECK_THAT(r.out, Catch::Contains("cannot open the udp source") && Catch::Contains(port));
}

TEST_CASE("pceslamd: the shipped configuration is valid and is the full default configuration", "[daemon][integration]") {
  const std::string shipped = PCESLAM_SOURCE_DIR "/config/pceslamd.yaml";
  const auto check = pceslam::test::run_command(kDaemon + " --check-config " + shipped + " 2>&1");
  INFO(check.out);
  CHECK(check.status == 0);
  const auto printed = pceslam::test::run_command(kDaemon + " --print-config");
  REQUIRE(printed.status == 0);
  std::ifstream in(shipped);
  std::stringstream body;
  for (std::string line; std::getline(in, line);) {
    // The file's own header (comment lines before the first group) is not printed.
    if (body.str().empty() && (line.empty() || line[0] == '#')) continue;
    body << line << '\n';
  }
  CHECK(body.str() == printed.out);
}

TEST_CASE("pceslamd: READY, STATUS and WATCHDOG over NOTIFY_SOCKET, and SIGTERM exits 0 within 2 s", "[daemon][integration]") {
  const fs::path dir = pceslam::test::scratch_dir("daemon-notify");
  NotifySocket notify(dir / "notify.sock");
  REQUIRE(notify.ok());
  Child d(daemon_args({"source.type=pcap", "source.pcap.path=" + capture().string(), "source.pcap.loop=true"}),
          {notify.env(), "WATCHDOG_USEC=400000"}, dir / "pceslamd.log");
  REQUIRE(d.started());
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 10s));
  CHECK_THAT(seen.back(), Catch::Contains("STATUS="));
  int watchdogs = 0, statuses = 0;
  const auto until = std::chrono::steady_clock::now() + 2500ms;
  while (std::chrono::steady_clock::now() < until) {
    if (auto m = notify.next(100ms)) {
      if (*m == "WATCHDOG=1") ++watchdogs;
      if (m->rfind("STATUS=", 0) == 0) {
        ++statuses;
        CHECK_THAT(*m, Catch::Contains("sweeps/s") && Catch::Contains("latency p50"));
      }
    }
  }
  INFO(d.output());
  // 2.5 s at a quarter of 400 ms: about 25 pings; STATUS about once a second.
  CHECK(watchdogs >= 10);
  CHECK(statuses >= 2);
  const auto t0 = std::chrono::steady_clock::now();
  d.signal(SIGTERM);
  const auto status = d.wait(5s);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  REQUIRE(status.has_value());
  CHECK(*status == 0);
  CHECK(took < 2.0);
  bool stopping = false;
  while (auto m = notify.next(200ms)) stopping = stopping || *m == "STOPPING=1";
  CHECK(stopping);
  CHECK_THAT(d.output(), Catch::Contains("SIGTERM: finishing the current sweep") && Catch::Contains("stopped:"));
}

TEST_CASE("pceslamd: a stalled pipeline stops the watchdog pings while the daemon still reports", "[daemon][integration]") {
  const fs::path dir = pceslam::test::scratch_dir("daemon-stall");
  NotifySocket notify(dir / "notify.sock");
  REQUIRE(notify.ok());
  Child d(daemon_args({"source.type=pcap", "source.pcap.path=" + capture().string(), "source.pcap.loop=true"}),
          {notify.env(), "WATCHDOG_USEC=400000", "PCESLAMD_FAULT_STALL_AFTER=10"}, dir / "pceslamd.log");
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 10s));
  // Sweep 10 comes after about 1 s at the recorded rate; then pings stop, STATUS goes on.
  auto last_ping = std::chrono::steady_clock::now();
  int pings_before = 0, statuses_after = 0, pings_after = 0;
  const auto start = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - start < 4500ms) {
    const auto m = notify.next(100ms);
    if (!m) continue;
    const bool late = std::chrono::steady_clock::now() - start > 2500ms;
    if (*m == "WATCHDOG=1") {
      (late ? pings_after : pings_before) += 1;
      last_ping = std::chrono::steady_clock::now();
    }
    if (late && m->rfind("STATUS=", 0) == 0) ++statuses_after;
  }
  INFO(d.output());
  CHECK(pings_before >= 3);
  CHECK(pings_after == 0);  // more than 2 s without a ping: systemd would restart it
  CHECK(statuses_after >= 1);
  CHECK_THAT(d.output(), Catch::Contains("fault injection: the pipeline thread stalls after 10 sweeps"));
  d.signal(SIGTERM);
  const auto status = d.wait(5s);
  REQUIRE(status.has_value());
  CHECK(*status == 0);
}


TEST_CASE("end to end on loopback: replay -> pceslamd (udp) -> DDS -> pceslam-echo equals pceslam-run", "[daemon][integration][e2e]") {
  const fs::path dir = pceslam::test::scratch_dir("daemon-e2e");
  const auto e = run_end_to_end(dir, false, 50);
  check_equal_to_pceslam_run(e, dir);
  CHECK_THAT(e.daemon_log, Catch::Contains("shared memory off"));
}

TEST_CASE("pceslamd: journald style under systemd, a log file that SIGHUP reopens", "[daemon][integration]") {
  const fs::path dir = pceslam::test::scratch_dir("daemon-logging");
  const fs::path file = dir / "pceslamd.log";
  NotifySocket notify(dir / "notify.sock");
  Child d(daemon_args({"source.type=pcap", "source.pcap.path=" + capture().string(), "source.pcap.loop=true",
                       "logging.file=" + file.string()}),
          {notify.env(), "JOURNAL_STREAM=8:12345"}, dir / "stderr.log");
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 10s));
  // stderr: "<6>" (info) prefixes and no timestamp of our own.
  const std::string err = d.output();
  INFO(err);
  CHECK_THAT(err, Catch::StartsWith("<6>pceslamd starting"));
  CHECK_THAT(err, Catch::Contains("\n<6>ready (pcap source"));
  // logrotate moves the file away; SIGHUP makes the daemon open a new one at the same path.
  REQUIRE(fs::exists(file));
  fs::rename(file, dir / "pceslamd.log.1");
  d.signal(SIGHUP);
  const auto until = std::chrono::steady_clock::now() + 5s;
  while (!fs::exists(file) && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(20ms);
  REQUIRE(fs::exists(file));
  d.signal(SIGTERM);
  REQUIRE(d.wait(5s) == 0);
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  CHECK_THAT(text.str(), Catch::Contains("reopened") && Catch::Contains("stopped:"));
  std::ifstream old(dir / "pceslamd.log.1");
  std::stringstream before;
  before << old.rdbuf();
  CHECK_THAT(before.str(), Catch::Contains("config source.type = pcap"));
}

TEST_CASE("pceslamd publishes pceslam/status at 1 Hz with the sensor, the rates and the drops", "[daemon][integration]") {
  const fs::path dir = pceslam::test::scratch_dir("daemon-status");
  NotifySocket notify(dir / "notify.sock");
  Child d(daemon_args({"source.type=pcap", "source.pcap.path=" + capture().string(), "source.pcap.loop=true"}), {notify.env()},
          dir / "pceslamd.log");
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 10s));
  std::this_thread::sleep_for(1500ms);  // a few sweeps in
  // A late joiner: TRANSIENT_LOCAL hands it the last status at once, then one a second.
  const auto r = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic status --count 3 --timeout 10 2>/dev/null");
  d.signal(SIGTERM);
  CHECK(d.wait(5s) == 0);
  INFO(r.out);
  REQUIRE(r.status == 0);
  std::istringstream lines(r.out);
  std::vector<std::string> got;
  for (std::string l; std::getline(lines, l);) {
    if (l.rfind("t=", 0) == 0) got.push_back(l);
  }
  REQUIRE(got.size() == 3);
  // One a second, by the samples' own stamps.
  const auto stamp = [](const std::string& l) { return std::stod(l.substr(2)); };
  for (std::size_t i = 1; i < got.size(); ++i) {
    const double dt = stamp(got[i]) - stamp(got[i - 1]);
    INFO("status " << i << " came " << dt << " s after the one before");
    CHECK(dt > 0.5);
    CHECK(dt < 2.0);
  }
  for (const auto& l : got) {
    CHECK_THAT(l, Catch::Contains("state=running") && Catch::Contains("sensor=VLP-16") && Catch::Contains("return_mode=strongest"));
    CHECK_THAT(l, Catch::Contains("partial_sweep:") && Catch::Contains("gps=none"));
  }
  // The sweep counter grows from one status to the next.
  const auto sweeps = [](const std::string& l) { return std::stoull(l.substr(l.find("sweeps=") + 7)); };
  CHECK(sweeps(got[0]) > 0);
  CHECK(sweeps(got[2]) > sweeps(got[0]));
}

TEST_CASE("pceslamd counts every bad datagram once: the status says exactly what was sent", "[daemon][integration][counters]") {
  const fs::path dir = pceslam::test::scratch_dir("daemon-counters");
  LiveDaemon live(dir);
  REQUIRE(live.ready);
  Child& d = live.child;
  const std::uint16_t data = live.data, position = live.position;
  pceslam::test::send_datagrams(data, 300, 3000);     // oversized: dropped by the UDP source
  pceslam::test::send_datagrams(data, 500, 100);      // short: dropped by the decoder
  pceslam::test::send_datagrams(data, 100, 0);        // empty
  pceslam::test::send_datagrams(position, 200, 100);  // a position packet of the wrong size
  // No sweep ever completes: the counts must reach the status all the same.
  const auto r = [&] {
    pceslam::test::CommandResult out;
    for (const auto until = std::chrono::steady_clock::now() + 20s; std::chrono::steady_clock::now() < until;) {
      out = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic status --count 1 --timeout 10 2>/dev/null");
      if (out.out.find("drops=bad_size:1100") != std::string::npos) break;
    }
    return out;
  }();
  INFO(r.out);
  CHECK_THAT(r.out, Catch::Contains("sweeps=0 ") && Catch::EndsWith("drops=bad_size:1100\n"));
  d.signal(SIGTERM);
  CHECK(d.wait(5s) == 0);
  const std::string log = d.output();
  INFO(log);
  CHECK_THAT(log, Catch::Contains("stopped: finished: 0 sweeps") || Catch::Contains("stopped: stopping: 0 sweeps"));
  CHECK_THAT(log, Catch::Contains(", drops bad_size=1100, "));
}

namespace {

/// The capture with the record header half-way through claiming 2^31 bytes; the header's offset.
std::uint64_t damaged_capture(const fs::path& out) {
  std::ifstream in(capture(), std::ios::binary);
  std::ostringstream all;
  all << in.rdbuf();
  std::string bytes = all.str();
  std::vector<std::size_t> records;
  for (std::size_t at = 24; at + 16 <= bytes.size();) {
    records.push_back(at);
    std::uint32_t incl = 0;
    std::memcpy(&incl, bytes.data() + at + 8, 4);
    at += 16 + incl;
  }
  const std::size_t mid = records.at(records.size() / 2);
  const std::uint32_t huge = 0x80000000U;
  std::memcpy(bytes.data() + mid + 8, &huge, 4);
  std::ofstream(out, std::ios::binary) << bytes;
  return mid + 16;
}

}  // namespace

TEST_CASE("a capture damaged in the middle is an error for pceslamd, pceslam-run and pceslam-decode, not a quiet end",
          "[daemon][integration][counters]") {
  const fs::path dir = pceslam::test::scratch_dir("damaged-capture");
  const fs::path bad = dir / "damaged.pcap";
  const std::string where = "damaged record header ending at byte " + std::to_string(damaged_capture(bad));
  {
    Child d(daemon_args({"source.type=pcap", "source.pcap.path=" + bad.string(), "source.pcap.rate=0"}), {}, dir / "pceslamd.log");
    CHECK(d.wait(30s) == 1);
    INFO(d.output());
    CHECK_THAT(d.output(), Catch::Contains("error") && Catch::Contains(where) && Catch::Contains("bytes are not read"));
    CHECK_THAT(d.output(), Catch::Contains("stopped: finished: 2"));  // what was before it is processed: 20-odd sweeps
  }
  const auto run = pceslam::test::run_command(kRun + " --input pcap:" + bad.string() + " --out " + (dir / "run.tum").string() + " --quiet");
  INFO(run.out);
  CHECK(run.status == 1);
  CHECK_THAT(run.out, Catch::Contains(where));
  CHECK(read_tum(dir / "run.tum").rows.size() > 15);  // the sweeps before the damage are written
  const auto decode = pceslam::test::run_command(PCESLAM_BINARY_DIR "/tools/decode/pceslam-decode " + bad.string());
  INFO(decode.out);
  CHECK(decode.status == 1);
  CHECK_THAT(decode.out, Catch::Contains("error") && Catch::Contains(where));
}

TEST_CASE("pceslamd behind its input goes on with the newest sweep: no burst of stale poses, the dropped ones counted",
          "[daemon][integration][load]") {
  const fs::path dir = pceslam::test::scratch_dir("daemon-behind");
  // Every sweep takes 250 ms longer: 4 sweeps/s against the capture's 20 (a VLP-16 at 1200 rpm).
  LiveDaemon live(dir, {"source.udp.max_waiting_sweeps=1"}, {"PCESLAMD_FAULT_SLOW_MS=250"});
  REQUIRE(live.ready);
  Child& d = live.child;
  const std::uint16_t data = live.data, position = live.position;
  Child echo({kEcho, "--domain", domain(), "--interface", "lo", "--topic", "pose", "--count", "1000", "--timeout", "25"}, {},
             dir / "echo.log");
  std::this_thread::sleep_for(1500ms);
  const auto replay = pceslam::test::run_command(kReplay + " " + capture().string() + " --to 127.0.0.1 --data-port " + std::to_string(data) +
                                                 " --position-port " + std::to_string(position) + " 2>&1");
  REQUIRE(replay.status == 0);
  std::this_thread::sleep_for(2s);  // what was taken is finished
  d.signal(SIGTERM);
  CHECK(d.wait(10s) == 0);
  echo.signal(SIGTERM);
  echo.wait(5s);
  const std::string log = d.output();
  INFO(log);
  std::smatch m;
  REQUIRE(std::regex_search(log, m, std::regex(R"(stopped: \w+: (\d+) sweeps, .* latency p50 ([0-9.]+) ms p99 ([0-9.]+) ms, drops .*sweep_behind=(\d+))")));
  const auto done = std::stoull(m[1]), behind = std::stoull(m[4]);
  const double p99 = std::stod(m[3]);
  // 49 full sweeps in 2.5 s: about 10 taken, the others dropped for newer ones.
  CHECK(done + behind >= 45);
  CHECK(behind >= 30);
  CHECK(done >= 8);
  // A pose comes within two sweeps' work of its sweep's end (with 16 sweeps queued: 4 s).
  CHECK(p99 < 900.0);
  // The subscriber got a pose for every sweep taken, each of a later sweep than the one before.
  std::ifstream in(dir / "echo.log");
  std::vector<long long> index;
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("sweep=", 0) == 0) index.push_back(std::stoll(line.substr(6)));
  }
  CHECK(index.size() == done);
  for (std::size_t i = 1; i < index.size(); ++i) CHECK(index[i] > index[i - 1]);
}
