#include "pceslam/daemon/publishing.hpp"

#include <fstream>
#include <thread>

#include "pceslam/drivers/tum.hpp"
#include "pceslam/drivers/udp_source.hpp"

namespace pceslam::daemon {

namespace tr = pceslam::transport;
using Clock = std::chrono::steady_clock;

void publish_poses(PoseQueues& queues, tr::Publisher& publisher, const MapConfig& map, const tr::TransformSample& mount,
                   const std::function<tr::StatusSample()>& status, const std::atomic<bool>& done, std::atomic<std::uint64_t>& published,
                   DdsGuard& guarded, spdlog::logger& log) {
  std::ofstream tum;
  if (!map.trajectory_tum.empty()) {
    tum.open(map.trajectory_tum, std::ios::app);
    if (!tum) log.error("cannot open {} for the trajectory", map.trajectory_tum.string());
  }
  // The sensor on the vehicle, once (rt/tf_static is TRANSIENT_LOCAL: late subscribers get it).
  guarded([&] { publisher.publish(mount, true); });
  auto next_status = Clock::now();
  for (;;) {
    tr::PoseSample p;
    const bool got = queues.poses.pop_wait(p, std::chrono::milliseconds(50));
    if (got) {
      if (guarded([&] { publisher.publish(p); })) published.fetch_add(1);
      if (tum) tum << drivers::tum_line(p.stamp_ns, p.position, p.orientation);
    }
    for (tr::FixSample f; queues.fixes.pop_wait(f, std::chrono::milliseconds(0));) guarded([&] { publisher.publish(f); });
    for (tr::TransformSample t; queues.tf.pop_wait(t, std::chrono::milliseconds(0));) guarded([&] { publisher.publish(t, false); });
    // Status once a second, however fast the poses come.
    if (Clock::now() >= next_status) {
      guarded([&] { publisher.publish(status()); });
      next_status += std::chrono::seconds(1);
      if (next_status < Clock::now()) next_status = Clock::now() + std::chrono::seconds(1);
    }
    if (!got && done.load() && queues.poses.size() == 0 && queues.fixes.size() == 0 && queues.tf.size() == 0) break;
  }
  guarded([&] { publisher.publish(status()); });  // the final counters
  if (tum) tum.flush();
}

namespace {

tr::MapTileSample tile_sample(const pipeline::Tile& tile, double tile_m) {
  const pipeline::QuantisedTile q = pipeline::quantise(tile, tile_m);
  tr::MapTileSample m;
  m.x = q.key.x;
  m.y = q.key.y;
  m.version = q.version;
  m.stamp_ns = drivers::realtime_ns();
  m.tile_m = q.tile_m;
  m.quantum_m = pipeline::kTileQuantum_m;
  m.z_base = q.z_base;
  m.xyz = q.xyz;
  m.intensity = q.intensity;
  return m;
}

}  // namespace

void publish_map(const MapConfig& map, const std::string& cloud_frame, MapService& service, tr::MapPublisher& publisher,
                 const std::atomic<bool>& flushed, DdsGuard& guarded, spdlog::logger& log) {
  using Seconds = std::chrono::duration<double>;
  const auto tile_period = std::chrono::duration_cast<Clock::duration>(Seconds(map.publish_period_s));
  const auto cloud_period = std::chrono::duration_cast<Clock::duration>(Seconds(map.cloud_period_s));
  auto next_tiles = Clock::now(), next_cloud = Clock::now() + cloud_period;
  std::uint64_t tiles_published = 0, readers = 0;
  std::size_t again_left = 0;
  auto publish_tiles = [&] {
    // A new subscriber has the tiles in RAM from the writer's history; the others are written
    // again for it, 100 at a time, each batch acknowledged before the next (bounded memory).
    std::uint64_t now = readers;
    guarded([&] { now = publisher.readers_matched(); });
    if (now > readers) {
      readers = now;
      again_left = service.republish();
      log.info("map: a subscriber joined pceslam/map_tile; {} tiles not in RAM are written again for it", again_left);
    }
    const auto next = service.take_for_publishing(100);
    again_left = next.again_left;
    for (const auto& t : next.write) {
      if (guarded([&] { publisher.publish(tile_sample(*t, service.info().tile_m)); })) ++tiles_published;
    }
    for (const auto& k : next.unregister) guarded([&] { publisher.unregister(k.x, k.y); });
    // Until the readers have them, unregistered tiles stay in the writer's history.
    bool acked = true;
    if (!next.unregister.empty()) guarded([&] { acked = publisher.wait_for_acks(std::chrono::seconds(2)); });
    if (!acked) log.debug("map: pceslam/map_tile readers slow to acknowledge");
  };
  for (;;) {
    const bool last = flushed.load();
    if (map.publish_tiles && (last || again_left > 0 || Clock::now() >= next_tiles)) {
      publish_tiles();
      next_tiles = Clock::now() + tile_period;
    }
    if (map.cloud_period_s > 0 && Clock::now() >= next_cloud) {
      tr::MapCloudSample c;
      c.stamp_ns = drivers::realtime_ns();
      c.frame_id = cloud_frame;
      for (const auto& t : service.in_ram()) {
        for (std::size_t i = 0; i < t->size(); ++i) {
          c.points.push_back({t->points[i].x(), t->points[i].y(), t->points[i].z()});
          c.intensity.push_back(static_cast<float>(t->intensity[i]));
        }
      }
      guarded([&] { publisher.publish(c); });
      next_cloud = Clock::now() + cloud_period;
    }
    if (last) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  log.debug("map: {} tile samples published", tiles_published);
}

}  // namespace pceslam::daemon
