#include "pceslam/daemon/status.hpp"

#include <cstdio>
#include <string_view>

namespace pceslam::daemon {

namespace drv = pceslam::drivers;

std::string gps_state(const std::optional<drv::GpsFix>& last, double age_s, double max_age_s, std::uint32_t* satellites) {
  if (!last) return "none";
  if (satellites) *satellites = static_cast<std::uint32_t>(last->satellites.value_or(0));
  return age_s > max_age_s ? "stale" : "fix";
}

transport::StatusSample status_sample(const StatusInputs& in) {
  transport::StatusSample st;
  st.stamp_ns = in.stamp_ns;
  st.uptime_s = in.uptime_s;
  st.sweeps = in.sweeps;
  st.latency_p50_ms = in.recent.latency_p50_ms;
  st.latency_p99_ms = in.recent.latency_p99_ms;
  st.sweeps_per_s = in.recent.sweeps_per_s;
  const auto count = [&st](std::string_view reason, std::uint64_t n) {
    if (n > 0) st.drops.push_back({std::string(reason), n});
  };
  for (std::size_t i = 0; i < drv::kDropReasonCount; ++i) count(drv::to_string(static_cast<drv::DropReason>(i)), in.driver.drops.by_reason[i]);
  count("pose_queue_full", in.pose_queue_full);
  count("dds_write_failed", in.dds_write_failed);
  count("waiting_for_gps", in.waiting_for_gps);
  count("sweep_not_registered", in.sweep_not_registered);
  count("sweep_behind", in.sweep_behind);
  st.sensor_model = in.driver.model ? std::string(drv::to_string(*in.driver.model)) : "unknown";
  st.return_mode = in.driver.return_mode ? std::string(drv::to_string(*in.driver.return_mode)) : "unknown";
  st.rpm = in.driver.rpm;
  st.gps_state = in.gps_state;
  st.satellites = in.satellites;
  st.state = in.stopping ? "stopping" : in.finished ? "finished" : in.silent_s > 0.0 ? "no_data" : in.track_lost ? "lost" : "running";
  st.shared_memory = in.shared_memory;
  st.map_state = "ram";
  if (in.map) {
    st.map_state = in.map_read_only ? "read_only" : in.map->not_saving.empty() ? "saving" : "not_saving";
    st.map_unsaved_tiles = in.map->tiles_pending;
  }
  return st;
}

std::string status_line(const transport::StatusSample& st, double silent_s, const std::string& source_name, bool roudi_gone,
                        const std::optional<MapService::Stats>& map) {
  std::string drops;
  for (const auto& d : st.drops) drops += (drops.empty() ? "" : ",") + d.reason + "=" + std::to_string(d.count);
  char buf[640];
  std::snprintf(buf, sizeof(buf), "%s: %llu sweeps, %.1f sweeps/s, latency p50 %.1f ms p99 %.1f ms, drops %s, gps %s, %s %s %.0f rpm",
                st.state.c_str(), static_cast<unsigned long long>(st.sweeps), st.sweeps_per_s, st.latency_p50_ms, st.latency_p99_ms,
                drops.empty() ? "none" : drops.c_str(), st.gps_state.c_str(), st.sensor_model.c_str(), st.return_mode.c_str(), st.rpm);
  std::string out = buf;
  if (silent_s > 0.0) {
    std::snprintf(buf, sizeof(buf), ", NO DATA for %.0f s from %s", silent_s, source_name.c_str());
    out += buf;
  }
  if (roudi_gone) out += ", SHARED MEMORY GONE (RouDi died; network only)";
  if (map) {
    std::snprintf(buf, sizeof(buf), ", map %zu tiles stored (%zu pending, %llu written, %llu damaged, %.1f MB)", map->tiles_stored,
                  map->tiles_pending, static_cast<unsigned long long>(map->tiles_written), static_cast<unsigned long long>(map->tiles_damaged),
                  static_cast<double>(map->disk_bytes) * 1e-6);
    out += buf;
    if (!map->not_saving.empty()) {
      std::snprintf(buf, sizeof(buf), ", MAP NOT SAVED: %s (next try in %.0f s)", map->not_saving.c_str(), map->retry_in_s);
      out += buf;
    }
  }
  return out;
}

}  // namespace pceslam::daemon
