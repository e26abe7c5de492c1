#include "pceslam/daemon/config.hpp"

#include <arpa/inet.h>

namespace pceslam::daemon {

namespace {

using Table = settings::Table<DaemonConfig>;

/// An IPv4 address as the socket will take it (inet_pton), checked here rather than at bind.
template <class F>
void ipv4(Table& t, std::string key, std::string what, F field) {
  settings::KeyInfo k{std::move(key), settings::Kind::string, "IPv4 address", "", std::move(what), {}, {}, {}, {}};
  t.add(std::move(k),
        [=](DaemonConfig& c, const std::string& v) {
          in_addr a{};
          if (::inet_pton(AF_INET, v.c_str(), &a) != 1) {
            throw std::invalid_argument("'" + v + "' is not an IPv4 address (four numbers 0-255 with dots, e.g. 0.0.0.0)");
          }
          field(c) = v;
        },
        [=](const DaemonConfig& c) { return field(c); });
}

/// GROUP.cpu and GROUP.priority of a real-time thread.
template <class F>
void thread(Table& t, const std::string& group, const std::string& name, F field) {
  t.integer(group + ".cpu", "", -1, 1023, "pin the " + name + " thread to this CPU (0-based); -1: any",
            [field](auto& c) -> auto& { return field(c).cpu; });
  t.integer(group + ".priority", "", 0, 99,
            "SCHED_FIFO priority of the " + name + " thread; 0: normal scheduling (needs CAP_SYS_NICE, else a warning)",
            [field](auto& c) -> auto& { return field(c).priority; });
}

const Table& table() {
  static const Table entries = [] {
    Table t;
    // source
    t.choice("source.type", std::vector<std::pair<std::string, SourceType>>{{"udp", SourceType::udp}, {"pcap", SourceType::pcap}}, "udp: live from the sensor; pcap: replay a capture file",
           [](auto& c) -> auto& { return c.source.type; });
    t.real("source.silence_warn_s", "", 0.1, 3600.0,
         "seconds without a data packet before the sensor is said to be silent (a warning, the status state no_data)",
         [](auto& c) -> auto& { return c.source.silence_warn_s; });
    ipv4(t, "source.udp.bind", "IPv4 address to listen on; 0.0.0.0 also receives the sensor's broadcast",
           [](auto& c) -> auto& { return c.source.udp.bind; });
    t.integer("source.udp.data_port", "", 0, 65535, "UDP port of the data packets (0: any free port, for tests)",
            [](auto& c) -> auto& { return c.source.udp.data_port; });
    t.integer("source.udp.position_port", "", 0, 65535, "UDP port of the position (GPS) packets (0: any free port)",
            [](auto& c) -> auto& { return c.source.udp.position_port; });
    t.integer("source.udp.receive_buffer_bytes", "", 65536, 1 << 30, "socket receive buffer asked of the kernel, bytes",
            [](auto& c) -> auto& { return c.source.udp.receive_buffer_bytes; });
    t.integer("source.udp.max_waiting_sweeps", "", 0, 16,
            "sweeps that may wait for the pipeline; beyond, the older are dropped (sweep_behind) and it goes on with the newest; 16: never",
            [](auto& c) -> auto& { return c.source.udp.max_waiting_sweeps; });
    t.string("source.pcap.path", "capture file replayed when source.type is pcap",
         [](auto& c) -> auto& { return c.source.pcap.path; });
    t.real("source.pcap.rate", "", 0.0, 1000.0, "replay speed: 1 as recorded, N times faster, 0 as fast as possible",
         [](auto& c) -> auto& { return c.source.pcap.rate; });
    t.boolean("source.pcap.loop", "start the capture over at its end", [](auto& c) -> auto& { return c.source.pcap.loop; });
    thread(t, "source", "grabber", [](auto& c) -> auto& { return c.source.grabber; });

    // sensor
    t.choice("sensor.model",
             std::vector<std::pair<std::string, std::optional<drivers::SensorModel>>>{
                 {"auto", std::nullopt}, {"vlp16", drivers::SensorModel::vlp16}, {"vlp16_hires", drivers::SensorModel::vlp16_hires},
                 {"hdl32e", drivers::SensorModel::hdl32e}},
             "sensor geometry; auto: from the packets' product byte and timing", [](auto& c) -> auto& { return c.sensor.model; });
    t.real("sensor.cut_azimuth_deg", "", 0.0, 360.0, "a sweep starts where the azimuth crosses this, degrees (sensor convention)",
         [](auto& c) -> auto& { return c.sensor.cut_azimuth_deg; });
    t.real("sensor.min_range_m", "", 0.0, 1000.0, "returns closer than this are dropped, m",
         [](auto& c) -> auto& { return c.sensor.decoder.min_range_m; });
    t.real("sensor.max_range_m", "", 0.0, 1000.0, "returns farther than this are dropped, m",
         [](auto& c) -> auto& { return c.sensor.decoder.max_range_m; });

    t.integer("sensor.reorder_window", "", 0, 64,
            "packets held back to put reordered ones in place (each 1.33 ms of latency on a VLP-16; 0: none)",
            [](auto& c) -> auto& { return c.sensor.reorder_window; });

    // pipeline: the pipeline library's own parameter table, plus its thread
    t.embed("pipeline", pipeline::parameter_table(), [](auto& c) -> auto& { return c.pipeline; });
    thread(t, "pipeline", "pipeline", [](auto& c) -> auto& { return c.pipeline_thread; });

    // map
    t.string("map.directory", "the tiled map's directory (created); empty: $STATE_DIRECTORY/map under systemd, else RAM only",
         [](auto& c) -> auto& { return c.map.directory; });
    t.choice("map.mode", std::vector<std::pair<std::string, MapMode>>{{"map", MapMode::map}, {"localize", MapMode::localize}}, "map: load the stored map and extend it; localize: localise in it, never change it",
           [](auto& c) -> auto& { return c.map.mode; });
    t.real("map.save_period_s", "", 0.05, 3600.0, "changed tiles are written to map.directory this often, s",
         [](auto& c) -> auto& { return c.map.save_period_s; });
    t.boolean("map.correct_at_stop", "when a run that began the map stops, move the stored map to the back end's estimate (loops closed, GPS fused): the map localisation uses",
            [](auto& c) -> auto& { return c.map.correct_at_stop; });
    t.real("map.keep_corrections_s", "", 0.0, 3600.0,
           "with map.correct_at_stop, while the run goes on: the back end's estimate is kept with the map at the first save after each loop "
           "closure and at most this often otherwise, and a run killed before its stop has its map moved to it at the next start, s; 0: never",
           [](auto& c) -> auto& { return c.map.keep_corrections_s; });
    t.real("map.keep_corrections_m", "", 0.0, 100.0,
           "... and kept again only when it moves some sweep (its sensor) this far from the estimate kept before, m",
           [](auto& c) -> auto& { return c.map.keep_corrections_m; });
    t.boolean("map.publish_tiles", "publish the tiles on pceslam/map_tile (keyed, transient-local: late joiners get them all)",
            [](auto& c) -> auto& { return c.map.publish_tiles; });
    t.real("map.publish_period_s", "", 0.05, 3600.0, "changed tiles are published at most this often, s",
         [](auto& c) -> auto& { return c.map.publish_period_s; });
    t.real("map.cloud_period_s", "", 0.0, 3600.0, "rt/pceslam/map (PointCloud2 of the tiles near the vehicle) this often, s; 0: off",
         [](auto& c) -> auto& { return c.map.cloud_period_s; });
    t.real("map.initial_x_m", "", -1e7, 1e7, "where the vehicle starts in a stored map: x in the map frame, m",
         [](auto& c) -> auto& { return c.map.initial_x_m; });
    t.real("map.initial_y_m", "", -1e7, 1e7, "... y, m", [](auto& c) -> auto& { return c.map.initial_y_m; });
    t.real("map.initial_z_m", "", -1e5, 1e5, "... z, m", [](auto& c) -> auto& { return c.map.initial_z_m; });
    t.real("map.initial_yaw_deg", "", -360.0, 360.0, "... heading (about z, counter-clockwise from x), degrees",
         [](auto& c) -> auto& { return c.map.initial_yaw_deg; });
    t.real("map.initial_search_radius_m", "", 0.0, 100.0, "> 0: the first sweep searches the map this far around the initial position, m (2 m grid)",
         [](auto& c) -> auto& { return c.map.initial_search_radius_m; });
    t.real("map.initial_search_yaw_deg", "", 0.0, 180.0, "> 0: ... and this far either way around the initial heading, degrees (15 degree steps; 180: all)",
         [](auto& c) -> auto& { return c.map.initial_search_yaw_deg; });
    t.choice("map.initial_pose", std::vector<std::pair<std::string, InitialPose>>{{"config", InitialPose::config}, {"gps", InitialPose::gps}},
           "config: start at map.initial_*; gps: at a GPS fix, in a map that GPS placed on the Earth (the heading from "
           "the course when moving, else all searched; the config pose if no fix comes)",
           [](auto& c) -> auto& { return c.map.initial_pose; });
    t.real("map.gps_wait_s", "", 0.0, 3600.0,
         "map.initial_pose gps: sweeps wait this long (dropped: waiting_for_gps) for a fix while moving, then take any fix, else the config pose, s",
         [](auto& c) -> auto& { return c.map.gps_wait_s; });
    t.real("map.gps_sigma_m", "", 0.1, 100.0,
         "map.initial_pose gps: a fix's horizontal error per axis (1 sigma); the search covers 3 sigma of it and of the map's placement, at most 15 m, m",
         [](auto& c) -> auto& { return c.map.gps_sigma_m; });
    t.string("map.save_pcd", "the map's points written here (binary PCD) at shutdown; empty: not saved",
         [](auto& c) -> auto& { return c.map.save_pcd; });
    t.string("map.trajectory_tum", "every published pose appended here (TUM format); empty: none",
         [](auto& c) -> auto& { return c.map.trajectory_tum; });

    // gps
    t.real("gps.max_fix_age_s", "", 0.1, 3600.0, "a fix older than this makes the GPS state 'stale', s",
         [](auto& c) -> auto& { return c.gps.max_fix_age_s; });
    t.boolean("gps.georeference", "while mapping a map GPS has not placed yet: fit the fixes to the trajectory and store where the map is on the Earth",
            [](auto& c) -> auto& { return c.gps.georeference; });

    // dds
    t.integer("dds.domain_id", "", 0, 232, "DDS domain", [](auto& c) -> auto& { return c.dds.domain_id; });
    t.string("dds.partition", "DDS partition of every topic; empty: the default partition",
           [](auto& c) -> auto& { return c.dds.partition; });
    t.string("dds.interface", "network interface (name or address) DDS uses; empty: Cyclone's choice",
           [](auto& c) -> auto& { return c.dds.network_interface; });
    t.list("dds.peers", "peer address", "unicast discovery peers (addresses); empty: multicast discovery",
           [](auto& c) -> auto& { return c.dds.peers; });
    t.boolean("dds.shared_memory", "iceoryx shared memory for local subscribers (needs iox-roudi; without it: a warning, network only)",
            [](auto& c) -> auto& { return c.dds.shared_memory; });
    t.string("dds.config_file", "extra Cyclone DDS XML applied after the settings above; empty: none",
           [](auto& c) -> auto& { return c.dds.config_file; });
    t.string("dds.frame_id", "the fused frame, the GPS-corrected map (rt/tf: its child is dds.odom_frame_id, the back end's correction)",
           [](auto& c) -> auto& { return c.dds.map_frame_id; });
    t.string("dds.odom_frame_id", "the odometry's frame (header.frame_id of pceslam/pose, rt/pceslam/odometry and rt/pceslam/map)",
           [](auto& c) -> auto& { return c.dds.frame_id; });
    t.string("dds.child_frame_id", "the vehicle's frame (the poses' child_frame_id, rt/pceslam/fix's header.frame_id)",
           [](auto& c) -> auto& { return c.dds.child_frame_id; });
    t.string("dds.sensor_frame_id", "the sensor's frame (rt/tf_static: the vehicle's child, by pipeline.sensor.mount_*)",
           [](auto& c) -> auto& { return c.dds.sensor_frame_id; });

    // logging
    t.choice("logging.level", {"trace", "debug", "info", "warn", "error"}, "least severe message logged",
           [](auto& c) -> auto& { return c.logging.level; });
    t.string("logging.file", "also log to this rotating file (reopened on SIGHUP); empty: stderr only",
         [](auto& c) -> auto& { return c.logging.file; });
    t.integer("logging.file_max_bytes", "", 4096LL, 1LL << 40, "size at which the log file rotates, bytes",
            [](auto& c) -> auto& { return c.logging.file_max_bytes; });
    t.integer("logging.file_count", "", 1, 100, "rotated log files kept", [](auto& c) -> auto& { return c.logging.file_count; });
    t.real("logging.status_interval_s", "", 0.1, 3600.0, "seconds between status lines in the log",
         [](auto& c) -> auto& { return c.logging.status_interval_s; });
    return t;
  }();
  return entries;
}

void check_whole(const DaemonConfig& c, const std::string& origin) {
  auto fail = [&origin](const std::string& why) { throw ConfigError(origin + ": " + why); };
  if (c.source.type == SourceType::pcap && c.source.pcap.path.empty()) fail("source.type is pcap but source.pcap.path is empty");
  if (c.source.type == SourceType::udp && c.source.udp.data_port != 0 && c.source.udp.data_port == c.source.udp.position_port) {
    fail("source.udp.data_port and source.udp.position_port are both " + std::to_string(c.source.udp.data_port));
  }
  if (c.sensor.decoder.min_range_m >= c.sensor.decoder.max_range_m) fail("sensor.min_range_m must be below sensor.max_range_m");
  if (c.pipeline.features.min_range_m >= c.pipeline.features.max_range_m) {
    fail("pipeline.features.min_range_m must be below pipeline.features.max_range_m");
  }
  if (c.pipeline.mapping.ram_radius_m < 1.2 * c.pipeline.mapping.local_radius_m) {
    fail("pipeline.mapping.ram_radius_m must be at least 1.2 times pipeline.mapping.local_radius_m (the local map is taken from the tiles in RAM)");
  }
}

}  // namespace

const char* to_string(SourceType t) { return t == SourceType::pcap ? "pcap" : "udp"; }

const std::vector<KeyInfo>& schema() { return table().keys(); }

void set_key(DaemonConfig& config, const std::string& key, const std::string& value, const std::string& where_from) {
  table().set(config, key, value, where_from);
}

std::string get_key(const DaemonConfig& config, const std::string& key) { return table().get(config, key); }

DaemonConfig load_config(const std::filesystem::path& file, const std::vector<std::string>& overrides) {
  DaemonConfig c;
  if (!file.empty()) table().read(c, file);
  table().set_all(c, overrides);
  check_whole(c, file.empty() ? std::string("configuration") : file.string());
  return c;
}

std::string to_yaml(const DaemonConfig& config) { return table().to_yaml(config); }

std::string json_schema() { return table().json_schema("pceslamd configuration (pceslamd --print-schema)"); }

}  // namespace pceslam::daemon
