#include "pceslam/daemon/startup.hpp"

#include <cmath>
#include <cstdlib>

#include "pceslam/drivers/pcap_source.hpp"
#include "pceslam/drivers/udp_source.hpp"

namespace pceslam::daemon {

namespace drv = pceslam::drivers;
namespace pl = pceslam::pipeline;

std::unique_ptr<drv::PacketSource> open_source(const SourceConfig& source, spdlog::logger& log, std::string& name) {
  if (source.type == SourceType::pcap) {
    drv::PcapConfig pc;
    pc.path = source.pcap.path.string();
    pc.ports = {source.udp.data_port, source.udp.position_port};
    pc.rate = source.pcap.rate;
    pc.loop = source.pcap.loop;
    name = "the capture " + pc.path;
    return std::make_unique<drv::PcapSource>(pc);
  }
  drv::UdpConfig uc;
  uc.bind_address = source.udp.bind;
  uc.ports = {source.udp.data_port, source.udp.position_port};
  uc.receive_buffer_bytes = source.udp.receive_buffer_bytes;
  auto udp = std::make_unique<drv::UdpSource>(uc);
  log.info("listening on {} data port {} position port {} (receive buffer {} bytes)", uc.bind_address, udp->data_port(), udp->position_port(),
           udp->receive_buffer_bytes());
  name = "UDP " + uc.bind_address + ":" + std::to_string(udp->data_port());
  return udp;
}

MapServiceConfig map_service_config(const DaemonConfig& cfg) {
  MapServiceConfig mc;
  mc.directory = cfg.map.directory;
  if (mc.directory.empty()) {
    if (const char* state = std::getenv("STATE_DIRECTORY"); state != nullptr && *state != '\0') {
      // systemd's StateDirectory= (the first, when it names several).
      std::string first(state);
      first = first.substr(0, first.find(':'));
      mc.directory = std::filesystem::path(first) / "map";
    }
  }
  mc.read_only = cfg.map.mode == MapMode::localize;
  mc.save_period_s = cfg.map.save_period_s;
  mc.publish = cfg.map.publish_tiles;
  mc.info.tile_m = cfg.pipeline.mapping.tile_m;
  mc.info.voxel_m = cfg.pipeline.mapping.voxel_m;
  mc.info.frame = cfg.dds.map_frame_id;
  return mc;
}

void log_sweep(spdlog::logger& log, const pl::SweepResult& r, bool was_lost, double silence_warn_s, double took_ms, double period_ms,
               std::size_t waiting) {
  const Eigen::Vector3d at = r.pose.translation();
  const double yaw = std::atan2(r.pose.linear()(1, 0), r.pose.linear()(0, 0)) * 180.0 / M_PI;
  if (r.searched > 0 && r.registered) {
    log.info("map: found at ({:.2f}, {:.2f}, {:.2f}) m, heading {:.1f} deg, among {} candidates ({} points paired)", at.x(), at.y(), at.z(), yaw,
             r.searched, r.icp.correspondences);
  }
  // The track: a loss is warned once, and its end.
  if (r.track == pl::Track::lost && !was_lost) {
    log.warn("track lost at sweep {} ({:.2f} s without data before it, {} of {} points paired): poses are dead-reckoned "
             "(flagged lost) until the map search finds the vehicle again",
             r.index, r.gap_s, r.icp.correspondences, r.source_points);
  } else if (r.track == pl::Track::restarted) {
    log.warn("track restarted at sweep {}: not found within the search's reach, the map continues from the dead-reckoned "
             "pose ({:.2f}, {:.2f}, {:.2f}) m, heading {:.1f} deg, which may be {:.1f} m off (flagged restarted)",
             r.index, at.x(), at.y(), at.z(), yaw, r.prediction_sigma_m);
  } else if (r.track != pl::Track::lost && was_lost) {
    log.info("track found again at sweep {}: ({:.2f}, {:.2f}, {:.2f}) m, heading {:.1f} deg ({})", r.index, at.x(), at.y(), at.z(), yaw,
             pl::to_string(r.track));
  } else if (r.track == pl::Track::relocalised) {
    log.info("sweep {}: relocalised after {:.2f} s without data", r.index, r.gap_s);
  } else if (r.track == pl::Track::bridged && r.gap_s >= silence_warn_s) {
    log.info("sweep {}: tracked across {:.2f} s without data, from the prediction", r.index, r.gap_s);
  }
  if (took_ms > 0.5 * period_ms) {
    // Over half the sweep's period: at risk of falling behind (a warning once over all of
    // it: the next sweep waits). Stage by stage, to see which.
    log.log(took_ms > period_ms ? spdlog::level::warn : spdlog::level::debug,
            "sweep {}: {:.1f} ms for a {:.1f} ms sweep (features {:.1f}, deskew {:.1f}, map wait {:.1f}, icp {:.1f} in "
            "{} iterations and {} searches, map update {:.1f}), {} sweeps waiting",
            r.index, took_ms, period_ms, r.ms.features, r.ms.deskew, r.ms.map_wait, r.ms.sweep_to_map, r.icp.iterations, r.icp.associations,
            r.ms.map_update, waiting);
  }
}

void log_backend(spdlog::logger& log, const pl::BackendStats& b) {
  std::string rejected;
  for (std::size_t k = 0; k < b.rejected.size(); ++k) {
    if (b.rejected[k] > 0) rejected += fmt::format(" {} {}", pl::to_string(static_cast<pl::FixRejection>(k)), b.rejected[k]);
  }
  log.info("gps: {} fixes, {} used{}{}; {} keyframes, {} solves", b.fixes, b.used, rejected.empty() ? "" : ", rejected:", rejected, b.keyframes,
           b.solves);
  log.info("loops: {} candidates, {} closures, {} against the {} keyframes stored with the map{}, rejected: fit {} inconsistent {}",
           b.loop_candidates, b.loop_closures, b.map_closures, b.loop_stored,
           b.loop_stored_left_out > 0 ? fmt::format(" ({} older ones left out: backend.loop_memory_mb)", b.loop_stored_left_out) : "", b.loop_rejected[static_cast<std::size_t>(pl::LoopRejection::fit)],
           b.loop_rejected[static_cast<std::size_t>(pl::LoopRejection::inconsistent)]);
}

}  // namespace pceslam::daemon
