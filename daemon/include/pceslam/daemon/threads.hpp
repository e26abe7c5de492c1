#pragma once
/// pceslamd's threads and signals: each thread named, pinned and prioritised as configured, and
/// the signals only the main thread takes.
#include <csignal>

#include <spdlog/logger.h>

#include "pceslam/daemon/config.hpp"

namespace pceslam::daemon {

/// Names the calling thread, pins it and raises its priority as configured; a warning (logged)
/// when the kernel refuses, never a failure.
void setup_thread(const char* name, const ThreadConfig& t, spdlog::logger& log);

/// The signals Daemon::run takes: SIGTERM and SIGINT stop, SIGHUP reopens the log file.
[[nodiscard]] sigset_t daemon_signals();

/// Blocks daemon_signals() in the calling thread, so that every thread started after it
/// inherits the mask and only Daemon::run's sigtimedwait sees them. Call first in main().
void block_signals();

}  // namespace pceslam::daemon
