#pragma once
/// What pceslam/status reports of the recent sweeps: their latency quantiles and rate, over a
/// window of time rather than of sweeps, so that the status says how the daemon is now (30 s
/// after an overload a window of the last 1,000 sweeps still read p50 752 ms).
#include <chrono>
#include <cstddef>
#include <deque>
#include <vector>

namespace pceslam::daemon {

class StatusWindow {
 public:
  using Clock = std::chrono::steady_clock;
  struct Summary {
    double latency_p50_ms = 0;
    double latency_p99_ms = 0;
    double sweeps_per_s = 0;
    std::size_t sweeps = 0;  ///< in the latency window
  };

  /// `latency_window`: the sweeps whose latency is reported (when none is that recent, the
  /// last one: a sensor that stopped keeps its last figure); `rate_window`: the sweep rate's.
  explicit StatusWindow(std::chrono::milliseconds latency_window = std::chrono::seconds(10),
                        std::chrono::milliseconds rate_window = std::chrono::seconds(5))
      : latency_window_(latency_window), rate_window_(rate_window) {}

  /// A sweep done at `at` with its latency (sweep end to pose published).
  void add(double latency_ms, Clock::time_point at);
  /// The figures at `now`; the rate over min(rate window, `uptime`) when the daemon is younger.
  [[nodiscard]] Summary summary(Clock::time_point now, std::chrono::duration<double> uptime) const;

 private:
  struct Sweep {
    double latency_ms;
    Clock::time_point at;
  };
  std::chrono::milliseconds latency_window_, rate_window_;
  std::deque<Sweep> sweeps_;  ///< the last max(latency, rate) window, and at least the last one
};

/// q-quantile (nearest rank) of a copy; 0 for none.
[[nodiscard]] double quantile(std::vector<double> v, double q);

}  // namespace pceslam::daemon
