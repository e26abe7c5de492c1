#include "helpers.hpp"

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace pceslam::test::transport {

namespace tr = pceslam::transport;

tr::DdsConfig loopback_config(const std::string& name) {
  static std::atomic<int> counter{0};
  tr::DdsConfig cfg;
  cfg.domain_id = 1 + static_cast<std::uint32_t>(getpid()) % 230;
  cfg.partition = "pceslam-test-" + name + "-" + std::to_string(getpid()) + "-" + std::to_string(counter++);
  cfg.network_interface = "lo";
  return cfg;
}

tr::PoseSample test_pose(std::uint64_t sweep) {
  tr::PoseSample p;
  const double k = static_cast<double>(sweep);
  p.stamp_ns = 1'700'000'000'000'000'000 + static_cast<std::int64_t>(sweep) * 100'000'000 + 123;
  p.sweep = sweep;
  p.position = {0.5 * k, -0.25 * k, 1.5 + 1e-6 * k};
  const double yaw = 0.01 * k;
  p.orientation = {0.0, 0.0, std::sin(yaw / 2), std::cos(yaw / 2)};
  for (std::size_t i = 0; i < p.covariance.size(); ++i) p.covariance[i] = static_cast<double>(i) + 0.001 * k;
  p.linear_velocity = {5.0, 0.1 * k, -0.2};
  p.angular_velocity = {0.01, -0.02, 0.03 * k};
  p.flags = tr::pose_flags::converged | (sweep % 2 == 0 ? tr::pose_flags::gps : 0U);
  return p;
}

tr::StatusSample test_status(std::uint64_t n) {
  tr::StatusSample s;
  s.stamp_ns = 1'700'000'000'000'000'000 + static_cast<std::int64_t>(n) * 1'000'000'000 + 7;
  s.uptime_s = static_cast<double>(n);
  s.sweeps = 10 * n;
  s.sweeps_per_s = 9.75;
  s.latency_p50_ms = 12.5;
  s.latency_p99_ms = 31.25;
  s.drops = {{"queue_full", n}, {"bad_packet", 2 * n + 1}};
  s.sensor_model = "vlp16";
  s.return_mode = "strongest";
  s.rpm = 600.5;
  s.gps_state = "locked";
  s.satellites = 9;
  s.state = "running " + std::to_string(n);
  s.map_state = "not_saving";
  s.map_unsaved_tiles = 3 * n;
  s.shared_memory = true;
  return s;
}

tr::MapTileSample test_tile(std::int32_t x, std::int32_t y, std::uint64_t version) {
  tr::MapTileSample t;
  t.x = x;
  t.y = y;
  t.version = version;
  const auto k = static_cast<std::uint32_t>(std::abs(x) * 7 + std::abs(y) * 3) + static_cast<std::uint32_t>(version);
  t.stamp_ns = 1'700'000'000'000'000'000 + static_cast<std::int64_t>(version) * 1'000'000'000 + x * 1000 + y;
  t.tile_m = 50.0;
  t.quantum_m = 0.01;
  t.z_base = -150 + x - y;
  const std::uint32_t n = 5 + k % 40;
  for (std::uint32_t i = 0; i < n; ++i) {
    // x and y within the tile's 5000 quanta, z up to 65535 (655 m above z_base).
    t.xyz.push_back(static_cast<std::uint16_t>((i * 37 + k) % 5000));
    t.xyz.push_back(static_cast<std::uint16_t>((i * 91 + 3 * k) % 5000));
    t.xyz.push_back(static_cast<std::uint16_t>((i * 1013 + k) % 65536));
    t.intensity.push_back(static_cast<std::uint8_t>((i * 7 + k) % 256));
  }
  return t;
}

tr::MapCloudSample test_cloud(std::size_t n, std::uint64_t seed) {
  tr::MapCloudSample c;
  c.stamp_ns = 1'700'000'000'000'000'000 + static_cast<std::int64_t>(seed) * 100'000'000 + 321;
  c.frame_id = "map";
  for (std::size_t i = 0; i < n; ++i) {
    const auto f = static_cast<float>(i) + 0.001f * static_cast<float>(seed);
    c.points.push_back({0.5f * f, -0.25f * f - 1000.0f, 1e-3f * f});
    c.intensity.push_back(static_cast<float>((i * 13 + seed) % 256));
  }
  return c;
}

bool wait_until_matched(tr::Publisher& pub, tr::Subscriber& sub, std::chrono::seconds patience) {
  const auto deadline = std::chrono::steady_clock::now() + patience;
  tr::PoseSample warmup = test_pose(0), got;
  bool matched = false;
  while (!matched && std::chrono::steady_clock::now() < deadline) {
    pub.publish(warmup);
    matched = sub.take(got, std::chrono::milliseconds(100));
  }
  while (matched && sub.take(got, std::chrono::milliseconds(300))) {
  }
  return matched;
}

std::vector<std::string> read_lines(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

std::string find_in_path(const std::string& program) {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path != nullptr ? path : "/usr/bin:/bin");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const auto candidate = std::filesystem::path(dir) / program;
    if (access(candidate.c_str(), X_OK) == 0) return candidate.string();
  }
  return {};
}

}  // namespace pceslam::test::transport
