#pragma once
/// pceslamd's wiring: source -> grabber and assembler threads -> pipeline thread -> publisher
/// thread -> DDS, and the main thread for signals, systemd and the status line.
#include <cstdint>
#include <memory>
#include <string>

#include "pceslam/daemon/config.hpp"
#include "pceslam/daemon/logging.hpp"
#include "pceslam/daemon/notify.hpp"

namespace pceslam::daemon {

/// Exit codes of pceslamd.
inline constexpr int kExitOk = 0;
/// The source or DDS could not be opened, or a capture could not be read to its end (a damaged
/// record in the middle: what was before it was processed, the rest is not).
inline constexpr int kExitStartFailed = 1;
inline constexpr int kExitBadConfig = 2;    ///< the configuration (file or --set) is wrong

/// Fault injection for tests, from the environment at start-up (logged as a warning when set):
/// PCESLAMD_FAULT_STALL_AFTER=N makes the pipeline thread stop taking sweeps after N sweeps, as
/// a hung pipeline would (it still ends on SIGTERM).
struct FaultInjection {
  std::uint64_t stall_after_sweeps = 0;  ///< 0: off
  /// PCESLAMD_FAULT_SLOW_MS=N: every sweep takes N ms longer, as on a PC another program loads.
  std::uint64_t slow_ms = 0;
  static FaultInjection from_environment();
};

class Daemon {
 public:
  Daemon(DaemonConfig config, Log& log, Notifier& notifier);
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  /// Opens the source and DDS (kExitStartFailed with a logged reason when it cannot), signals
  /// READY, runs until SIGTERM/SIGINT or the end of a capture that does not loop, saves what
  /// must be saved, and returns the exit code.
  int run();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pceslam::daemon
