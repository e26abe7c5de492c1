#pragma once
/// The systemd notification protocol (sd_notify): READY, STATUS, WATCHDOG, STOPPING,
/// EXTEND_TIMEOUT_USEC.
#include <atomic>
#include <chrono>
#include <optional>
#include <string>
#include <thread>

namespace pceslam::daemon {

/// Talks to the service manager through $NOTIFY_SOCKET; does nothing when it is not set (run by
/// hand). Thread-safe: the pipeline thread pings the watchdog while the main thread reports.
class Notifier {
 public:
  Notifier();
  [[nodiscard]] bool enabled() const noexcept { return enabled_; }
  /// The watchdog interval systemd expects pings within ($WATCHDOG_USEC); zero when off.
  [[nodiscard]] std::chrono::microseconds watchdog_interval() const noexcept { return watchdog_; }
  void ready(const std::string& status);
  void status(const std::string& status);
  void stopping();
  /// EXTEND_TIMEOUT_USEC: work that goes on (the map moved at the stop) asks for `more` beyond
  /// the current state's timeout (TimeoutStopSec); sent again while it makes progress.
  void extend_timeout(std::chrono::microseconds more);
  /// WATCHDOG=1, at most once per quarter interval (calls in between are dropped).
  void watchdog();
  /// Pings actually sent (for the status line and tests).
  [[nodiscard]] std::uint64_t watchdog_pings() const noexcept { return pings_.load(); }

 private:
  void send(const std::string& message);
  bool enabled_ = false;
  std::chrono::microseconds watchdog_{0};
  std::atomic<std::int64_t> last_ping_ns_{0};
  std::atomic<std::uint64_t> pings_{0};
};

/// A thread that pings `notifier`'s watchdog every 500 ms, for at most a minute, until it is
/// destroyed: for work that is long but not a stall (the first sweep's search in a stored map).
/// None when the watchdog is off.
[[nodiscard]] std::optional<std::jthread> watchdog_pinger(Notifier& notifier);

/// A thread that, until it is destroyed and for at most `limit`, asks the service manager every
/// 2 s for 10 s more than the current state's timeout (EXTEND_TIMEOUT_USEC) and pings the
/// watchdog: for work at the stop that may take longer than TimeoutStopSec (the back end's last
/// solve and the map moved to it: 1.2 s for a 5 km drive, BENCHMARK "Localisation in the
/// loop-closed map"); `limit` bounds what a hang in it can hold the stop up. None when no
/// service manager listens.
[[nodiscard]] std::optional<std::jthread> timeout_extender(Notifier& notifier, std::chrono::seconds limit);

}  // namespace pceslam::daemon
