#pragma once
/// What Daemon::run opens from the configuration, and what it says of each sweep and at the
/// end: the packet source, the map's settings, the per-sweep log lines and the back end's
/// last counts.
#include <cstddef>
#include <memory>
#include <string>

#include <spdlog/logger.h>

#include "pceslam/daemon/config.hpp"
#include "pceslam/daemon/map_service.hpp"
#include "pceslam/drivers/packet_source.hpp"
#include "pceslam/pipeline/backend.hpp"
#include "pceslam/pipeline/odometry.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::daemon {

/// The capture or the UDP sockets (logged with their ports); `name` says which, for the log.
/// Throws what the source throws (a port in use, an unreadable capture).
[[nodiscard]] std::unique_ptr<drivers::PacketSource> open_source(const SourceConfig& source, spdlog::logger& log, std::string& name);

/// The map service's settings: map.directory, or systemd's $STATE_DIRECTORY/map (the first
/// directory it names) when that is empty; read-only when localising; the pipeline's grid.
[[nodiscard]] MapServiceConfig map_service_config(const DaemonConfig& config);

/// The log lines of one sweep: the search that found the vehicle, a track lost (once),
/// restarted, found again, relocalised or bridged across a silence of source.silence_warn_s; a
/// sweep that took over half its period (`took_ms` of `period_ms`, `waiting` sweeps behind it),
/// stage by stage: a warning when over all of it.
void log_sweep(spdlog::logger& log, const pipeline::SweepResult& r, bool was_lost, double silence_warn_s, double took_ms, double period_ms,
               std::size_t waiting);

/// The back end's counts at the end: the fixes used and rejected by reason, the loops.
void log_backend(spdlog::logger& log, const pipeline::BackendStats& b);

}  // namespace pceslam::daemon
