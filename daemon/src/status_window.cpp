#include "pceslam/daemon/status_window.hpp"

#include <algorithm>
#include <vector>

namespace pceslam::daemon {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(std::clamp(q * static_cast<double>(v.size() - 1) + 0.5, 0.0, static_cast<double>(v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

void StatusWindow::add(double latency_ms, Clock::time_point at) {
  sweeps_.push_back({latency_ms, at});
  const auto keep = std::max(latency_window_, rate_window_);
  while (sweeps_.size() > 1 && sweeps_.front().at < at - keep) sweeps_.pop_front();
}

StatusWindow::Summary StatusWindow::summary(Clock::time_point now, std::chrono::duration<double> uptime) const {
  Summary s;
  std::vector<double> l;
  std::size_t recent = 0;
  const auto rate_from = now - rate_window_;
  for (const auto& w : sweeps_) {
    if (w.at >= now - latency_window_) l.push_back(w.latency_ms);
    if (w.at >= rate_from) ++recent;
  }
  if (l.empty() && !sweeps_.empty()) l.push_back(sweeps_.back().latency_ms);
  s.sweeps = l.size();
  s.latency_p50_ms = quantile(l, 0.5);
  s.latency_p99_ms = quantile(l, 0.99);
  const double window = std::min(std::chrono::duration<double>(rate_window_).count(), std::max(1e-3, uptime.count()));
  s.sweeps_per_s = static_cast<double>(recent) / window;
  return s;
}

}  // namespace pceslam::daemon
