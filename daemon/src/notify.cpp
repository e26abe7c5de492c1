#include "pceslam/daemon/notify.hpp"

#include <systemd/sd-daemon.h>

#include <condition_variable>
#include <cstdlib>
#include <mutex>

namespace pceslam::daemon {

namespace {
std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

Notifier::Notifier() {
  const char* socket = std::getenv("NOTIFY_SOCKET");
  enabled_ = socket != nullptr && socket[0] != '\0';
  std::uint64_t usec = 0;
  // 0 = unset_environment: children (none) would not see it anyway; keep it for restarts.
  if (sd_watchdog_enabled(0, &usec) > 0) watchdog_ = std::chrono::microseconds(static_cast<std::int64_t>(usec));
}

void Notifier::send(const std::string& message) {
  if (enabled_) sd_notify(0, message.c_str());
}

void Notifier::ready(const std::string& status) { send("READY=1\nSTATUS=" + status); }

void Notifier::status(const std::string& status) { send("STATUS=" + status); }

void Notifier::stopping() { send("STOPPING=1"); }

void Notifier::extend_timeout(std::chrono::microseconds more) { send("EXTEND_TIMEOUT_USEC=" + std::to_string(more.count())); }

void Notifier::watchdog() {
  if (!enabled_ || watchdog_.count() == 0) return;
  const std::int64_t now = steady_ns();
  const std::int64_t quarter = watchdog_.count() * 1000 / 4;
  std::int64_t last = last_ping_ns_.load();
  // Rate limit: one thread wins the slot, the others skip.
  if (last != 0 && now - last < quarter) return;
  if (!last_ping_ns_.compare_exchange_strong(last, now)) return;
  send("WATCHDOG=1");
  pings_.fetch_add(1);
}

std::optional<std::jthread> watchdog_pinger(Notifier& notifier) {
  if (notifier.watchdog_interval().count() == 0) return std::nullopt;
  return std::jthread([&notifier](std::stop_token st) {
    std::mutex m;
    std::condition_variable_any cv;
    std::unique_lock lock(m);
    const auto until = std::chrono::steady_clock::now() + std::chrono::minutes(1);
    while (!st.stop_requested() && std::chrono::steady_clock::now() < until) {
      notifier.watchdog();
      cv.wait_for(lock, st, std::chrono::milliseconds(500), [] { return false; });  // woken by the stop
    }
  });
}

std::optional<std::jthread> timeout_extender(Notifier& notifier, std::chrono::seconds limit) {
  if (!notifier.enabled()) return std::nullopt;
  return std::jthread([&notifier, limit](std::stop_token st) {
    std::mutex m;
    std::condition_variable_any cv;
    std::unique_lock lock(m);
    const auto until = std::chrono::steady_clock::now() + limit;
    while (!st.stop_requested() && std::chrono::steady_clock::now() < until) {
      notifier.extend_timeout(std::chrono::seconds(10));
      notifier.watchdog();
      cv.wait_for(lock, st, std::chrono::seconds(2), [] { return false; });  // woken by the stop
    }
  });
}

}  // namespace pceslam::daemon
