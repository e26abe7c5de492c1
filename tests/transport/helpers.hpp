#pragma once
// Shared by the transport tests: isolated DDS settings, sample generators (child processes and
// the iceoryx lock: support/child.hpp).
#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

#include "pceslam/transport/dds.hpp"
#include "support/child.hpp"

namespace pceslam::test::transport {

using pceslam::test::Child;
using pceslam::test::IceoryxLock;

/// A config on loopback only, in a domain derived from the process id (1..230) and a partition
/// of its own (`name` + pid), so that concurrent test processes never see each other's data.
pceslam::transport::DdsConfig loopback_config(const std::string& name);

/// A pose with values derived from `sweep` (stamp with a nanosecond part, a rotation about z,
/// a covariance with distinct entries, velocities, flags), so that any field mixed up shows.
pceslam::transport::PoseSample test_pose(std::uint64_t sweep);
/// A status with distinct values and two drop counters, derived from `n`.
pceslam::transport::StatusSample test_status(std::uint64_t n);

/// A tile of key (x, y) whose point count, points, intensities, z_base and stamp all derive
/// from (x, y, version), so that a tile or version mixed up shows. tile_m 50, quantum 0.01.
pceslam::transport::MapTileSample test_tile(std::int32_t x, std::int32_t y, std::uint64_t version);
/// A cloud of n points with distinct coordinates and intensities derived from `seed`.
pceslam::transport::MapCloudSample test_cloud(std::size_t n, std::uint64_t seed);

/// Publishes `warmup` until `sub` receives a pose (discovery done); then drains what is queued.
/// False if nothing arrived within `patience`.
bool wait_until_matched(pceslam::transport::Publisher& pub, pceslam::transport::Subscriber& sub,
                        std::chrono::seconds patience = std::chrono::seconds(20));

/// The file's lines.
std::vector<std::string> read_lines(const std::filesystem::path& path);
/// Full path of `program` found in PATH; empty if none.
std::string find_in_path(const std::string& program);

}  // namespace pceslam::test::transport
