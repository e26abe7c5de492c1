#pragma once
/// What pceslamd writes to DDS, each on a thread of its own: the poses with their fixes and
/// transforms, and the status once a second (publish_poses); the map's tiles and cloud
/// (publish_map), so that a big tile never delays a pose. A DDS call that fails is counted and
/// logged, never fatal (DdsGuard).
#include <atomic>
#include <chrono>
#include <cstdint>
#include <exception>
#include <functional>
#include <string>

#include <spdlog/logger.h>

#include "pceslam/daemon/config.hpp"
#include "pceslam/daemon/map_service.hpp"
#include "pceslam/drivers/spsc_queue.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::daemon {

/// Runs DDS calls for one thread: a failure is counted (`failures`, the status's
/// dds_write_failed) and logged at most once a second, never fatal.
class DdsGuard {
 public:
  DdsGuard(spdlog::logger& log, std::atomic<std::uint64_t>& failures) : log_(log), failures_(failures) {}
  /// True when the call succeeded.
  template <typename Call>
  bool operator()(Call&& call) {
    try {
      call();
      return true;
    } catch (const std::exception& e) {
      failures_.fetch_add(1);
      if (std::chrono::steady_clock::now() - last_log_ > std::chrono::seconds(1)) {
        log_.error("dds: {} ({} failed writes so far)", e.what(), failures_.load());
        last_log_ = std::chrono::steady_clock::now();
      }
      return false;
    }
  }

 private:
  spdlog::logger& log_;
  std::atomic<std::uint64_t>& failures_;
  std::chrono::steady_clock::time_point last_log_ = std::chrono::steady_clock::now() - std::chrono::seconds(2);
};

/// The pipeline's output to the pose publisher.
struct PoseQueues {
  drivers::SpscQueue<transport::PoseSample> poses{256, drivers::OverflowPolicy::drop_newest};
  drivers::SpscQueue<transport::FixSample> fixes{256, drivers::OverflowPolicy::drop_newest};           ///< rt/pceslam/fix, beside the poses
  drivers::SpscQueue<transport::TransformSample> tf{256, drivers::OverflowPolicy::drop_newest};        ///< rt/tf: map -> odom -> the vehicle
};

/// Publishes `mount` once on rt/tf_static, then every pose, fix and transform as they come
/// (each pose also appended to map.trajectory_tum when set) and `status()` once a second, until
/// `done` is set and the queues are empty; then the final status. `published` counts the poses
/// written.
void publish_poses(PoseQueues& queues, transport::Publisher& publisher, const MapConfig& map, const transport::TransformSample& mount,
                   const std::function<transport::StatusSample()>& status, const std::atomic<bool>& done,
                   std::atomic<std::uint64_t>& published, DdsGuard& guarded, spdlog::logger& log);

/// Publishes the changed tiles every map.publish_period_s (map.publish_tiles) and the cloud of
/// the tiles in RAM every map.cloud_period_s (in `cloud_frame`), until `flushed` (the last tiles
/// are handed over: published once more, then it returns). A new subscriber gets the tiles not
/// in RAM written again, 100 at a time.
void publish_map(const MapConfig& map, const std::string& cloud_frame, MapService& service, transport::MapPublisher& publisher,
                 const std::atomic<bool>& flushed, DdsGuard& guarded, spdlog::logger& log);

}  // namespace pceslam::daemon
