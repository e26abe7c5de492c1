#include <catch2/catch.hpp>

#include "pceslam/drivers/time_resolver.hpp"

using namespace pceslam::drivers;

namespace {
constexpr std::int64_t kHour0 = 1'437'685'200LL * 1'000'000'000LL;  // 2015-07-23 21:00:00 UTC
constexpr std::int64_t kSec = 1'000'000'000LL;
}  // namespace

TEST_CASE("The hour comes from the host clock within +-30 minutes", "[time]") {
  TimeResolver r;
  // Host clock 10 min into the hour, stamp 9 min 59 s: same hour.
  CHECK(r.resolve(599'000'000U, kHour0 + 600 * kSec) == kHour0 + 599 * kSec);
  // Host clock 2 min past the hour, stamp 59 min: the previous hour.
  CHECK(r.resolve(3'540'000'000U, kHour0 + 120 * kSec) == kHour0 - 60 * kSec);
}

TEST_CASE("Time stays monotonic across the hour rollover", "[time]") {
  TimeResolver r;
  std::int64_t host = kHour0 - 2 * kSec;  // host clock frozen: only the first packet uses it
  std::int64_t prev = 0;
  for (std::uint32_t us = 3'598'000'000U; us < 3'600'000'000U; us += 1327) {
    const auto t = r.resolve(us, host);
    r.accept(t);
    CHECK(t > prev);
    prev = t;
  }
  for (std::uint32_t us = 0; us < 2'000'000U; us += 1327) {
    const auto t = r.resolve(us, host);
    r.accept(t);
    REQUIRE(t > prev);
    prev = t;
  }
  CHECK(prev > kHour0);
  CHECK(prev < kHour0 + 2 * kSec);
}

TEST_CASE("A GPS fix fixes a host clock that is hours off", "[time]") {
  TimeResolver r;
  const std::int64_t wrong_host = kHour0 + 3 * 3600 * kSec;
  r.accept(r.resolve(100'000'000U, wrong_host));
  CHECK(r.resolve(101'000'000U, wrong_host) == wrong_host + 101 * kSec);
  // The position packet at stamp 100.5 s carries UTC 21:01:40.
  CHECK(r.anchor_gps(100'500'000U, kHour0 + 100 * kSec));
  CHECK(r.gps_anchored());
  CHECK(r.resolve(102'000'000U, wrong_host) == kHour0 + 102 * kSec);
}
