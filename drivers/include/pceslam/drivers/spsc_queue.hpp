#pragma once
/// Bounded lock-free single-producer single-consumer queue with an overflow policy.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <cstdint>
#include <stop_token>
#include <thread>
#include <utility>

#include <boost/lockfree/spsc_queue.hpp>

namespace pceslam::drivers {

/// What push() does when the queue is full.
enum class OverflowPolicy : std::uint8_t {
  drop_newest,  ///< reject the new element and count it (never stalls the producer: live input)
  block,        ///< wait until there is room or stop is requested (replay: lose nothing)
};

/// Boost.Lockfree's ring buffer plus a drop counter. One thread pushes, one pops.
template <class T>
class SpscQueue {
 public:
  SpscQueue(std::size_t capacity, OverflowPolicy policy) : q_(capacity), policy_(policy) {}
  SpscQueue(const SpscQueue&) = delete;
  SpscQueue& operator=(const SpscQueue&) = delete;

  /// Producer side. False when the element was dropped (full under drop_newest, or stopped).
  bool push(const T& v, std::stop_token stop = {}) {
    if (q_.push(v)) {
      wake();
      return true;
    }
    if (policy_ == OverflowPolicy::drop_newest) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    for (int spins = 0; !stop.stop_requested(); ++spins) {
      if (q_.push(v)) {
        wake();
        return true;
      }
      if (spins < 64) {
        std::this_thread::yield();
      } else {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
    }
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }

  /// Consumer side, non-blocking; moves the element out.
  bool pop(T& out) {
    return q_.consume_one([&out](T& v) { out = std::move(v); });
  }

  /// Consumer side; waits up to `timeout` for an element, asleep (not polling): the producer
  /// wakes it. Checks `stop` at least every 10 ms. A timeout of 0 is pop().
  bool pop_wait(T& out, std::chrono::milliseconds timeout, std::stop_token stop = {}) {
    if (pop(out)) return true;
    if (timeout.count() <= 0) return false;
    // A few yields first: an element about to come is taken without a sleep and a wake (a wake
    // costs this VM about half a millisecond a hop: no yields put 1.4 ms on pceslamd's median
    // pose latency). Eight, not 64: the yields were most of its kernel time at 10 Hz
    // (BENCHMARK.md "pceslamd's CPU at 10 Hz").
    for (int spins = 0; spins < 8; ++spins) {
      std::this_thread::yield();
      if (pop(out)) return true;
    }
    const auto until = std::chrono::steady_clock::now() + timeout;
    std::unique_lock lock(mutex_);
    // Announce the wait, then look again: a producer that pushed before seeing `waiting_` is
    // seen by this pop (the two fences order the flag against the queue's indices).
    waiting_.store(true, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_seq_cst);
    bool got = false;
    for (;;) {
      if (pop(out)) {
        got = true;
        break;
      }
      const auto now = std::chrono::steady_clock::now();
      if (stop.stop_requested() || now >= until) break;
      cv_.wait_until(lock, std::min(until, now + std::chrono::milliseconds(10)));
    }
    waiting_.store(false, std::memory_order_relaxed);
    return got;
  }

  [[nodiscard]] std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }
  [[nodiscard]] std::size_t size() const noexcept { return q_.read_available(); }
  [[nodiscard]] OverflowPolicy policy() const noexcept { return policy_; }

 private:
  /// Wakes a consumer asleep in pop_wait (cheap when none is).
  void wake() {
    std::atomic_thread_fence(std::memory_order_seq_cst);
    if (waiting_.load(std::memory_order_relaxed)) {
      const std::lock_guard lock(mutex_);
      cv_.notify_one();
    }
  }

  boost::lockfree::spsc_queue<T> q_;
  OverflowPolicy policy_;
  std::atomic<bool> waiting_{false};
  std::mutex mutex_;
  std::condition_variable cv_;
  std::atomic<std::uint64_t> dropped_{0};
};

}  // namespace pceslam::drivers
