// pceslam-bench jitter: how much the same work varies in time on this machine, paced as sweeps.
#include "jitter.hpp"

#include <tbb/parallel_reduce.h>
#include <tbb/blocked_range.h>
#include <tbb/task_arena.h>
#include <time.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>
#include <vector>

#include "pceslam/run/stage_log.hpp"

namespace pceslam::bench {
namespace {

using Clock = std::chrono::steady_clock;

double thread_cpu_ms() {
  timespec t{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) * 1e-6;
}

/// A fixed amount of floating-point work over a 512 KiB array (in cache, like a KD-tree's top):
/// `rounds` passes, split into blocks of passes so that TBB can share them.
double work(const std::vector<double>& data, std::size_t rounds) {
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, rounds, 1), 0.0,
      [&](const tbb::blocked_range<std::size_t>& r, double acc) {
        for (std::size_t k = r.begin(); k < r.end(); ++k) {
          const double off = static_cast<double>(k);
          for (const double v : data) acc += std::sqrt(v + off);
        }
        return acc;
      },
      [](double a, double b) { return a + b; });
}

}  // namespace

int bench_jitter(double work_ms, std::size_t periods, std::size_t threads) {
  std::vector<double> data(1U << 16U);
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<double>(i) * 1e-3;
  // Calibrate on one thread: rounds for about work_ms.
  std::size_t rounds = 0;
  tbb::task_arena one(1);
  one.execute([&] {
    std::vector<double> per_round;  // the median of 21 runs (the first ones are slow)
    for (int i = 0; i < 21; ++i) {
      const auto t0 = Clock::now();
      volatile double sink = work(data, 10);
      (void)sink;
      per_round.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count() / 10.0);
    }
    rounds = static_cast<std::size_t>(std::max(1.0, std::round(work_ms / pceslam::run::percentile(per_round, 0.5))));
  });
  std::printf("work_ms=%.1f\nperiods=%zu\nrounds=%zu\n", work_ms, periods, rounds);
  for (const std::size_t n : {std::size_t{1}, threads}) {
    tbb::task_arena arena(static_cast<int>(n));
    std::vector<double> wall, cpu;
    auto next = Clock::now();
    for (std::size_t k = 0; k < periods; ++k) {
      next += std::chrono::milliseconds(100);
      std::this_thread::sleep_until(next);
      const auto t0 = Clock::now();
      const double c0 = thread_cpu_ms();
      arena.execute([&] {
        volatile double sink = work(data, rounds);
        (void)sink;
      });
      wall.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      cpu.push_back(thread_cpu_ms() - c0);
    }
    const double p50 = pceslam::run::percentile(wall, 0.5), p99 = pceslam::run::percentile(wall, 0.99);
    std::printf("threads%zu_wall_p50_ms=%.2f\nthreads%zu_wall_p99_ms=%.2f\nthreads%zu_wall_max_ms=%.2f\nthreads%zu_p99_over_p50=%.2f\n", n, p50, n, p99,
                n, pceslam::run::percentile(wall, 1.0), n, p99 / p50);
    if (n == 1) std::printf("threads1_cpu_p50_ms=%.2f\nthreads1_cpu_p99_ms=%.2f\n", pceslam::run::percentile(cpu, 0.5), pceslam::run::percentile(cpu, 0.99));
    std::fflush(stdout);
    if (threads == 1) break;
  }
  return 0;
}

}  // namespace pceslam::bench
