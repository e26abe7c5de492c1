#pragma once
#include <cstddef>
#include <string>
#include <vector>

namespace pceslam::bench {

struct LatencyOptions {
  std::string capture;
  double rate = 1.0;
  std::size_t reorder_window = 0;  ///< pceslamd's default
  std::vector<std::string> sets;  ///< KEY=VALUE for pceslamd
  std::string mode = "both";      ///< network, shm or both
  std::string roudi_config;       ///< iox-roudi -c this, when no RouDi runs
  unsigned load = 0;              ///< busy threads of the bench's own while it measures (a loaded PC)
};

/// End-to-end latency through a pceslamd child process on loopback, over network DDS and over
/// shared memory (with a RouDi started for it when none runs); prints key=value lines.
int bench_latency(const LatencyOptions& options);

}  // namespace pceslam::bench
