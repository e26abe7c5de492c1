#include <catch2/catch.hpp>
#include <thread>

#include "pceslam/drivers/spsc_queue.hpp"

using namespace pceslam::drivers;

TEST_CASE("drop_newest rejects and counts when full", "[queue]") {
  SpscQueue<int> q(4, OverflowPolicy::drop_newest);
  for (int i = 0; i < 6; ++i) q.push(i);
  CHECK(q.dropped() == 2);
  int v = -1;
  for (int i = 0; i < 4; ++i) {
    REQUIRE(q.pop(v));
    CHECK(v == i);
  }
  CHECK_FALSE(q.pop(v));
}

TEST_CASE("block loses nothing across threads, in order", "[queue]") {
  SpscQueue<std::vector<int>> q(8, OverflowPolicy::block);
  constexpr int kN = 20000;
  std::jthread producer([&](std::stop_token st) {
    for (int i = 0; i < kN; ++i) q.push(std::vector<int>{i, -i}, st);
  });
  int expect = 0;
  std::vector<int> v;
  while (expect < kN) {
    if (!q.pop_wait(v, std::chrono::milliseconds(1000))) break;
    REQUIRE(v.size() == 2);
    REQUIRE(v[0] == expect);
    ++expect;
  }
  CHECK(expect == kN);
  CHECK(q.dropped() == 0);
}

TEST_CASE("block gives up when stop is requested", "[queue]") {
  SpscQueue<int> q(1, OverflowPolicy::block);
  q.push(1);
  std::stop_source stop;
  std::jthread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    stop.request_stop();
  });
  CHECK_FALSE(q.push(2, stop.get_token()));
  CHECK(q.dropped() == 1);
}
