#include "support/support.hpp"

#include <random>
#include <catch2/catch.hpp>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <thread>

#include "pceslam/drivers/packet_writer.hpp"
#include "pceslam/drivers/pcap_source.hpp"
#include "pceslam/store/tile_store.hpp"

namespace pceslam::test {

pipeline::Tile random_points(std::size_t n, float span, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-span, span), z(-3, 25);
  pipeline::Tile t;
  for (std::size_t i = 0; i < n; ++i) {
    t.points.emplace_back(u(rng), u(rng), z(rng));
    t.intensity.push_back(static_cast<std::uint8_t>(rng() % 256));
  }
  return t;
}

namespace drv = pceslam::drivers;

std::filesystem::path shared_data(const std::string& rel) { return std::filesystem::path(PCESLAM_SHARED_DATA) / rel; }

std::string sha256_file(const std::filesystem::path& path) {
  try {
    return pceslam::store::sha256_file(path);
  } catch (const std::runtime_error&) {
    return "missing";
  }
}

void require_pinned(const std::filesystem::path& path, const std::string& sha256) {
  INFO("capture " << path.string());
  REQUIRE(std::filesystem::exists(path));
  REQUIRE(sha256_file(path) == sha256);
}

std::vector<drv::Datagram> read_capture(const std::filesystem::path& path, drv::SourceStats* stats) {
  drv::PcapConfig c;
  c.path = path.string();
  drv::PcapSource src(c);
  std::vector<drv::Datagram> all;
  std::vector<drv::Datagram> batch(64);
  while (!src.at_end()) {
    const std::size_t n = src.read(batch);
    all.insert(all.end(), batch.begin(), batch.begin() + static_cast<std::ptrdiff_t>(n));
  }
  if (stats != nullptr) *stats = src.stats();
  return all;
}

Decoded decode_datagrams(const std::vector<drv::Datagram>& datagrams, const drv::AssemblerConfig& config) {
  Decoded d;
  drv::SweepAssembler a(
      config, [&](drv::Sweep&& s) { d.sweeps.push_back(std::move(s)); },
      [&](const drv::GpsFix& f) { d.fixes.push_back(f); });
  for (const auto& g : datagrams) {
    if (g.stream == drv::Stream::data) {
      a.push_data(g.payload(), g.receive_ns);
    } else if (g.stream == drv::Stream::position) {
      a.push_position(g.payload(), g.receive_ns);
    } else {
      a.count_drop(drv::DropReason::unknown_port);
    }
  }
  a.finish();
  d.stats = a.stats();
  return d;
}

Decoded decode_capture(const std::filesystem::path& path, const drv::AssemblerConfig& config) {
  drv::SourceStats source;
  const auto all = read_capture(path, &source);
  Decoded d = decode_datagrams(all, config);
  d.source = source;
  return d;
}

std::vector<drv::Datagram> synthetic_vlp16(std::size_t packets, double rpm, std::uint32_t first_stamp_us,
                                           std::uint16_t raw, double start_azimuth_deg) {
  std::vector<drv::Datagram> out(packets);
  const double period_us = 1327.104;
  const double cdeg_per_us = rpm * 36000.0 / 60e6;
  for (std::size_t k = 0; k < packets; ++k) {
    drv::DataPacketBuilder b(drv::ReturnMode::strongest, 0x22);
    const double t0 = static_cast<double>(k) * period_us;
    for (std::size_t blk = 0; blk < 12; ++blk) {
      const double az = std::fmod(start_azimuth_deg * 100.0 + (t0 + static_cast<double>(blk) * 110.592) * cdeg_per_us, 36000.0);
      b.set_azimuth(blk, static_cast<std::uint16_t>(std::lround(az) % 36000));
      for (std::size_t c = 0; c < 32; ++c) b.set_return(blk, c, raw, 50);
    }
    const auto stamp = static_cast<std::uint32_t>(
        std::fmod(static_cast<double>(first_stamp_us) + std::round(t0), 3600e6));
    b.set_stamp(stamp);
    drv::Datagram& d = out[k];
    std::copy(b.bytes().begin(), b.bytes().end(), d.bytes.begin());
    d.size = d.wire_size = drv::kDataPacketSize;
    d.dst_port = 2368;
    d.stream = drv::Stream::data;
    d.receive_ns = 1'700'000'000'000'000'000LL + static_cast<std::int64_t>(t0 * 1000.0);
  }
  return out;
}

CommandResult run_command(const std::string& command) {
  CommandResult r;
  FILE* p = popen((command + " 2>&1").c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  std::size_t n = 0;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int rc = pclose(p);
  r.status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  return r;
}

void send_datagrams(std::uint16_t port, std::size_t n, std::size_t size) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  REQUIRE(fd >= 0);
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(port);
  to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const std::vector<std::uint8_t> bytes(size, 0xAB);
  for (std::size_t i = 0; i < n; ++i) {
    // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): the sockets API
    ::sendto(fd, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
    if (i % 32 == 31) std::this_thread::sleep_for(std::chrono::microseconds(300));
  }
  ::close(fd);
}

std::filesystem::path scratch_dir(const std::string& name) {
  const auto dir = std::filesystem::path(PCESLAM_BINARY_DIR) / "test-scratch" / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

std::string read_text(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void overwrite_byte(const std::filesystem::path& file, std::streamoff at, char c) {
  std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
  REQUIRE(f);
  if (at < 0) {
    f.seekp(at, std::ios::end);
  } else {
    f.seekp(at);
  }
  f.put(c);
  REQUIRE(f);
}

std::filesystem::path copy_directory(const std::filesystem::path& from, const std::filesystem::path& to) {
  std::filesystem::remove_all(to);
  std::filesystem::copy(from, to, std::filesystem::copy_options::recursive);
  return to;
}

double rms(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x * x;
  return v.empty() ? 0.0 : std::sqrt(s / static_cast<double>(v.size()));
}

std::map<std::string, std::string> parse_summary(const std::string& out) {
  std::map<std::string, std::string> kv;
  std::istringstream in(out);
  std::string line;
  while (std::getline(in, line)) {
    const auto eq = line.find('=');
    if (eq == std::string::npos || eq == 0) continue;
    const std::string key = line.substr(0, eq);
    if (!std::all_of(key.begin(), key.end(), [](char c) { return (c >= 'a' && c <= 'z') || c == '_'; })) continue;
    kv[key] = line.substr(eq + 1);
  }
  return kv;
}

}  // namespace pceslam::test
