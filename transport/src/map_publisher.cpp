// MapPublisher: a participant of its own with shared memory off, two writers: pceslam/map_tile
// (keyed tiles for pceslam's own subscribers) and rt/pceslam/map (ROS 2 PointCloud2 for RViz).
#include "convert.hpp"
#include "participant.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::transport {

struct MapPublisher::Impl {
  // network_only: with iceoryx on, Cyclone 0.10.2 puts these variable-size samples into shared
  // memory too (serialised; TRANSIENT_LOCAL with KEEP_LAST 1 qualifies). Seen here: a 280 kB
  // tile, more than config/roudi.toml's largest chunk, made iceoryx abort the whole process
  // (MEPOO__MEMPOOL_GETCHUNK_CHUNK_IS_TOO_LARGE). In a domain of their own, with shared memory
  // off, the map writers use UDP while the pose writers keep shared memory.
  explicit Impl(const DdsConfig& cfg) : participant(cfg, true) {
    const dds_entity_t publisher = participant.create_publisher();
    tile = participant.create_writer(publisher, Topic::map_tile, pceslam_msg_MapTile_desc);
    cloud = participant.create_writer(publisher, Topic::map_cloud, sensor_msgs_msg_dds__PointCloud2__desc);
  }

  detail::Participant participant;
  dds_entity_t tile = 0, cloud = 0;
  detail::CloudMsg cloud_msg;  ///< kept: its data buffer is reused from one cloud to the next
};

MapPublisher::MapPublisher(const DdsConfig& cfg) : impl_(std::make_unique<Impl>(cfg)) {}
MapPublisher::~MapPublisher() = default;

void MapPublisher::publish(const MapTileSample& tile) {
  const pceslam_msg_MapTile msg = detail::to_tile_msg(tile);
  detail::check(dds_write(impl_->tile, &msg),
                "cannot write pceslam/map_tile (" + std::to_string(tile.x) + ", " + std::to_string(tile.y) + ")");
}

void MapPublisher::publish(const MapCloudSample& cloud) {
  detail::to_cloud_msg(cloud, impl_->cloud_msg);
  detail::check(dds_write(impl_->cloud, &impl_->cloud_msg.msg), "cannot write rt/pceslam/map");
}

void MapPublisher::unregister(std::int32_t x, std::int32_t y) {
  pceslam_msg_MapTile key{};  // only the key fields are read
  key.x = x;
  key.y = y;
  detail::check(dds_unregister_instance(impl_->tile, &key),
                "cannot unregister pceslam/map_tile (" + std::to_string(x) + ", " + std::to_string(y) + ")");
}

std::uint64_t MapPublisher::readers_matched() const {
  dds_publication_matched_status_t st{};
  detail::check(dds_get_publication_matched_status(impl_->tile, &st), "cannot read pceslam/map_tile's matched readers");
  return st.total_count;
}

bool MapPublisher::wait_for_acks(std::chrono::milliseconds timeout) {
  const dds_return_t rc = dds_wait_for_acks(impl_->tile, DDS_MSECS(timeout.count()));
  if (rc == DDS_RETCODE_TIMEOUT) return false;
  detail::check(rc, "cannot wait for pceslam/map_tile's acknowledgements");
  return true;
}

const std::string& MapPublisher::warning() const noexcept { return impl_->participant.warning(); }

}  // namespace pceslam::transport
