// The status's recent window: latency and rate of the last seconds, not of the last 1,000 sweeps.
#include <catch2/catch.hpp>

#include "pceslam/daemon/status_window.hpp"

using pceslam::daemon::StatusWindow;
using namespace std::chrono_literals;

TEST_CASE("the status reports the latency of the last 10 s: an overload is forgotten once it is over", "[daemon][status]") {
  StatusWindow w;
  const auto t0 = StatusWindow::Clock::time_point{} + 1000s;
  // 60 s of overload at 750 ms, then 10 Hz at 8 ms.
  for (int i = 0; i < 600; ++i) w.add(750.0, t0 + i * 100ms);
  const auto end = t0 + 60s;
  CHECK(w.summary(end, 70s).latency_p50_ms == 750.0);
  for (int i = 1; i <= 150; ++i) w.add(i == 140 || i == 141 ? 20.0 : 8.0, end + i * 100ms);
  const auto s = w.summary(end + 15050ms, 75s);
  CHECK(s.latency_p50_ms == 8.0);
  CHECK(s.latency_p99_ms == 20.0);  // the two slow sweeps of the window's 100 are its p99
  CHECK(s.sweeps == 100);
  CHECK(s.sweeps_per_s == Approx(10.0));
  SECTION("a sensor that stops keeps its last latency and its rate goes to zero") {
    const auto later = w.summary(end + 60s, 120s);
    CHECK(later.sweeps == 1);
    CHECK(later.latency_p50_ms == 8.0);
    CHECK(later.sweeps_per_s == 0.0);
  }
}

TEST_CASE("the rate over a daemon younger than its window counts from the start", "[daemon][status]") {
  StatusWindow w;
  const auto t0 = StatusWindow::Clock::time_point{} + 1000s;
  for (int i = 0; i < 20; ++i) w.add(5.0, t0 + i * 100ms);
  CHECK(w.summary(t0 + 2s, 2s).sweeps_per_s == Approx(10.0));
  CHECK(StatusWindow().summary(t0, 1s).latency_p99_ms == 0.0);
  CHECK(pceslam::daemon::quantile({3, 1, 2}, 0.5) == 2.0);
}
