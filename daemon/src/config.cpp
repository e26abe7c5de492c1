#include "pceslam/daemon/config.hpp"

#include <arpa/inet.h>
#include <yaml-cpp/yaml.h>
#include <yaml-cpp/eventhandler.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>

namespace pceslam::daemon {

namespace {

/// One key: how to read it from text and write it back.
struct Entry {
  KeyInfo info;
  bool list = false;  ///< takes a YAML sequence (or a comma-separated --set value)
  std::function<void(DaemonConfig&, const std::string&)> set;  ///< throws std::invalid_argument(reason)
  std::function<std::string(const DaemonConfig&)> get;
};

std::string format_real(double v) {
  std::ostringstream o;
  o.precision(10);
  o << v;
  return o.str();
}

double parse_real(const std::string& s, double lo, double hi) {
  double v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size() || !std::isfinite(v)) throw std::invalid_argument("'" + s + "' is not a number");
  if (v < lo || v > hi) throw std::invalid_argument(s + " is out of range [" + format_real(lo) + ", " + format_real(hi) + "]");
  return v;
}

long long parse_integer(const std::string& s, long long lo, long long hi) {
  long long v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size()) throw std::invalid_argument("'" + s + "' is not a whole number");
  if (v < lo || v > hi) throw std::invalid_argument(s + " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

bool parse_boolean(const std::string& s) {
  if (s == "true" || s == "yes" || s == "on") return true;
  if (s == "false" || s == "no" || s == "off") return false;
  throw std::invalid_argument("'" + s + "' is not a boolean (true or false)");
}

std::string quote(const std::string& s) {
  if (s.empty()) return "\"\"";
  YAML::Emitter e;
  e << s;
  return e.c_str();
}

const std::vector<Entry>& table() {
  static const std::vector<Entry> entries = [] {
    std::vector<Entry> t;
    using Get = std::function<std::string(const DaemonConfig&)>;
    auto real = [&t](std::string key, double lo, double hi, std::string what, std::function<double&(DaemonConfig&)> field) {
      const std::string range = "[" + format_real(lo) + ", " + format_real(hi) + "]";
      t.push_back({{std::move(key), "real", std::move(what), range}, false,
                   [=](DaemonConfig& c, const std::string& v) { field(c) = parse_real(v, lo, hi); },
                   [=](const DaemonConfig& c) { return format_real(field(const_cast<DaemonConfig&>(c))); }});
    };
    auto integer = [&t](std::string key, long long lo, long long hi, std::string what, auto field) {
      const std::string range = "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
      t.push_back({{std::move(key), "integer", std::move(what), range}, false,
                   [=](DaemonConfig& c, const std::string& v) {
                     auto& f = field(c);
                     f = static_cast<std::remove_reference_t<decltype(f)>>(parse_integer(v, lo, hi));
                   },
                   [=](const DaemonConfig& c) { return std::to_string(field(const_cast<DaemonConfig&>(c))); }});
    };
    auto boolean = [&t](std::string key, std::string what, std::function<bool&(DaemonConfig&)> field) {
      t.push_back({{std::move(key), "boolean", std::move(what), ""}, false,
                   [=](DaemonConfig& c, const std::string& v) { field(c) = parse_boolean(v); },
                   [=](const DaemonConfig& c) -> std::string { return field(const_cast<DaemonConfig&>(c)) ? "true" : "false"; }});
    };
    auto text = [&t](std::string key, std::string type, std::string what, std::function<void(DaemonConfig&, const std::string&)> set,
                     Get get) { t.push_back({{std::move(key), std::move(type), std::move(what), ""}, false, std::move(set), std::move(get)}); };
    auto string = [&text](std::string key, std::string what, std::function<std::string&(DaemonConfig&)> field) {
      text(std::move(key), "string", std::move(what), [=](DaemonConfig& c, const std::string& v) { field(c) = v; },
           [=](const DaemonConfig& c) { return quote(field(const_cast<DaemonConfig&>(c))); });
    };
    // An IPv4 address as the socket will take it (inet_pton), checked here rather than at bind.
    auto ipv4 = [&text](std::string key, std::string what, std::function<std::string&(DaemonConfig&)> field) {
      text(std::move(key), "IPv4 address", std::move(what),
           [=](DaemonConfig& c, const std::string& v) {
             in_addr a{};
             if (::inet_pton(AF_INET, v.c_str(), &a) != 1) {
               throw std::invalid_argument("'" + v + "' is not an IPv4 address (four numbers 0-255 with dots, e.g. 0.0.0.0)");
             }
             field(c) = v;
           },
           [=](const DaemonConfig& c) { return quote(field(const_cast<DaemonConfig&>(c))); });
    };
    auto path = [&text](std::string key, std::string what, std::function<std::filesystem::path&(DaemonConfig&)> field) {
      text(std::move(key), "path", std::move(what), [=](DaemonConfig& c, const std::string& v) { field(c) = v; },
           [=](const DaemonConfig& c) { return quote(field(const_cast<DaemonConfig&>(c)).string()); });
    };
    auto choice = [&t](std::string key, std::vector<std::string> options, std::string what,
                       std::function<std::string&(DaemonConfig&)> field) {
      std::string type;
      for (const auto& o : options) type += (type.empty() ? "" : "|") + o;
      t.push_back({{std::move(key), type, std::move(what), ""}, false,
                   [=](DaemonConfig& c, const std::string& v) {
                     if (std::find(options.begin(), options.end(), v) == options.end()) {
                       throw std::invalid_argument("'" + v + "' is not one of " + type);
                     }
                     field(c) = v;
                   },
                   [=](const DaemonConfig& c) { return field(const_cast<DaemonConfig&>(c)); }});
    };
    auto thread = [&](const std::string& group, const std::string& name, std::function<ThreadConfig&(DaemonConfig&)> field) {
      integer(group + ".cpu", -1, 1023, "pin the " + name + " thread to this CPU (0-based); -1: any",
              [field](DaemonConfig& c) -> int& { return field(c).cpu; });
      integer(group + ".priority", 0, 99,
              "SCHED_FIFO priority of the " + name + " thread; 0: normal scheduling (needs CAP_SYS_NICE, else a warning)",
              [field](DaemonConfig& c) -> int& { return field(c).priority; });
    };

    // source
    choice("source.type", {"udp", "pcap"}, "udp: live from the sensor; pcap: replay a capture file",
           [](DaemonConfig& c) -> std::string& { return c.source.type; });
    real("source.silence_warn_s", 0.1, 3600.0,
         "seconds without a data packet before the sensor is said to be silent (a warning, the status state no_data)",
         [](DaemonConfig& c) -> double& { return c.source.silence_warn_s; });
    ipv4("source.udp.bind", "IPv4 address to listen on; 0.0.0.0 also receives the sensor's broadcast",
           [](DaemonConfig& c) -> std::string& { return c.source.udp.bind; });
    integer("source.udp.data_port", 0, 65535, "UDP port of the data packets (0: any free port, for tests)",
            [](DaemonConfig& c) -> std::uint16_t& { return c.source.udp.data_port; });
    integer("source.udp.position_port", 0, 65535, "UDP port of the position (GPS) packets (0: any free port)",
            [](DaemonConfig& c) -> std::uint16_t& { return c.source.udp.position_port; });
    integer("source.udp.receive_buffer_bytes", 65536, 1 << 30, "socket receive buffer asked of the kernel, bytes",
            [](DaemonConfig& c) -> int& { return c.source.udp.receive_buffer_bytes; });
    integer("source.udp.max_waiting_sweeps", 0, 16,
            "sweeps that may wait for the pipeline; beyond, the older are dropped (sweep_behind) and it goes on with the newest; 16: never",
            [](DaemonConfig& c) -> std::size_t& { return c.source.udp.max_waiting_sweeps; });
    path("source.pcap.path", "capture file replayed when source.type is pcap",
         [](DaemonConfig& c) -> std::filesystem::path& { return c.source.pcap.path; });
    real("source.pcap.rate", 0.0, 1000.0, "replay speed: 1 as recorded, N times faster, 0 as fast as possible",
         [](DaemonConfig& c) -> double& { return c.source.pcap.rate; });
    boolean("source.pcap.loop", "start the capture over at its end", [](DaemonConfig& c) -> bool& { return c.source.pcap.loop; });
    thread("source", "grabber", [](DaemonConfig& c) -> ThreadConfig& { return c.source.grabber; });

    // sensor
    text("sensor.model", "auto|vlp16|vlp16_hires|hdl32e", "sensor geometry; auto: from the packets' product byte and timing",
         [](DaemonConfig& c, const std::string& v) {
           if (v == "auto") {
             c.sensor.model.reset();
             return;
           }
           const auto m = drivers::parse_sensor_model(v);
           if (!m) throw std::invalid_argument("'" + v + "' is not one of auto|vlp16|vlp16_hires|hdl32e");
           c.sensor.model = *m;
         },
         [](const DaemonConfig& c) { return c.sensor.model ? std::string(drivers::to_string(*c.sensor.model)) : std::string("auto"); });
    real("sensor.cut_azimuth_deg", 0.0, 360.0, "a sweep starts where the azimuth crosses this, degrees (sensor convention)",
         [](DaemonConfig& c) -> double& { return c.sensor.cut_azimuth_deg; });
    real("sensor.min_range_m", 0.0, 1000.0, "returns closer than this are dropped, m",
         [](DaemonConfig& c) -> double& { return c.sensor.min_range_m; });
    real("sensor.max_range_m", 0.0, 1000.0, "returns farther than this are dropped, m",
         [](DaemonConfig& c) -> double& { return c.sensor.max_range_m; });

    integer("sensor.reorder_window", 0, 64,
            "packets held back to put reordered ones in place (each 1.33 ms of latency on a VLP-16; 0: none)",
            [](DaemonConfig& c) -> std::size_t& { return c.sensor.reorder_window; });

    // pipeline: the pipeline library's own parameter table, plus its thread
    for (const auto& p : pipeline::parameters()) {
      std::string type = p.type == "real" ? "real" : p.type == "count" ? "integer" : p.type == "flag" ? "boolean" : "none|batch|continuous";
      std::string range = (p.type == "real" || p.type == "count") ? "[" + format_real(p.min) + ", " + format_real(p.max) + "]" : "";
      std::string what = p.description + (p.unit.empty() ? "" : ", " + p.unit);
      const std::string key = p.key;
      t.push_back({{"pipeline." + key, type, what, range}, false,
                   [key, type](DaemonConfig& c, const std::string& v) {
                     // Booleans as YAML spells them; the pipeline's own parser gives the reason otherwise.
                     std::string value = v;
                     if (type == "boolean") value = parse_boolean(v) ? "true" : "false";
                     try {
                       pipeline::set_parameter(c.pipeline, key, value);
                     } catch (const std::invalid_argument& e) {
                       const std::string msg = e.what();
                       const auto colon = msg.find(": ");
                       throw std::invalid_argument(colon == std::string::npos ? msg : msg.substr(colon + 2));
                     }
                   },
                   [key](const DaemonConfig& c) { return pipeline::get_parameter(c.pipeline, key); }});
    }
    thread("pipeline", "pipeline", [](DaemonConfig& c) -> ThreadConfig& { return c.pipeline_thread; });

    // map
    path("map.directory", "the tiled map's directory (created); empty: $STATE_DIRECTORY/map under systemd, else RAM only",
         [](DaemonConfig& c) -> std::filesystem::path& { return c.map.directory; });
    choice("map.mode", {"map", "localize"}, "map: load the stored map and extend it; localize: localise in it, never change it",
           [](DaemonConfig& c) -> std::string& { return c.map.mode; });
    real("map.save_period_s", 0.05, 3600.0, "changed tiles are written to map.directory this often, s",
         [](DaemonConfig& c) -> double& { return c.map.save_period_s; });
    boolean("map.publish_tiles", "publish the tiles on pceslam/map_tile (keyed, transient-local: late joiners get them all)",
            [](DaemonConfig& c) -> bool& { return c.map.publish_tiles; });
    real("map.publish_period_s", 0.05, 3600.0, "changed tiles are published at most this often, s",
         [](DaemonConfig& c) -> double& { return c.map.publish_period_s; });
    real("map.cloud_period_s", 0.0, 3600.0, "rt/pceslam/map (PointCloud2 of the tiles near the vehicle) this often, s; 0: off",
         [](DaemonConfig& c) -> double& { return c.map.cloud_period_s; });
    real("map.initial_x_m", -1e7, 1e7, "where the vehicle starts in a stored map: x in the map frame, m",
         [](DaemonConfig& c) -> double& { return c.map.initial_x_m; });
    real("map.initial_y_m", -1e7, 1e7, "... y, m", [](DaemonConfig& c) -> double& { return c.map.initial_y_m; });
    real("map.initial_z_m", -1e5, 1e5, "... z, m", [](DaemonConfig& c) -> double& { return c.map.initial_z_m; });
    real("map.initial_yaw_deg", -360.0, 360.0, "... heading (about z, counter-clockwise from x), degrees",
         [](DaemonConfig& c) -> double& { return c.map.initial_yaw_deg; });
    real("map.initial_search_radius_m", 0.0, 100.0, "> 0: the first sweep searches the map this far around the initial position, m (2 m grid)",
         [](DaemonConfig& c) -> double& { return c.map.initial_search_radius_m; });
    real("map.initial_search_yaw_deg", 0.0, 180.0, "> 0: ... and this far either way around the initial heading, degrees (15 degree steps; 180: all)",
         [](DaemonConfig& c) -> double& { return c.map.initial_search_yaw_deg; });
    choice("map.initial_pose", {"config", "gps"},
           "config: start at map.initial_*; gps: at a GPS fix, in a map that GPS placed on the Earth (the heading from "
           "the course when moving, else all searched; the config pose if no fix comes)",
           [](DaemonConfig& c) -> std::string& { return c.map.initial_pose; });
    real("map.gps_wait_s", 0.0, 3600.0,
         "map.initial_pose gps: sweeps wait this long (dropped: waiting_for_gps) for a fix while moving, then take any fix, else the config pose, s",
         [](DaemonConfig& c) -> double& { return c.map.gps_wait_s; });
    real("map.gps_sigma_m", 0.1, 100.0,
         "map.initial_pose gps: a fix's horizontal error per axis (1 sigma); the search covers 3 sigma of it and of the map's placement, at most 15 m, m",
         [](DaemonConfig& c) -> double& { return c.map.gps_sigma_m; });
    path("map.save_pcd", "the map's points written here (binary PCD) at shutdown; empty: not saved",
         [](DaemonConfig& c) -> std::filesystem::path& { return c.map.save_pcd; });
    path("map.trajectory_tum", "every published pose appended here (TUM format); empty: none",
         [](DaemonConfig& c) -> std::filesystem::path& { return c.map.trajectory_tum; });

    // gps
    real("gps.max_fix_age_s", 0.1, 3600.0, "a fix older than this makes the GPS state 'stale', s",
         [](DaemonConfig& c) -> double& { return c.gps.max_fix_age_s; });
    boolean("gps.georeference", "while mapping a map GPS has not placed yet: fit the fixes to the trajectory and store where the map is on the Earth",
            [](DaemonConfig& c) -> bool& { return c.gps.georeference; });

    // dds
    integer("dds.domain_id", 0, 232, "DDS domain", [](DaemonConfig& c) -> std::uint32_t& { return c.dds.domain_id; });
    string("dds.partition", "DDS partition of every topic; empty: the default partition",
           [](DaemonConfig& c) -> std::string& { return c.dds.partition; });
    string("dds.interface", "network interface (name or address) DDS uses; empty: Cyclone's choice",
           [](DaemonConfig& c) -> std::string& { return c.dds.network_interface; });
    t.push_back({{"dds.peers", "list", "unicast discovery peers (addresses); empty: multicast discovery", ""}, true,
                 [](DaemonConfig& c, const std::string& v) {
                   c.dds.peers.clear();
                   std::stringstream in(v);
                   for (std::string item; std::getline(in, item, ',');) {
                     item.erase(0, item.find_first_not_of(" \t"));
                     item.erase(item.find_last_not_of(" \t") + 1);
                     if (item.empty()) throw std::invalid_argument("an empty peer address");
                     c.dds.peers.push_back(item);
                   }
                 },
                 [](const DaemonConfig& c) {
                   std::string out = "[";
                   for (std::size_t i = 0; i < c.dds.peers.size(); ++i) out += (i ? ", " : "") + quote(c.dds.peers[i]);
                   return out + "]";
                 }});
    boolean("dds.shared_memory", "iceoryx shared memory for local subscribers (needs iox-roudi; without it: a warning, network only)",
            [](DaemonConfig& c) -> bool& { return c.dds.shared_memory; });
    string("dds.config_file", "extra Cyclone DDS XML applied after the settings above; empty: none",
           [](DaemonConfig& c) -> std::string& { return c.dds.config_file; });
    string("dds.frame_id", "the fused frame, the GPS-corrected map (rt/tf: its child is dds.odom_frame_id, the back end's correction)",
           [](DaemonConfig& c) -> std::string& { return c.dds.frame_id; });
    string("dds.odom_frame_id", "the odometry's frame (header.frame_id of pceslam/pose, rt/pceslam/odometry and rt/pceslam/map)",
           [](DaemonConfig& c) -> std::string& { return c.dds.odom_frame_id; });
    string("dds.child_frame_id", "the vehicle's frame (the poses' child_frame_id, rt/pceslam/fix's header.frame_id)",
           [](DaemonConfig& c) -> std::string& { return c.dds.child_frame_id; });
    string("dds.sensor_frame_id", "the sensor's frame (rt/tf_static: the vehicle's child, by pipeline.sensor.mount_*)",
           [](DaemonConfig& c) -> std::string& { return c.dds.sensor_frame_id; });

    // logging
    choice("logging.level", {"trace", "debug", "info", "warn", "error"}, "least severe message logged",
           [](DaemonConfig& c) -> std::string& { return c.logging.level; });
    path("logging.file", "also log to this rotating file (reopened on SIGHUP); empty: stderr only",
         [](DaemonConfig& c) -> std::filesystem::path& { return c.logging.file; });
    integer("logging.file_max_bytes", 4096, 1LL << 40, "size at which the log file rotates, bytes",
            [](DaemonConfig& c) -> std::size_t& { return c.logging.file_max_bytes; });
    integer("logging.file_count", 1, 100, "rotated log files kept", [](DaemonConfig& c) -> std::size_t& { return c.logging.file_count; });
    real("logging.status_interval_s", 0.1, 3600.0, "seconds between status lines in the log",
         [](DaemonConfig& c) -> double& { return c.logging.status_interval_s; });
    return t;
  }();
  return entries;
}

/// Levenshtein distance, for "did you mean".
std::size_t distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

std::string unknown_key_message(const std::string& key) {
  std::string best;
  std::size_t best_d = 4;  // suggest only close names
  for (const auto& e : table()) {
    const std::size_t d = distance(key, e.info.key);
    if (d < best_d) {
      best_d = d;
      best = e.info.key;
    }
  }
  std::string msg = "unknown key '" + key + "'";
  if (!best.empty()) msg += " (did you mean '" + best + "'?)";
  return msg;
}

const Entry* find(const std::string& key) {
  for (const auto& e : table()) {
    if (e.info.key == key) return &e;
  }
  return nullptr;
}

bool is_group(const std::string& prefix) {
  const std::string p = prefix + ".";
  return std::any_of(table().begin(), table().end(), [&p](const Entry& e) { return e.info.key.rfind(p, 0) == 0; });
}

std::string where(const std::filesystem::path& file, const YAML::Mark& m) {
  // yaml-cpp counts from 0.
  return file.string() + ":" + std::to_string(m.line + 1) + ":" + std::to_string(m.column + 1);
}

/// The first byte of `text` that is not UTF-8 (overlong forms, surrogates and code points beyond
/// U+10FFFF included), as a line and column counted from 1; none: line 0.
std::pair<std::size_t, std::size_t> first_invalid_utf8(const std::string& text) {
  std::size_t line = 1, column = 1;
  for (std::size_t i = 0; i < text.size();) {
    const auto b = static_cast<unsigned char>(text[i]);
    std::size_t n = b < 0x80 ? 1 : (b >> 5) == 0x6 ? 2 : (b >> 4) == 0xE ? 3 : (b >> 3) == 0x1E ? 4 : 0;
    if (n == 0 || i + n > text.size()) return {line, column};
    std::uint32_t cp = n == 1 ? b : n == 2 ? (b & 0x1FU) : n == 3 ? (b & 0x0FU) : (b & 0x07U);
    for (std::size_t j = 1; j < n; ++j) {
      const auto c = static_cast<unsigned char>(text[i + j]);
      if ((c >> 6) != 0x2) return {line, column};
      cp = (cp << 6) | (c & 0x3FU);
    }
    const bool overlong = (n == 2 && cp < 0x80) || (n == 3 && cp < 0x800) || (n == 4 && cp < 0x10000);
    if (overlong || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return {line, column};
    if (b == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
    i += n;
  }
  return {0, 0};
}

/// The file being read: its name and its lines (for what yaml-cpp does not check).
struct Source {
  std::filesystem::path file;
  std::vector<std::string> lines;
};

/// A quoted value must close on its line: yaml-cpp takes an unclosed quote to the end of the
/// file as one value (the keys after it swallowed), which a configuration never means.
void check_quote_closed(const Source& src, const YAML::Node& v, const std::string& key) {
  if (!v.IsScalar() || v.Tag() != "!") return;  // yaml-cpp tags quoted scalars "!"
  const YAML::Mark m = v.Mark();
  if (m.line < 0 || static_cast<std::size_t>(m.line) >= src.lines.size()) return;
  const std::string& l = src.lines[static_cast<std::size_t>(m.line)];
  const auto open = static_cast<std::size_t>(m.column);
  if (open >= l.size() || (l[open] != '"' && l[open] != '\'')) return;
  const char q = l[open];
  for (std::size_t i = open + 1; i < l.size(); ++i) {
    if (q == '"' && l[i] == '\\') {
      ++i;
    } else if (l[i] == q) {
      if (q == '\'' && i + 1 < l.size() && l[i + 1] == '\'') {
        ++i;  // '' is a quote inside single quotes
      } else {
        return;
      }
    }
  }
  throw ConfigError(where(src.file, m) + ": " + key + ": the quote opened here is not closed on its line");
}

/// Where each of the first two documents of a YAML stream starts: the mark of its first node.
class DocumentStarts final : public YAML::EventHandler {
 public:
  std::vector<YAML::Mark> starts;

 private:
  void at(const YAML::Mark& m) {
    if (open_) starts.push_back(m);
    open_ = false;
  }
  void OnDocumentStart(const YAML::Mark&) override { open_ = true; }
  void OnDocumentEnd() override { open_ = false; }
  void OnNull(const YAML::Mark& m, YAML::anchor_t) override { at(m); }
  void OnAlias(const YAML::Mark& m, YAML::anchor_t) override { at(m); }
  void OnScalar(const YAML::Mark& m, const std::string&, YAML::anchor_t, const std::string&) override { at(m); }
  void OnSequenceStart(const YAML::Mark& m, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override { at(m); }
  void OnSequenceEnd() override {}
  void OnMapStart(const YAML::Mark& m, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override { at(m); }
  void OnMapEnd() override {}
  bool open_ = false;
};

/// The file's one YAML document (null when empty). Not YAML::LoadAll: in yaml-cpp 0.7 (Debian 12)
/// a ',' where a document's first node belongs makes the parser report an empty document without
/// consuming the ',', again and again, and LoadAll appends documents until memory runs out
/// (jbeder/yaml-cpp#1040, fixed upstream by #1319 in 2024): a file holding only "," made
/// pceslamd --check-config die of bad_alloc. Here at most two documents are looked at; a second
/// one starting where the first did is that stuck token.
YAML::Node load_one_document(const std::filesystem::path& file, const std::string& text) {
  std::istringstream in(text);
  YAML::Parser parser(in);
  DocumentStarts docs;
  for (int i = 0; i < 2 && parser.HandleNextDocument(docs); ++i) {
  }
  if (docs.starts.size() > 1) {
    const YAML::Mark& first = docs.starts[0];
    const YAML::Mark& second = docs.starts[1];
    if (second.pos == first.pos) {
      const auto at = static_cast<std::size_t>(std::max(second.pos, 0));
      const std::string token = at < text.size() ? std::string(1, text[at]) : std::string("end of file");
      throw ConfigError(where(file, second) + ": not valid YAML: '" + token + "' cannot start a value");
    }
    throw ConfigError(where(file, second) + ": a second YAML document (after ---); the configuration is one");
  }
  return YAML::Load(text);
}

void apply_node(DaemonConfig& c, const Source& src, const std::string& prefix, const YAML::Node& node) {
  const std::filesystem::path& file = src.file;
  std::map<std::string, YAML::Mark> seen;
  for (const auto& kv : node) {
    const YAML::Node& k = kv.first;
    const YAML::Node& v = kv.second;
    const std::string at = where(file, k.Mark());
    if (!k.IsScalar()) throw ConfigError(at + ": a key must be a plain name");
    const std::string key = prefix.empty() ? k.Scalar() : prefix + "." + k.Scalar();
    if (const auto [first, fresh] = seen.emplace(k.Scalar(), k.Mark()); !fresh) {
      throw ConfigError(at + ": " + key + " is given twice (first at line " + std::to_string(first->second.line + 1) + ")");
    }
    const Entry* e = find(key);
    if (e == nullptr) {
      if (v.IsMap() && is_group(key)) {
        apply_node(c, src, key, v);
        continue;
      }
      if (is_group(key)) throw ConfigError(at + ": " + key + " is a group of keys, not a value");
      throw ConfigError(at + ": " + unknown_key_message(key));
    }
    const std::string vat = where(file, v.Mark());
    try {
      if (e->list) {
        if (v.IsNull()) {
          e->set(c, "");
        } else if (v.IsSequence()) {
          std::string joined;
          for (const auto& item : v) {
            if (!item.IsScalar()) throw std::invalid_argument("the list holds something that is not a plain value");
            check_quote_closed(src, item, key);
            if (item.Scalar().find(',') != std::string::npos) throw std::invalid_argument("'" + item.Scalar() + "' holds a comma");
            joined += (joined.empty() ? "" : ",") + item.Scalar();
          }
          e->set(c, joined);
        } else {
          throw std::invalid_argument("must be a list, e.g. [\"192.168.1.20\"]");
        }
      } else if (v.IsNull()) {
        if (e->info.type != "string" && e->info.type != "path") throw std::invalid_argument("has no value");
        e->set(c, "");
      } else if (!v.IsScalar()) {
        throw std::invalid_argument(std::string("must be a single ") + e->info.type + " value, not a " + (v.IsMap() ? "map" : "list"));
      } else {
        check_quote_closed(src, v, key);
        e->set(c, v.Scalar());
      }
    } catch (const std::invalid_argument& ex) {
      throw ConfigError(vat + ": " + key + ": " + ex.what());
    }
  }
}

void check_whole(const DaemonConfig& c, const std::string& origin) {
  auto fail = [&origin](const std::string& why) { throw ConfigError(origin + ": " + why); };
  if (c.source.type == "pcap" && c.source.pcap.path.empty()) fail("source.type is pcap but source.pcap.path is empty");
  if (c.source.type == "udp" && c.source.udp.data_port != 0 && c.source.udp.data_port == c.source.udp.position_port) {
    fail("source.udp.data_port and source.udp.position_port are both " + std::to_string(c.source.udp.data_port));
  }
  if (c.sensor.min_range_m >= c.sensor.max_range_m) fail("sensor.min_range_m must be below sensor.max_range_m");
  if (c.pipeline.features.min_range_m >= c.pipeline.features.max_range_m) {
    fail("pipeline.features.min_range_m must be below pipeline.features.max_range_m");
  }
  if (c.pipeline.mapping.ram_radius_m < 1.2 * c.pipeline.mapping.local_radius_m) {
    fail("pipeline.mapping.ram_radius_m must be at least 1.2 times pipeline.mapping.local_radius_m (the local map is taken from the tiles in RAM)");
  }
}

}  // namespace

drivers::AssemblerConfig DaemonConfig::assembler() const {
  drivers::AssemblerConfig a;
  a.model = sensor.model;
  a.cut_azimuth_deg = sensor.cut_azimuth_deg;
  a.decoder.min_range_m = sensor.min_range_m;
  a.decoder.max_range_m = sensor.max_range_m;
  a.reorder_window = sensor.reorder_window;
  return a;
}

const std::vector<KeyInfo>& schema() {
  static const std::vector<KeyInfo> infos = [] {
    std::vector<KeyInfo> out;
    for (const auto& e : table()) out.push_back(e.info);
    return out;
  }();
  return infos;
}

void set_key(DaemonConfig& config, const std::string& key, const std::string& value, const std::string& where_from) {
  const Entry* e = find(key);
  if (e == nullptr) throw ConfigError(where_from + ": " + unknown_key_message(key));
  try {
    e->set(config, value);
  } catch (const std::invalid_argument& ex) {
    throw ConfigError(where_from + ": " + key + ": " + ex.what());
  }
}

std::string get_key(const DaemonConfig& config, const std::string& key) {
  const Entry* e = find(key);
  if (e == nullptr) throw ConfigError(unknown_key_message(key));
  return e->get(config);
}

DaemonConfig load_config(const std::filesystem::path& file, const std::vector<std::string>& overrides) {
  DaemonConfig c;
  if (!file.empty()) {
    std::ifstream probe(file);
    if (!probe) throw ConfigError(file.string() + ": cannot read the file (" + (std::filesystem::exists(file) ? "permission denied" : "no such file") + ")");
    Source src{file, {}};
    std::ostringstream whole;
    whole << probe.rdbuf();
    const std::string text = whole.str();
    if (const auto [line, column] = first_invalid_utf8(text); line > 0) {
      throw ConfigError(file.string() + ":" + std::to_string(line) + ":" + std::to_string(column) + ": not valid UTF-8");
    }
    std::istringstream split(text);
    for (std::string l; std::getline(split, l);) src.lines.push_back(l);
    YAML::Node root;
    try {
      root = load_one_document(file, text);
    } catch (const YAML::Exception& ex) {
      throw ConfigError(where(file, ex.mark) + ": not valid YAML: " + ex.msg);
    }
    if (root.IsNull()) {
      // An empty file: all defaults.
    } else if (!root.IsMap()) {
      throw ConfigError(where(file, root.Mark()) + ": the file must be a map of groups (source:, dds:, ...)");
    } else {
      apply_node(c, src, "", root);
    }
  }
  for (const auto& o : overrides) {
    const auto eq = o.find('=');
    if (eq == std::string::npos || eq == 0) throw ConfigError("--set " + o + ": expected KEY=VALUE");
    set_key(c, o.substr(0, eq), o.substr(eq + 1), "--set " + o);
  }
  check_whole(c, file.empty() ? std::string("configuration") : file.string());
  return c;
}

std::string to_yaml(const DaemonConfig& config) {
  // Nested maps in schema order: a group opens where its first key comes.
  std::ostringstream out;
  std::vector<std::string> open;  // the groups of the previous key
  for (const auto& e : table()) {
    std::vector<std::string> parts;
    std::stringstream in(e.info.key);
    for (std::string p; std::getline(in, p, '.');) parts.push_back(p);
    std::size_t common = 0;
    while (common < open.size() && common + 1 < parts.size() && open[common] == parts[common]) ++common;
    if (common == 0 && !open.empty()) out << '\n';
    for (std::size_t d = common; d + 1 < parts.size(); ++d) out << std::string(2 * d, ' ') << parts[d] << ":\n";
    open.assign(parts.begin(), parts.end() - 1);
    const std::string indent(2 * (parts.size() - 1), ' ');
    out << indent << "# " << e.info.description << " (" << e.info.type << (e.info.range.empty() ? "" : " " + e.info.range) << ")\n";
    out << indent << parts.back() << ": " << e.get(config) << '\n';
  }
  return out.str();
}

}  // namespace pceslam::daemon
