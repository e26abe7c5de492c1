#pragma once
/// pceslamd's log: stderr (journald style under systemd, human-readable by hand) and an
/// optional rotating file that SIGHUP reopens.
#include <memory>
#include <spdlog/spdlog.h>

#include "pceslam/daemon/config.hpp"

namespace pceslam::daemon {

class Log {
 public:
  /// Journald style when $JOURNAL_STREAM is set (stderr is the journal): no timestamps of our
  /// own, a "<N>" syslog priority prefix per line (sd-daemon(3)). Throws std::runtime_error when
  /// the log file cannot be opened.
  explicit Log(const LoggingConfig& config);
  [[nodiscard]] spdlog::logger& logger() noexcept { return *logger_; }
  [[nodiscard]] std::shared_ptr<spdlog::logger> shared() const { return logger_; }
  /// Closes and opens the log file again (after logrotate moved it); when it cannot, says so on
  /// the sinks still open and goes on with them.
  void reopen();
  [[nodiscard]] bool journal() const noexcept { return journal_; }

 private:
  LoggingConfig config_;
  bool journal_ = false;
  std::shared_ptr<spdlog::logger> logger_;
  std::shared_ptr<class FileSinkHolder> file_;
};

}  // namespace pceslam::daemon
