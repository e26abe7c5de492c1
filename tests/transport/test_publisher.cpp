// transport_test_publisher: publishes test poses (helpers.hpp test_pose, sweeps 1, 2, ...) until
// SIGTERM or --count, for tests that need the publisher in a process of its own (shared memory:
// stopping RouDi sends SIGTERM to every process registered with it, the test binary must not be one).
// Prints "shared_memory=0|1" and "warning=..." first. --tiles N also publishes test tiles
// (helpers.hpp test_tile, keys (0, 0) .. (N-1, 0), version 1) once, through a MapPublisher;
// tile (0, 0) grown to 40 000 points (280 kB: more than config/roudi.toml's largest chunk).
#include <CLI/CLI.hpp>

#include <csignal>
#include <iostream>
#include <optional>
#include <thread>

#include "helpers.hpp"

namespace {
volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Publish test poses for the transport tests"};
  pceslam::transport::DdsConfig cfg;
  std::uint64_t count = 1'000'000;
  int interval_ms = 20;
  std::int32_t tiles = 0;
  app.add_option("--domain", cfg.domain_id);
  app.add_option("--partition", cfg.partition);
  app.add_option("--interface", cfg.network_interface);
  app.add_flag("--shm", cfg.shared_memory);
  app.add_option("--count", count);
  app.add_option("--interval-ms", interval_ms);
  app.add_option("--tiles", tiles);
  CLI11_PARSE(app, argc, argv);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGINT, on_signal);
  try {
    pceslam::transport::Publisher pub(cfg);
    std::cout << "shared_memory=" << (pub.shared_memory() ? 1 : 0) << "\nwarning=" << pub.warning() << std::endl;
    std::optional<pceslam::transport::MapPublisher> map;
    if (tiles > 0) map.emplace(cfg);
    for (std::int32_t x = 0; x < tiles; ++x) {
      auto tile = pceslam::test::transport::test_tile(x, 0, 1);
      if (x == 0) {
        tile.xyz.resize(3 * 40'000, 7);
        tile.intensity.resize(40'000, 9);
      }
      map->publish(tile);
    }
    for (std::uint64_t sweep = 1; sweep <= count && g_stop == 0; ++sweep) {
      pub.publish(pceslam::test::transport::test_pose(sweep));
      std::this_thread::sleep_for(std::chrono::milliseconds(interval_ms));
    }
  } catch (const std::exception& e) {
    std::cout << "error=" << e.what() << std::endl;
    return 1;
  }
  return 0;
}
