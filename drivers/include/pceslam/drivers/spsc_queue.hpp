#pragma once
/// Bounded lock-free single-producer single-consumer queue with an overflow policy.
#include <atomic>
#include <chrono>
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
    if (q_.push(v)) return true;
    if (policy_ == OverflowPolicy::drop_newest) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    for (int spins = 0; !stop.stop_requested(); ++spins) {
      if (q_.push(v)) return true;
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

  /// Consumer side; waits up to `timeout` for an element.
  bool pop_wait(T& out, std::chrono::milliseconds timeout, std::stop_token stop = {}) {
    const auto until = std::chrono::steady_clock::now() + timeout;
    for (int spins = 0;; ++spins) {
      if (pop(out)) return true;
      if (stop.stop_requested() || std::chrono::steady_clock::now() >= until) return false;
      if (spins < 64) {
        std::this_thread::yield();
      } else {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
    }
  }

  [[nodiscard]] std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }
  [[nodiscard]] std::size_t size() const noexcept { return q_.read_available(); }
  [[nodiscard]] OverflowPolicy policy() const noexcept { return policy_; }

 private:
  boost::lockfree::spsc_queue<T> q_;
  OverflowPolicy policy_;
  std::atomic<std::uint64_t> dropped_{0};
};

}  // namespace pceslam::drivers
