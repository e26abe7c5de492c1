// Simulated drives read back by the project's own decoder: no packet lost, the simulated rate,
// points on the world's surfaces at their own times, sweeps where groundtruth says, GPS within its noise.
#include <catch2/catch.hpp>

#include <GeographicLib/LocalCartesian.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>
#include <tuple>
#include <variant>

#include "pceslam/drivers/data_packet.hpp"
#include "pceslam/drivers/nmea.hpp"
#include "pceslam/drivers/pcap_source.hpp"
#include "pceslam/sim/drive.hpp"
#include "support/support.hpp"

namespace sim = pceslam::sim;
namespace drv = pceslam::drivers;
using pceslam::test::decode_capture;
using pceslam::test::scratch_dir;

namespace {

sim::SimConfig quiet_config(const std::string& scenario, double duration) {
  auto c = *sim::scenario_defaults(scenario);
  c.duration_s = duration;
  c.seed = 11;
  return c;
}

/// A time in ns since the epoch as the ground-truth files write it: seconds with nine decimals.
std::string time_key(std::int64_t ns) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%lld.%09lld", static_cast<long long>(ns / 1'000'000'000), static_cast<long long>(ns % 1'000'000'000));
  return buf;
}

/// The first three numbers after the time of each row of a ground-truth CSV, by the time's
/// text (groundtruth_geo.csv: latitude, longitude, height; groundtruth_antenna.csv: x, y, z).
std::map<std::string, Eigen::Vector3d> csv_by_time(const std::filesystem::path& path, std::string* header = nullptr) {
  std::map<std::string, Eigen::Vector3d> out;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  if (header) *header = line;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string t, a, b, c;
    std::getline(ss, t, ',');
    std::getline(ss, a, ',');
    std::getline(ss, b, ',');
    std::getline(ss, c, ',');
    out[t] = {std::stod(a), std::stod(b), std::stod(c)};
  }
  return out;
}

void noise_off(sim::SimConfig& c) {
  c.sensor.range_noise_m = 0;
  c.sensor.dropout = 0;
  c.gps.sigma_h_m = 0;
  c.gps.sigma_v_m = 0;
}

/// Packet-level losses the decoder counted (point-level filters such as zero_range are not losses).
std::uint64_t packet_losses(const pceslam::test::Decoded& d) {
  std::uint64_t n = d.stats.gaps + d.stats.missing_packets + d.stats.duplicates + d.stats.late + d.stats.out_of_order;
  for (std::size_t i = 0; i < drv::kDropReasonCount; ++i) {
    const auto r = static_cast<drv::DropReason>(i);
    if (r == drv::DropReason::zero_range || r == drv::DropReason::below_min_range ||
        r == drv::DropReason::above_max_range || r == drv::DropReason::partial_sweep || r == drv::DropReason::nmea_empty) {
      continue;  // not packets: no return, range filter, the first and last sweep, no sentence yet
    }
    n += d.stats.drops[r] + d.source.drops[r];
  }
  return n + d.stats.time_jumps;
}

std::vector<std::pair<std::int64_t, std::int64_t>> read_sweeps_csv(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::string line;
  std::getline(in, line);
  std::vector<std::pair<std::int64_t, std::int64_t>> out;
  auto ns = [](const std::string& s) {
    const auto dot = s.find('.');
    return std::stoll(s.substr(0, dot)) * 1'000'000'000LL + std::stoll(s.substr(dot + 1));
  };
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string idx, a, b;
    std::getline(ss, idx, ',');
    std::getline(ss, a, ',');
    std::getline(ss, b, ',');
    out.emplace_back(ns(a), ns(b));
  }
  return out;
}

/// Median and 90th percentile distance of sweep points (put in the world by the true pose at
/// each point's own time) to the world's static surfaces.
/// Where a decoded point is placed from: the sensor's pose for it.
using Placement = std::function<sim::Pose(const drv::Sweep&, const drv::Point&)>;

/// Median and p90 distance of every `stride`-th point to the world's static surfaces, each
/// point placed with `place` (default: the sensor's true pose at the point's own time).
std::pair<double, double> surface_distance(const sim::Drive& drive, const std::vector<drv::Sweep>& sweeps, std::size_t stride,
                                           Placement place = {}) {
  if (!place) {
    place = [&drive](const drv::Sweep&, const drv::Point& p) {
      return drive.sensor_pose(static_cast<double>(p.stamp_ns - drive.start_ns()) * 1e-9);
    };
  }
  std::vector<double> d;
  for (const auto& s : sweeps) {
    for (std::size_t i = 0; i < s.points.size(); i += stride) {
      const auto& p = s.points[i];
      const sim::Pose pose = place(s, p);
      d.push_back(drive.world().distance_to_surface(pose.p + pose.q * Eigen::Vector3d(p.x, p.y, p.z), 5.0));
    }
  }
  REQUIRE(d.size() > 1000);
  std::sort(d.begin(), d.end());
  return {d[d.size() / 2], d[d.size() * 9 / 10]};
}

}  // namespace

TEST_CASE("a static sensor's points lie on the world's surfaces", "[sim][drive]") {
  auto c = quiet_config("demo", 0.5);
  noise_off(c);
  c.route.max_speed_mps = 0;
  c.world.traffic = 0;
  const sim::Drive drive(c);
  const auto dir = scratch_dir("sim-static");
  const auto sum = drive.write(dir);
  CHECK(sum.data_packets == 376);  // 0.5 s / 1327.104 us
  const auto d = decode_capture(dir / "drive.pcap", {});
  REQUIRE(d.sweeps.size() >= 3);
  CHECK(packet_losses(d) == 0);
  const auto [median, p90] = surface_distance(drive, d.sweeps, 7);
  INFO("median " << median << " p90 " << p90);
  CHECK(median < 0.01);
  CHECK(median < 0.003);  // 2 mm range quantisation and the 0.01 degree azimuth dominate
  CHECK(p90 < 0.01);
}

TEST_CASE("a moving sensor's points lie on the surfaces when placed at their own times", "[sim][drive]") {
  auto c = quiet_config("demo", 2.0);
  noise_off(c);
  c.world.traffic = 0;
  c.sensor.start_azimuth_deg = 90;
  // Fast and turning: start on the first corner's approach at speed.
  const sim::Drive drive(c);
  const auto dir = scratch_dir("sim-moving");
  drive.write(dir);
  const auto d = decode_capture(dir / "drive.pcap", {});
  REQUIRE(d.sweeps.size() >= 15);
  CHECK(packet_losses(d) == 0);
  const auto [median, p90] = surface_distance(drive, d.sweeps, 11);
  INFO("median " << median << " p90 " << p90);
  CHECK(median < 0.01);
  CHECK(p90 < 0.02);
  // Placed at the sweep's start pose instead (no motion correction), the points move off the surfaces.
  std::vector<drv::Sweep> moving;
  for (const auto& s : d.sweeps) {
    if (s.index >= 12) moving.push_back(s);  // once the car is moving
  }
  const auto at_start = surface_distance(drive, moving, 11, [&drive](const drv::Sweep& s, const drv::Point&) {
    return drive.sensor_pose(static_cast<double>(s.start_ns - drive.start_ns()) * 1e-9);
  });
  CHECK(at_start.second > 2 * p90);
}

TEST_CASE("a shaking, rolling sensor's points lie on the surfaces when placed at their own times", "[sim][drive][motion]") {
  // rough: the body rolls and pitches with the acceleration and the roof vibrates up to 30 Hz;
  // the points are where the ray met the world at the firing's own pose (the packet's 1.3 ms
  // interpolated), so the decoder and groundtruth.tum agree through all of it.
  auto c = quiet_config("rough", 14.0);
  noise_off(c);
  c.world.traffic = 0;
  c.motion.vibration_m = 0.004;  // twice rough's, so that the check below sees it
  c.motion.vibration_deg = 0.1;
  const sim::Drive drive(c);
  const auto dir = scratch_dir("sim-rough");
  drive.write(dir);
  const auto d = decode_capture(dir / "drive.pcap", {});
  REQUIRE(d.sweeps.size() >= 130);
  CHECK(packet_losses(d) == 0);
  std::vector<drv::Sweep> moving(d.sweeps.end() - 40, d.sweeps.end());  // the last 4 s, under way
  const auto [median, p90] = surface_distance(drive, moving, 11);
  INFO("median " << median << " p90 " << p90);
  CHECK(median < 0.01);
  CHECK(p90 < 0.02);
  // The same points placed with the body rigid (the drive without its motion) miss the surfaces.
  auto rigid_cfg = c;
  rigid_cfg.motion = sim::MotionConfig{};
  const sim::Drive rigid(rigid_cfg);
  const auto as_rigid = surface_distance(drive, moving, 11, [&](const drv::Sweep&, const drv::Point& p) {
    return rigid.sensor_pose(static_cast<double>(p.stamp_ns - drive.start_ns()) * 1e-9);
  });
  INFO("rigid: p90 " << as_rigid.second);
  CHECK(as_rigid.second > 1.5 * p90);
}

TEST_CASE("sweeps and point times agree with sweeps.csv and groundtruth.tum", "[sim][drive]") {
  auto c = quiet_config("urban-loop", 1.5);
  const sim::Drive drive(c);
  const auto dir = scratch_dir("sim-sweeps");
  const auto sum = drive.write(dir);
  const auto truth = read_sweeps_csv(dir / "sweeps.csv");
  REQUIRE(truth.size() == sum.sweeps);
  const auto d = decode_capture(dir / "drive.pcap", {});
  CHECK(packet_losses(d) == 0);
  REQUIRE(d.sweeps.size() == truth.size());
  std::map<std::int64_t, std::int64_t> by_start(truth.begin(), truth.end());
  for (const auto& s : d.sweeps) {
    REQUIRE(by_start.count(s.start_ns) == 1);
    CHECK(by_start[s.start_ns] == s.end_ns);
    CHECK(s.rpm == Approx(600.0).epsilon(0.002));
    for (const auto& p : s.points) {
      if (p.stamp_ns < s.start_ns || p.stamp_ns >= s.end_ns) FAIL("point time outside its sweep");
    }
  }
  // groundtruth.tum holds a pose at every sweep start.
  std::ifstream tum(dir / "groundtruth.tum");
  std::set<std::string> stamps;
  std::string line;
  while (std::getline(tum, line)) {
    if (!line.empty() && line[0] != '#') stamps.insert(line.substr(0, line.find(' ')));
  }
  for (const auto& [a, b] : truth) {
    CHECK(stamps.count(time_key(a)) == 1);
  }
  CHECK(stamps.size() >= 150);  // and 100 Hz
}

TEST_CASE("every scenario decodes without a lost packet at the simulated rate", "[sim][drive]") {
  for (const auto& [name, rpm, mode, profile] :
       {std::tuple{"urban-loop", 600.0, "strongest", "ideal"}, std::tuple{"parking", 300.0, "last", "ideal"},
        std::tuple{"tunnel", 1200.0, "strongest", "ideal"}, std::tuple{"repeated-streets", 900.0, "dual", "ideal"},
        std::tuple{"demo", 600.0, "dual", "ideal"}, std::tuple{"rough", 600.0, "strongest", "ideal"},
        std::tuple{"city", 1200.0, "last", "ideal"}, std::tuple{"highway", 600.0, "strongest", "ideal"},
        // Every imperfection on (`--profile real`): the unit's calibration and clock, the mount,
        // the body, the surfaces, glass, humps and potholes.
        std::tuple{"urban-loop", 600.0, "dual", "real"}, std::tuple{"parking", 600.0, "strongest", "real"},
        std::tuple{"city", 600.0, "last", "real"}, std::tuple{"highway", 1200.0, "strongest", "real"}}) {
    INFO(name << ", --profile " << profile);
    auto c = quiet_config(name, 1.2);
    REQUIRE_NOTHROW(sim::apply_profile(c, profile));
    c.sensor.rpm = rpm;
    c.sensor.return_mode = mode;
    const sim::Drive drive(c);
    const auto dir = scratch_dir(std::string("sim-") + name);
    const auto sum = drive.write(dir);
    const auto d = decode_capture(dir / "drive.pcap", {});
    CHECK(packet_losses(d) == 0);
    CHECK(d.stats.data_packets == sum.data_packets);
    CHECK(d.stats.position_packets == sum.position_packets);
    REQUIRE(d.stats.return_mode);
    CHECK(std::string(drv::to_string(*d.stats.return_mode)) == mode);
    REQUIRE(!d.sweeps.empty());
    for (const auto& s : d.sweeps) CHECK(s.rpm == Approx(rpm).epsilon(0.003));
    CHECK(d.stats.valid_fixes > 0);
    CHECK(d.stats.pps == drv::PpsStatus::locked);
    CHECK(d.stats.gps_time);
    // The packet rate: 754/s single, 1507/s dual.
    const double per_s = static_cast<double>(sum.data_packets) / sum.sim_seconds;
    CHECK(per_s == Approx(std::string(mode) == "dual" ? 1507.0 : 753.5).epsilon(0.002));
    if (std::string(mode) == "dual") {
      // Edges split the beam: some firings report two different returns.
      std::size_t two = 0;
      for (const auto& s : d.sweeps) {
        for (const auto& p : s.points) {
          // Flagged second-strongest, or strongest but not last: the firing had two returns.
          two += (p.return_type & static_cast<std::uint8_t>(drv::ReturnFlag::second_strongest)) != 0 ||
                 p.return_type == static_cast<std::uint8_t>(drv::ReturnFlag::strongest);
        }
      }
      CHECK(two > 100);
    }
  }
}

TEST_CASE("NMEA positions match groundtruth_geo.csv within the configured noise", "[sim][gps]") {
  SECTION("noise off: to the sentence's resolution") {
    auto c = quiet_config("demo", 3.2);
    noise_off(c);
    c.gps.rate_hz = 10;
    const sim::Drive drive(c);
    const auto dir = scratch_dir("sim-gps");
    drive.write(dir);
    // groundtruth_geo.csv by time.
    const auto geo = csv_by_time(dir / "groundtruth_geo.csv");
    const GeographicLib::LocalCartesian enu(c.gps.origin_lat_deg, c.gps.origin_lon_deg, c.gps.origin_alt_m);
    const auto d = decode_capture(dir / "drive.pcap", {});
    REQUIRE(d.fixes.size() > 20);
    std::size_t matched = 0, with_altitude = 0;
    for (const auto& f : d.fixes) {
      REQUIRE(f.utc_ns);
      const std::int64_t t = *f.utc_ns;
      const auto it = geo.find(time_key(t));
      if (it == geo.end()) continue;
      ++matched;
      double e = 0, n = 0, u = 0;
      enu.Forward(f.latitude_deg, f.longitude_deg, f.altitude_m.value_or(it->second[2]), e, n, u);
      double te = 0, tn = 0, tu = 0;
      enu.Forward(it->second[0], it->second[1], it->second[2], te, tn, tu);
      CHECK(std::hypot(e - te, n - tn) < 0.002);  // 1e-7 minutes of arc is 0.2 mm
      if (f.altitude_m) {
        ++with_altitude;
        CHECK(std::abs(u - tu) < 0.002);
      }
    }
    CHECK(matched > 20);
    CHECK(with_altitude > 10);  // GGA: the altitude was compared, not skipped
  }
  SECTION("default noise: 1.5 m per axis, drifting slowly") {
    auto c = quiet_config("urban-loop", 1800.0);
    const sim::Drive drive(c);
    const auto epochs = drive.gps_epochs();
    REQUIRE(epochs.size() >= 1799);
    const GeographicLib::LocalCartesian enu(c.gps.origin_lat_deg, c.gps.origin_lon_deg, c.gps.origin_alt_m);
    std::vector<Eigen::Vector2d> e2;
    double sq = 0, lag = 0;
    for (const auto& e : epochs) {
      REQUIRE(e.fix);
      const auto p = drive.sensor_pose(static_cast<double>(e.utc_ns - drive.start_ns()) * 1e-9).p;
      double x = 0, y = 0, z = 0;
      enu.Forward(e.lat, e.lon, e.alt, x, y, z);
      e2.emplace_back(x - p.x(), y - p.y());
    }
    for (std::size_t i = 0; i < e2.size(); ++i) {
      sq += e2[i].squaredNorm() / 2.0;
      if (i > 0) lag += e2[i].dot(e2[i - 1]) / 2.0;
    }
    const double sigma = std::sqrt(sq / static_cast<double>(e2.size()));
    const double corr = lag / sq;
    INFO("sigma " << sigma << " lag-1 correlation " << corr);
    CHECK(sigma > 0.9);
    CHECK(sigma < 2.2);
    CHECK(corr > 0.6);  // 80 % of the variance drifts with tau = 60 s
    // GGA reports HDOP and satellites consistent with it.
    CHECK(epochs[5].gga.find(",1,09,1.5,") != std::string::npos);
  }
}

TEST_CASE("the tunnel has no GPS fix inside and for reacquire_s after it", "[sim][gps]") {
  auto c = quiet_config("tunnel", 0.0);
  c.route.length_m = 400;
  c.world.tunnel_length_m = 150;  // 125 m approach, tunnel from x = 125 to 275
  const sim::Drive drive(c);
  const auto epochs = drive.gps_epochs();
  std::size_t inside = 0, before = 0;
  for (const auto& e : epochs) {
    const double t = static_cast<double>(e.utc_ns - drive.start_ns()) * 1e-9;
    const double x = drive.sensor_pose(t).p.x();
    if (x > 126 && x < 274) {
      ++inside;
      CHECK_FALSE(e.fix);
      CHECK(e.rmc.find(",V,") != std::string::npos);
      CHECK(e.gga.find(",0,00,") != std::string::npos);
    }
    if (x < 120) {
      ++before;
      CHECK(e.fix);
    }
    const double x_back = drive.sensor_pose(t - c.gps.reacquire_s + 0.2).p.x();
    if (x > 276 && x_back < 274) CHECK_FALSE(e.fix);
    if (x > 276 && drive.sensor_pose(t - c.gps.reacquire_s - 0.2).p.x() > 276) CHECK(e.fix);
  }
  CHECK(inside >= 8);
  CHECK(before >= 5);
}

TEST_CASE("configured GPS outages drop the fix, and the time stays", "[sim][gps]") {
  auto c = quiet_config("demo", 12.0);
  c.gps.rate_hz = 2;
  c.gps.outages = "3-5,8-9.5";
  const sim::Drive drive(c);
  std::size_t lost = 0;
  for (const auto& e : drive.gps_epochs()) {
    const double t = static_cast<double>(e.utc_ns - drive.start_ns()) * 1e-9;
    const bool out = (t >= 3 && t < 5) || (t >= 8 && t < 9.5);
    CHECK(e.fix == !out);
    lost += out;
    // The receiver keeps time: RMC carries it with or without a fix.
    CHECK(e.rmc.rfind("$GPRMC,1000", 0) == 0);  // 10:00:00 to 10:00:12 UTC
  }
  CHECK(lost == 7);
}

namespace {

/// Data packet k of a drive as the decoder's header; the packet must be well formed.
drv::DataPacketHeader header_of(const std::array<std::uint8_t, drv::kDataPacketSize>& bytes) {
  const auto h = drv::parse_data_packet(bytes);
  REQUIRE(h);
  return *h;
}

/// Distance (2 mm units) and reflectivity of block b, channel c.
std::pair<std::uint16_t, std::uint8_t> channel_of(const std::array<std::uint8_t, drv::kDataPacketSize>& p, std::size_t b,
                                                  std::size_t c) {
  const std::size_t at = b * drv::kBlockSize + 4 + 3 * c;
  return {static_cast<std::uint16_t>(p[at] | (p[at + 1] << 8)), p[at + 2]};
}

}  // namespace

namespace {

/// Every `packet_step`-th data packet of `drive` decoded, and of its points every `point_step`-th
/// (from the packet's index mod point_step): the ray again from the point's laser origin (with its
/// vertical offset) through the point, cast in the world at the point's time; f(hit, decoded
/// range, the ray's direction in the world, the decoded point).
template <class F>
void recast_points(const sim::Drive& drive, std::uint64_t packet_step, std::size_t point_step, F&& f) {
  const drv::LaserTable& table = drv::laser_table(drv::SensorModel::vlp16);
  const drv::DataPacketDecoder decoder(drv::SensorModel::vlp16, {});
  std::vector<drv::Point> points;
  drv::DropCounters drops;
  for (std::uint64_t k = 0; k < drive.packet_count(); k += packet_step) {
    const auto bytes = drive.data_packet(k);
    points.clear();
    decoder.decode(header_of(bytes), bytes, drive.packet_time_ns(k), 0, drv::kBlocksPerPacket, points, drops);
    for (std::size_t i = k % point_step; i < points.size(); i += point_step) {
      const drv::Point& p = points[i];
      const auto laser = static_cast<std::size_t>(
          std::find(table.ring.begin(), table.ring.begin() + 16, p.ring) - table.ring.begin());
      REQUIRE(laser < 16);
      const Eigen::Vector3d origin(0, 0, table.vertical_offset_m[laser]);
      const Eigen::Vector3d q(p.x, p.y, p.z);
      const double range = (q - origin).norm();
      const sim::Pose pose = drive.sensor_pose(static_cast<double>(p.stamp_ns - drive.start_ns()) * 1e-9);
      const Eigen::Vector3d dir = pose.q * ((q - origin) / range);
      f(drive.world().cast(pose.p + pose.q * origin, dir, 130.0), range, dir, p);
    }
  }
}

}  // namespace

TEST_CASE("each decoded point is where its own laser's ray meets the world", "[sim][drive]") {
  // The ray again from the laser's own origin (with its vertical offset) through the decoded point,
  // cast in the world at the point's time: it must end at the decoded range.
  auto c = quiet_config("demo", 1.0);
  noise_off(c);
  c.world.traffic = 0;
  c.sensor.start_azimuth_deg = 90;
  const sim::Drive drive(c);
  std::vector<double> err;
  std::size_t missed = 0;
  recast_points(drive, 3, 13, [&](const std::optional<sim::Hit>& hit, double range, const Eigen::Vector3d&, const drv::Point&) {
    if (!hit) {
      ++missed;  // past an edge the decoded azimuth does not reach
      return;
    }
    err.push_back(std::abs(hit->distance - range));
  });
  REQUIRE(err.size() > 5000);
  CHECK(missed < err.size() / 100);
  std::sort(err.begin(), err.end());
  const double median = err[err.size() / 2], p90 = err[err.size() * 9 / 10];
  INFO("median " << median << " p90 " << p90 << " of " << err.size());
  CHECK(median < 0.002);  // without the vertical offsets: 12.7 mm
  CHECK(p90 < 0.005);
}

TEST_CASE("open squares: blocks without buildings, as many as world.open_squares says", "[sim][drive][square]") {
  // Horizontal rays all round from the start, 2 m up: facades where the blocks are built, none
  // where every block is a square (lamp posts and trees stand there).
  const auto facades = [](double squares) {
    auto c = *sim::scenario_defaults("urban-loop");
    c.world.open_squares = squares;
    c.world.traffic = 0;
    const sim::Drive drive(c);
    const auto start = drive.trajectory().state(0).position;
    const Eigen::Vector3d origin(start.x(), start.y(), drive.world().terrain().height(start.x(), start.y()) + 2.0);
    int n = 0;
    for (int a = 0; a < 720; ++a) {
      const double yaw = a * std::numbers::pi / 360;
      const auto hit = drive.world().cast(origin, {std::cos(yaw), std::sin(yaw), 0.0}, 200.0);
      n += hit && hit->material == sim::Material::facade ? 1 : 0;
    }
    return n;
  };
  const int built = facades(0.0), some = facades(0.5), none = facades(1.0);
  INFO("facade hits of 720: " << built << " built, " << some << " with half the blocks squares, " << none << " all squares");
  CHECK(built > 300);
  CHECK(none == 0);
  CHECK(some < built);
}

TEST_CASE("a tree's crown is porous: its returns come from within it, deeper by world.foliage_depth_m on average",
          "[sim][drive][foliage]") {
  auto c = quiet_config("demo", 2.0);
  noise_off(c);
  c.world.traffic = 0;
  c.world.trees = 1.0;
  c.world.foliage_depth_m = 0.3;
  const sim::Drive drive(c);
  std::vector<double> depth, other;
  recast_points(drive, 2, 1, [&](const std::optional<sim::Hit>& hit, double range, const Eigen::Vector3d&, const drv::Point&) {
    if (hit) (hit->material == sim::Material::foliage ? depth : other).push_back(range - hit->distance);
  });
  REQUIRE(depth.size() > 2000);
  // Within 1.5 m behind the crown's surface, but for the beams that graze its edge and return
  // from what is behind it.
  double mean = 0;
  std::size_t within = 0;
  for (const double d : depth) {
    if (d < -0.005 || d > 1.505) continue;
    mean += d;
    ++within;
  }
  mean /= static_cast<double>(within);
  INFO(depth.size() << " returns from crowns, " << within << " within 1.5 m of the surface, mean depth " << mean);
  CHECK(within > depth.size() * 95 / 100);
  CHECK(mean == Approx(0.3 * (1 - std::exp(-1.5 / 0.3))).margin(0.03));  // the exponential's mean, cut at 1.5 m
  // Everything else where its surface is.
  std::sort(other.begin(), other.end(), [](double a, double b) { return std::abs(a) < std::abs(b); });
  CHECK(std::abs(other[other.size() / 2]) < 0.002);
}

TEST_CASE("the detection floor: no return fainter than a 1 % target at sensor.range_1pct_m, every brighter one kept",
          "[sim][drive][floor]") {
  // A floor at 25 m bites on the demo's asphalt beyond 5-10 m. A return's reported reflectivity
  // is its own, rounded, plus up to 1 of jitter: a point is surely faint when it reports 1.5
  // under (range / 25 m)^2 per cent, surely bright when 1.5 over.
  const auto points = [](double floor_m, std::size_t& faint, std::size_t& bright) {
    auto c = quiet_config("demo", 1.0);
    noise_off(c);
    c.world.traffic = 0;
    c.sensor.range_1pct_m = floor_m;
    const sim::Drive drive(c);
    std::size_t n = 0;
    faint = bright = 0;
    recast_points(drive, 1, 1, [&](const std::optional<sim::Hit>&, double range, const Eigen::Vector3d&, const drv::Point& p) {
      ++n;
      if (p.intensity > 100) return;  // retro-reflectors: always returned
      const double threshold = (range / 25.0) * (range / 25.0);
      faint += p.intensity + 1.5 < threshold ? 1U : 0U;
      bright += p.intensity - 1.5 > threshold ? 1U : 0U;
    });
    return n;
  };
  std::size_t faint0 = 0, bright0 = 0, faint = 0, bright = 0;
  const std::size_t all = points(0.0, faint0, bright0), kept = points(25.0, faint, bright);
  INFO(all << " returns without a floor (" << faint0 << " faint, " << bright0 << " bright), " << kept << " with it (" << faint
           << " faint, " << bright << " bright)");
  REQUIRE(faint0 > 5000);
  CHECK(faint == 0);
  CHECK(bright >= bright0);  // a few more: a split beam whose brighter return was faint reports the other
  CHECK(kept <= all - faint0);
}

TEST_CASE("a wet road returns less, as Lekner and Dorf's film says at each incidence", "[sim][drive][wet]") {
  // The film's share: known values (n = 1.33; 0.25 asphalt), then in the data: every asphalt
  // return of the wet drive is the dry one's times the share at its incidence (the jitter is
  // the same draw in both, rounding half a unit each).
  CHECK(sim::wet_share(0.25, 1.0) == Approx(0.6155).margin(5e-4));
  CHECK(sim::wet_share(0.25, std::cos(80.0 * std::numbers::pi / 180)) == Approx(0.2734).margin(5e-4));
  CHECK(sim::wet_share(0.25, std::cos(85.0 * std::numbers::pi / 180)) == Approx(0.1116).margin(5e-4));
  CHECK(sim::wet_share(0.0, 1.0) == Approx(0.9603 / 1.7689).margin(5e-4));  // no bounces
  const auto drive_with = [](bool wet) {
    auto c = quiet_config("demo", 0.5);
    noise_off(c);
    c.world.traffic = 0;
    c.world.asphalt_albedo = 1.0;  // bright enough that rounding does not hide the share
    c.world.wet_road = wet;
    return c;
  };
  const sim::Drive dry(drive_with(false)), wet(drive_with(true));
  std::vector<std::pair<double, std::uint8_t>> expected;  // the share at the incidence, the dry reflectivity
  recast_points(dry, 1, 1, [&](const std::optional<sim::Hit>& hit, double, const Eigen::Vector3d& dir, const drv::Point& p) {
    const bool asphalt = hit && hit->material == sim::Material::asphalt;
    expected.emplace_back(asphalt ? sim::wet_share(1.0, -hit->normal.dot(dir)) : 1.0, p.intensity);
  });
  std::size_t i = 0, asphalt = 0, off = 0;
  double sum_share = 0;
  recast_points(wet, 1, 1, [&](const std::optional<sim::Hit>&, double, const Eigen::Vector3d&, const drv::Point& p) {
    REQUIRE(i < expected.size());
    const auto [share, dry_reflectivity] = expected[i++];
    if (share == 1.0) {
      off += p.intensity != dry_reflectivity ? 1U : 0U;  // everything else as it was
      return;
    }
    ++asphalt;
    sum_share += share;
    off += std::abs(p.intensity - share * dry_reflectivity) > 2.0 ? 1U : 0U;
  });
  INFO(asphalt << " asphalt returns, mean share " << sum_share / static_cast<double>(asphalt) << ", " << off << " off");
  CHECK(i == expected.size());
  REQUIRE(asphalt > 5000);
  CHECK(sum_share / static_cast<double>(asphalt) < 0.6);
  CHECK(off < expected.size() / 1000);
}

TEST_CASE("black cars: world.dark_cars of the parked and the moving ones, the same cars in the same places", "[sim][drive][paint]") {
  // From above, every 0.5 m over the town: the roofs of parked cars by their paint; and the
  // moving vehicles' materials.
  const auto count = [](double dark, std::size_t& parked_dark, std::size_t& parked, std::size_t& moving_dark, std::size_t& moving) {
    auto c = *sim::scenario_defaults("urban-loop");
    c.world.dark_cars = dark;
    const sim::Drive drive(c);
    const sim::World& w = drive.world();
    parked_dark = parked = moving_dark = moving = 0;
    for (double x = w.min().x(); x < w.max().x(); x += 0.5) {
      for (double y = w.min().y(); y < w.max().y(); y += 0.5) {
        const auto h = w.cast({x, y, 100.0}, {0, 0, -1}, 200.0);
        if (!h) continue;
        parked += h->material == sim::Material::car || h->material == sim::Material::dark_car ? 1U : 0U;
        parked_dark += h->material == sim::Material::dark_car ? 1U : 0U;
      }
    }
    for (const auto& m : w.movers()) {
      if (m.material == sim::Material::person) continue;
      ++moving;
      moving_dark += m.material == sim::Material::dark_car ? 1U : 0U;
    }
  };
  std::size_t pd0, p0, md0, m0, pd, p, md, m, pd1, p1, md1, m1;
  count(0.0, pd0, p0, md0, m0);
  count(0.3, pd, p, md, m);
  count(1.0, pd1, p1, md1, m1);
  INFO("roof samples " << p0 << ", dark " << pd0 << " / " << pd << " / " << pd1 << "; vehicles " << m0 << ", dark " << md0 << " / "
                       << md << " / " << md1);
  REQUIRE(p0 > 2000);
  CHECK(pd0 == 0);
  CHECK(p == p0);  // the same cars in the same places
  CHECK(p1 == p0);
  CHECK(pd1 == p1);
  CHECK(static_cast<double>(pd) / static_cast<double>(p) == Approx(0.3).margin(0.1));
  CHECK(md0 == 0);
  CHECK(md1 == m1);
  CHECK(m == m0);
}

TEST_CASE("dual returns: the even block holds the last return, the odd one the other", "[sim][drive]") {
  auto c = quiet_config("urban-loop", 0.4);
  c.sensor.return_mode = "dual";
  const sim::Drive drive(c);
  std::size_t both = 0, differ = 0;
  for (std::uint64_t k = 0; k < drive.packet_count(); ++k) {
    const auto p = drive.data_packet(k);
    const auto h = header_of(p);
    REQUIRE(h.return_mode == drv::ReturnMode::dual);
    for (std::size_t b = 0; b < drv::kBlocksPerPacket; b += 2) {
      REQUIRE(h.azimuth_cdeg[b] == h.azimuth_cdeg[b + 1]);
      for (std::size_t ch = 0; ch < drv::kChannelsPerBlock; ++ch) {
        const auto [last, last_refl] = channel_of(p, b, ch);
        const auto [other, other_refl] = channel_of(p, b + 1, ch);
        // One return is written twice, none is written nowhere.
        REQUIRE((last == 0) == (other == 0));
        if (last == 0) continue;
        ++both;
        if (last == other) {
          REQUIRE(last_refl == other_refl);
        } else {
          ++differ;
          REQUIRE(last > other);
        }
      }
    }
  }
  INFO(differ << " of " << both << " firings with two returns");
  CHECK(both > 100000);
  CHECK(differ > 100);
}

TEST_CASE("last and strongest differ only in which return they choose", "[sim][drive]") {
  auto c = quiet_config("urban-loop", 0.4);
  c.sensor.range_noise_m = 0;
  c.sensor.dropout = 0;
  c.sensor.return_mode = "last";
  const sim::Drive last(c);
  c.sensor.return_mode = "strongest";
  const sim::Drive strongest(c);
  REQUIRE(last.packet_count() == strongest.packet_count());
  std::size_t returns = 0, differ = 0;
  for (std::uint64_t k = 0; k < last.packet_count(); ++k) {
    const auto pl = last.data_packet(k), ps = strongest.data_packet(k);
    for (std::size_t b = 0; b < drv::kBlocksPerPacket; ++b) {
      for (std::size_t ch = 0; ch < drv::kChannelsPerBlock; ++ch) {
        const auto rl = channel_of(pl, b, ch).first, rs = channel_of(ps, b, ch).first;
        REQUIRE((rl == 0) == (rs == 0));
        returns += rl != 0;
        differ += rl != rs;
        if (rl < rs) FAIL("packet " << k << " block " << b << " channel " << ch << ": last " << rl << " < strongest " << rs);
      }
    }
  }
  CHECK(returns > 100000);
  CHECK(differ > 50);
}

TEST_CASE("RMC speed and course are the trajectory's, and the mode letter fits the fix", "[sim][gps]") {
  auto c = quiet_config("demo", 0.0);
  noise_off(c);
  c.gps.rate_hz = 5;
  const sim::Drive drive(c);
  std::size_t moving = 0;
  for (const auto& e : drive.gps_epochs()) {
    REQUIRE(e.fix);
    const auto parsed = drv::parse_nmea(e.rmc);
    REQUIRE(parsed);
    const auto& rmc = std::get<drv::RmcSentence>(*parsed);
    CHECK(rmc.mode == 'R');  // sigma_h 0: RTK fixed (GGA quality 4)
    CHECK(e.gga.find(",4,") != std::string::npos);
    const double t = static_cast<double>(e.utc_ns - drive.start_ns()) * 1e-9;
    const auto [s, v] = drive.trajectory().travel(t);
    REQUIRE(rmc.speed_mps);
    CHECK(*rmc.speed_mps == Approx(v).margin(0.01));
    if (v < 0.5) continue;
    ++moving;
    const double heading_deg = drive.trajectory().path().at(s).heading * 180.0 / std::numbers::pi;
    REQUIRE(rmc.course_deg);
    INFO("t " << t << " heading " << heading_deg << " course " << *rmc.course_deg);
    CHECK(std::abs(std::remainder(*rmc.course_deg - (90.0 - heading_deg), 360.0)) < 0.1);  // clockwise from north
  }
  CHECK(moving > 100);
  // Coarser receivers: differential, then autonomous; no fix is N.
  for (const auto& [sigma, mode, quality] : {std::tuple{0.3, 'D', ",2,"}, std::tuple{1.5, 'A', ",1,"}}) {
    auto cq = quiet_config("demo", 3.0);
    cq.gps.sigma_h_m = sigma;
    const auto epochs = sim::Drive(cq).gps_epochs();
    REQUIRE(!epochs.empty());
    const auto parsed = drv::parse_nmea(epochs.front().rmc);
    REQUIRE(parsed);
    CHECK(std::get<drv::RmcSentence>(*parsed).mode == mode);
    CHECK(epochs.front().gga.find(quality) != std::string::npos);
  }
  auto cn = quiet_config("demo", 3.0);
  cn.gps.outages = "0-10";
  const auto epochs = sim::Drive(cn).gps_epochs();
  REQUIRE(!epochs.empty());
  const auto parsed = drv::parse_nmea(epochs.front().rmc);
  REQUIRE(parsed);
  CHECK(std::get<drv::RmcSentence>(*parsed).mode == 'N');
  CHECK_FALSE(std::get<drv::RmcSentence>(*parsed).valid);
}

namespace {

/// The car's body on the ground under the sensor (m).
constexpr double kBodyLength = 4.6, kBodyWidth = 2.0, kBodyHeight = 1.6;

/// Two footprints (centre, heading, length, width) overlap: none of their sides separates them.
bool footprints_overlap(const Eigen::Vector2d& c1, double h1, double l1, double w1, const Eigen::Vector2d& c2, double h2,
                        double l2, double w2) {
  const Eigen::Vector2d u1(std::cos(h1), std::sin(h1)), v1(-u1.y(), u1.x());
  const Eigen::Vector2d u2(std::cos(h2), std::sin(h2)), v2(-u2.y(), u2.x());
  for (const Eigen::Vector2d& n : {u1, v1, u2, v2}) {
    const double r1 = 0.5 * l1 * std::abs(u1.dot(n)) + 0.5 * w1 * std::abs(v1.dot(n));
    const double r2 = 0.5 * l2 * std::abs(u2.dot(n)) + 0.5 * w2 * std::abs(v2.dot(n));
    if (std::abs((c2 - c1).dot(n)) > r1 + r2) return false;
  }
  return true;
}

bool overlap(const sim::MoverBox& a, const sim::MoverBox& b) {
  return footprints_overlap(a.centre.head<2>(), std::atan2(a.sin_yaw, a.cos_yaw), 2 * a.half.x(), 2 * a.half.y(),
                            b.centre.head<2>(), std::atan2(b.sin_yaw, b.cos_yaw), 2 * b.half.x(), 2 * b.half.y());
}

/// Static geometry inside the body resting on the terrain at `st`: rays across it at three heights
/// (trunks, poles, walls, cars) and down through it, which must reach the bare ground (kerbs, bonnets).
std::optional<std::string> static_inside(const sim::World& w, const sim::PathState& st) {
  const sim::Pose body = sim::pose_on_terrain(st, w.terrain(), 0.0);
  const double hl = 0.5 * kBodyLength, hw = 0.5 * kBodyWidth;
  std::vector<Eigen::Vector3d> across, along, down;
  for (const double z : {0.3, 0.9, kBodyHeight - 0.05}) {
    for (double x = -hl; x <= hl + 1e-9; x += 0.2) across.emplace_back(x, hw, z);
    for (double y = -hw; y <= hw + 1e-9; y += 0.5) along.emplace_back(-hl, y, z);
  }
  for (double x = -hl; x <= hl + 1e-9; x += 0.5) {
    for (double y = -hw; y <= hw + 1e-9; y += 0.5) down.emplace_back(x, y, kBodyHeight);
  }
  std::optional<std::string> found;
  auto cast = [&](const std::vector<Eigen::Vector3d>& local, const Eigen::Vector3d& local_dir, double length, bool to_ground) {
    std::array<Eigen::Vector3d, 16> o, d;
    std::array<std::optional<sim::Hit>, 16> hits;
    for (std::size_t first = 0; first < local.size() && !found; first += 16) {
      const std::size_t n = std::min<std::size_t>(16, local.size() - first);
      for (std::size_t i = 0; i < n; ++i) {
        o[i] = body.p + body.q * local[first + i];
        d[i] = body.q * local_dir;
      }
      w.cast16(o.data(), d.data(), n, to_ground ? length + 0.3 : length, {}, hits.data());
      for (std::size_t i = 0; i < n && !found; ++i) {
        std::ostringstream what;
        const Eigen::Vector3d at = hits[i] ? Eigen::Vector3d(o[i] + hits[i]->distance * d[i]) : o[i];
        const double above = at.z() - w.terrain().height(at.x(), at.y());
        if (to_ground && !hits[i]) what << "no ground under";
        else if (to_ground && above > 0.05) what << "something " << above << " m above the ground in";
        else if (!to_ground && hits[i]) what << "a surface (material " << static_cast<int>(hits[i]->material) << ") in";
        else continue;
        what << " the body at (" << at.x() << ", " << at.y() << ", " << at.z() << ")";
        found = what.str();
      }
    }
  };
  cast(across, {0, -1, 0}, kBodyWidth, false);
  cast(along, {1, 0, 0}, kBodyLength, false);
  cast(down, {0, 0, -1}, kBodyHeight, true);
  return found;
}

/// Everything that gets in the way of the route of `drive` (first few, with where): static geometry
/// in the car's body every 0.25 m, moving vehicles in it as they pass, moving vehicles in each other.
std::vector<std::string> collisions(const sim::Drive& drive) {
  std::vector<std::string> out;
  const sim::Trajectory& traj = drive.trajectory();
  const sim::World& world = drive.world();
  for (double s = 0; s <= traj.length() && out.size() < 5; s += 0.25) {  // the reverse leg too
    if (auto what = static_inside(world, traj.at(s))) out.push_back("s = " + std::to_string(s) + " m: " + *what);
  }
  std::vector<sim::MoverBox> boxes;
  for (double t = 0; t <= traj.duration() && out.size() < 10; t += 0.05) {
    const sim::PathState st = traj.state(t);
    world.movers_at(t, {st.position.x(), st.position.y(), 0}, 20.0, boxes);
    for (const auto& b : boxes) {
      if (footprints_overlap(st.position, st.heading, kBodyLength, kBodyWidth, b.centre.head<2>(),
                             std::atan2(b.sin_yaw, b.cos_yaw), 2 * b.half.x(), 2 * b.half.y())) {
        out.push_back("t = " + std::to_string(t) + " s: a moving vehicle in the car");
      }
    }
  }
  // The traffic among itself, for an hour (a faster vehicle would have caught up by then).
  for (double t = 0; t <= 3600 && out.size() < 15; t += 0.25) {
    world.movers_at(t, Eigen::Vector3d::Zero(), 1e9, boxes);
    for (std::size_t i = 0; i < boxes.size(); ++i) {
      for (std::size_t j = i + 1; j < boxes.size(); ++j) {
        if (overlap(boxes[i], boxes[j])) {
          out.push_back("t = " + std::to_string(t) + " s: moving vehicles " + std::to_string(i) + " and " + std::to_string(j) +
                        " overlap");
        }
      }
    }
  }
  return out;
}

}  // namespace

TEST_CASE("nothing stands in the way of any scenario's route, and the traffic keeps its distance", "[sim][drive]") {
  for (const auto& name : sim::scenario_names()) {
    // {seed, world_seed}: the last one puts seed 1's traffic into seed 11's streets.
    for (const auto& [seed, world_seed] : {std::pair{1ULL, 0ULL}, std::pair{11ULL, 0ULL}, std::pair{1ULL, 11ULL}}) {
      auto c = *sim::scenario_defaults(name);
      c.seed = seed;
      c.world_seed = world_seed;
      c.duration_s = 0;
      const sim::Drive drive(c);
      const auto found = collisions(drive);
      std::string list;
      for (const auto& f : found) list += "\n  " + f;
      INFO(name << " seed " << seed << " world_seed " << world_seed << list);
      CHECK(found.empty());
    }
  }
}

TEST_CASE("highway lane changes: into the fast lane, held there, back, at their lateral acceleration, clear of the traffic",
          "[sim][drive][highway][lane]") {
  auto c = *sim::scenario_defaults("highway");
  c.route.lane_change_every_m = 1500;
  c.duration_s = 0;
  const sim::Drive drive(c);
  const auto& traj = drive.trajectory();
  std::vector<sim::Swerve> changes;
  for (const auto& w : traj.swerves()) {
    if (w.hold > 0) changes.push_back(w);
  }
  CHECK(changes.size() >= 2);
  {
    std::string list;
    for (const auto& f : collisions(drive)) list += "\n  " + f;
    INFO(list);
    CHECK(list.empty());
  }
  for (const auto& w : changes) {
    INFO("lane change at s = " << w.s0 << ", held " << w.hold << " m");
    CHECK(w.offset == Approx(3.5));
    CHECK(w.hold >= 150.0);
    CHECK(w.hold <= 400.0);
    // Held in the fast lane: 3.5 m left of the route, heading along it.
    for (double s = w.s0 + 0.5 * w.length + 1.0; s < w.s0 + 0.5 * w.length + w.hold; s += 10.0) {
      const auto lane = traj.path().at(s), car = traj.at(s);
      const Eigen::Vector2d left(-std::sin(lane.heading), std::cos(lane.heading));
      CHECK((car.position - lane.position).dot(left) == Approx(3.5).margin(1e-9));
      CHECK(car.heading == Approx(lane.heading).margin(1e-12));
    }
    // Out and back: the lateral acceleration at the speed limit peaks at the configured one.
    double peak = 0;
    for (double s = w.s0; s <= w.s0 + w.length + w.hold; s += 0.25) {
      peak = std::max(peak, std::abs(traj.at(s).curvature - traj.path().at(s).curvature) * c.route.max_speed_mps * c.route.max_speed_mps);
    }
    CHECK(peak == Approx(c.route.lane_change_accel_mps2).epsilon(0.03));
    CHECK((traj.at(w.s0 + w.length + w.hold + 1.0).position - traj.path().at(w.s0 + w.length + w.hold + 1.0).position).norm() < 1e-9);
  }
}

TEST_CASE("the car park with route.reverse_into_bay: past the bay, stopped, then rear first into it", "[sim][drive][reverse]") {
  auto c = *sim::scenario_defaults("parking");
  c.route.reverse_into_bay = true;
  c.duration_s = 0;
  const sim::Drive drive(c);
  const auto& traj = drive.trajectory();
  REQUIRE(traj.reverse_leg() != nullptr);
  {
    std::string list;
    for (const auto& f : collisions(drive)) list += "\n  " + f;
    INFO(list);
    CHECK(list.empty());
  }

  const double forward = traj.path().length();
  CHECK(traj.length() == Approx(forward + traj.reverse_leg()->path().length()));
  // Forward to the end of the route, standing; then backwards (negative speed) at 1.5 m/s at most.
  double t_end = 0, slowest = 0;
  for (double t = 0; t <= traj.duration(); t += 0.05) {
    const auto [s, v] = traj.travel(t);
    if (s <= forward) {
      CHECK(v >= 0.0);
      t_end = t;
    } else {
      CHECK(v <= 0.0);
      slowest = std::min(slowest, v);
      // The body faces away from where it goes: its heading against the direction of its motion.
      const double h = 0.02;
      if (t > t_end + 1.0 && t + h < traj.duration()) {
        const Eigen::Vector2d moved = traj.state(t + h).position - traj.state(t - h).position;
        if (moved.norm() > 1e-3) {
          const Eigen::Vector2d facing(std::cos(traj.state(t).heading), std::sin(traj.state(t).heading));
          CHECK(facing.dot(moved.normalized()) < -0.99);
        }
      }
    }
  }
  CHECK(slowest == Approx(-1.5).margin(0.01));
  // It ends in the bay, 2.7 m from the row's kerb, facing the aisle (+y), and stands there.
  const sim::PathState last = traj.state(traj.duration() + 5);
  CHECK(last.position.y() == Approx(52.7).margin(1e-6));
  CHECK(std::cos(last.heading) == Approx(0.0).margin(1e-6));
  CHECK(std::sin(last.heading) == Approx(1.0).margin(1e-6));
  CHECK(traj.travel(traj.duration() + 5).second == 0.0);
  // From facing down the aisle (-x, 180 degrees) to facing out of the bay (+y, 90 degrees).
  const auto yaw = [&](double t) { return std::atan2(std::sin(traj.state(t).heading), std::cos(traj.state(t).heading)); };
  CHECK(yaw(t_end) == Approx(std::numbers::pi).margin(1e-6));
  CHECK(yaw(traj.duration()) == Approx(std::numbers::pi / 2).margin(1e-6));
}

TEST_CASE("city: 5 km that come back, crossing their own path from other directions", "[sim][drive][city]") {
  const sim::Scenario sc = sim::build_scenario(*sim::scenario_defaults("city"));
  const double len = sc.route.length();
  CHECK(len >= 5000.0);
  CHECK(len <= 5100.0);
  // Places where two stretches of the route at least 200 m apart along it (either way round
  // the loop) pass within 1 m of each other, and the angle between them there.
  std::vector<sim::PathState> at;
  for (double s = 0; s < len; s += 1.0) at.push_back(sc.route.at(s));
  struct Crossing {
    Eigen::Vector2d where;
    double angle_deg;
  };
  std::vector<Crossing> crossings;
  for (std::size_t i = 0; i < at.size(); ++i) {
    for (std::size_t j = i + 200; j < at.size() && j + 200 < at.size() + i; ++j) {
      if ((at[i].position - at[j].position).norm() >= 1.0) continue;
      const bool known = std::any_of(crossings.begin(), crossings.end(), [&](const Crossing& c) { return (c.where - at[i].position).norm() < 20.0; });
      if (known) continue;
      const double turn = std::abs(std::remainder(at[i].heading - at[j].heading, 2 * std::numbers::pi));
      crossings.push_back({at[i].position, turn * 180.0 / std::numbers::pi});
    }
  }
  // (6, 3), (3, 3) and (1, 5) of its grid, each crossed at right angles.
  REQUIRE(crossings.size() == 3);
  const double pitch = 5100.0 / 46.0;
  for (const auto& c : crossings) {
    INFO("crossing at " << c.where.transpose() << ", " << c.angle_deg << " deg");
    CHECK(c.angle_deg == Approx(90.0).margin(1.0));
    const Eigen::Vector2d cell = c.where / pitch;
    CHECK(std::abs(cell.x() - std::round(cell.x())) * pitch < 3.0);  // at a junction: the lanes 2.5 m off its centre
    CHECK(std::abs(cell.y() - std::round(cell.y())) * pitch < 3.0);
  }
  // And it stops at junctions on the way.
  CHECK(sc.stops.size() >= 10);
}

TEST_CASE("highway: 6 km at 27.8 m/s in the slow lane, the central barrier on the left and the rail on the right", "[sim][drive][highway]") {
  auto c = *sim::scenario_defaults("highway");
  c.duration_s = 0;
  const sim::Drive drive(c);
  const sim::Trajectory& tr = drive.trajectory();
  CHECK(tr.path().length() == Approx(6000.0).margin(5.0));
  CHECK(tr.stops().empty());
  // Up to speed after 27.8 / 1.5 = 18.5 s, and it keeps it: the bends (1.5 km) ask 0.5 m/s^2.
  double slowest = 1e9;
  for (double t = 20.0; t < drive.duration() - 25.0; t += 1.0) slowest = std::min(slowest, tr.travel(t).second);
  CHECK(slowest == Approx(27.8).margin(0.01));
  // Level rays at 0.6 m from the lane, every 250 m (away from the overpasses' piers and the
  // noise wall's stretch): the barrier 6.5 m to the left (the lane's centre 6.75 m from the axis,
  // the barrier 0.5 m wide), the rail's beam 4.71 m to the right (at 11.5 m, 0.08 m thick).
  std::size_t barrier = 0, rail = 0, tried = 0;
  for (double s = 125.0; s < tr.path().length(); s += 250.0) {
    const sim::PathState st = tr.path().at(s);
    const Eigen::Vector2d left(-std::sin(st.heading), std::cos(st.heading));
    const double g = drive.world().terrain().height(st.position.x(), st.position.y());
    const Eigen::Vector3d o(st.position.x(), st.position.y(), g + 0.6);
    const Eigen::Vector3d l(left.x(), left.y(), 0.0);
    ++tried;
    if (const auto h = drive.world().cast(o, l, 30.0); h && std::abs(h->distance - 6.5) < 0.05 && h->material == sim::Material::concrete) ++barrier;
    if (const auto h = drive.world().cast(o, -l, 30.0); h && std::abs(h->distance - 4.71) < 0.05 && h->material == sim::Material::metal) ++rail;
  }
  INFO(barrier << " and " << rail << " of " << tried);
  CHECK(barrier >= tried - 1);  // a pier on the reserve may stand where a ray goes
  CHECK(rail >= tried - 1);
}

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

/// A TUM file's poses by stamp text.
std::map<std::string, sim::Pose> read_tum(const std::filesystem::path& path) {
  std::map<std::string, sim::Pose> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::stringstream ss(line);
    std::string t;
    sim::Pose p;
    double qx = 0, qy = 0, qz = 0, qw = 1;
    ss >> t >> p.p.x() >> p.p.y() >> p.p.z() >> qx >> qy >> qz >> qw;
    p.q = Eigen::Quaterniond(qw, qx, qy, qz);
    out[t] = p;
  }
  return out;
}

}  // namespace

TEST_CASE("a sensor mounted off-centre and tilted: the points, groundtruth.tum and the vehicle's pose agree", "[sim][drive][mount]") {
  auto c = quiet_config("demo", 6.0);
  noise_off(c);
  c.world.traffic = 0;
  c.sensor.mount_x_m = 0.8;
  c.sensor.mount_y_m = -0.3;
  c.sensor.mount_roll_deg = 1.5;
  c.sensor.mount_pitch_deg = -2.0;
  c.sensor.mount_yaw_deg = 3.0;
  const sim::Drive drive(c);
  const auto dir = scratch_dir("sim-mount");
  drive.write(dir);
  const auto d = decode_capture(dir / "drive.pcap", {});
  CHECK(packet_losses(d) == 0);
  const auto [median, p90] = surface_distance(drive, d.sweeps, 11);
  INFO("median " << median << " p90 " << p90);
  CHECK(median < 0.005);
  CHECK(p90 < 0.02);
  // Placed as if the sensor sat level above the vehicle's origin, the points miss the world.
  const auto level = surface_distance(drive, d.sweeps, 11, [&](const drv::Sweep&, const drv::Point& p) {
    sim::Pose v = drive.vehicle_pose(static_cast<double>(p.stamp_ns - drive.start_ns()) * 1e-9);
    v.p += v.q * Eigen::Vector3d(0, 0, c.sensor.mount_height_m);
    return v;
  });
  INFO("level mount assumed: p90 " << level.second);
  CHECK(level.second > 5 * p90);
  // groundtruth.tum = groundtruth_vehicle.tum * T_vehicle_sensor, at every stamp.
  const auto sensor = read_tum(dir / "groundtruth.tum"), vehicle = read_tum(dir / "groundtruth_vehicle.tum");
  REQUIRE(sensor.size() == vehicle.size());
  const Eigen::Quaterniond mount = Eigen::AngleAxisd(3.0 * kDeg, Eigen::Vector3d::UnitZ()) *
                                   Eigen::AngleAxisd(-2.0 * kDeg, Eigen::Vector3d::UnitY()) *
                                   Eigen::AngleAxisd(1.5 * kDeg, Eigen::Vector3d::UnitX());
  for (const auto& [t, v] : vehicle) {
    const auto& s = sensor.at(t);
    CHECK((v.p + v.q * Eigen::Vector3d(0.8, -0.3, 1.9) - s.p).norm() < 2e-6);
    CHECK((v.q * mount).angularDistance(s.q) < 1e-7);
  }
}

TEST_CASE("NMEA positions are the antenna's, at its lever arm from the sensor", "[sim][gps][mount]") {
  auto c = quiet_config("demo", 12.0);
  noise_off(c);
  c.gps.rate_hz = 10;
  c.gps.antenna_x_m = -0.5;
  c.gps.antenna_y_m = 0.4;
  c.gps.antenna_z_m = 2.2;
  const sim::Drive drive(c);
  const auto dir = scratch_dir("sim-antenna");
  drive.write(dir);
  std::string header;
  const auto antenna = csv_by_time(dir / "groundtruth_antenna.csv", &header);
  CHECK(header == "time_s,x_m,y_m,z_m,latitude_deg,longitude_deg,altitude_m");
  const GeographicLib::LocalCartesian enu(c.gps.origin_lat_deg, c.gps.origin_lon_deg, c.gps.origin_alt_m);
  const auto d = decode_capture(dir / "drive.pcap", {});
  REQUIRE(d.fixes.size() > 60);
  std::size_t matched = 0;
  double max_to_antenna = 0, min_to_sensor = 1e9;
  for (const auto& f : d.fixes) {
    REQUIRE(f.utc_ns);
    const std::int64_t t = *f.utc_ns;
    const auto it = antenna.find(time_key(t));
    if (it == antenna.end()) continue;
    ++matched;
    // At the antenna's true height, so that only the horizontal position is compared.
    double lat = 0, lon = 0, alt = 0, e = 0, n = 0, u = 0;
    enu.Reverse(it->second.x(), it->second.y(), it->second.z(), lat, lon, alt);
    enu.Forward(f.latitude_deg, f.longitude_deg, alt, e, n, u);
    const Eigen::Vector2d nmea(e, n);
    max_to_antenna = std::max(max_to_antenna, (nmea - it->second.head<2>()).norm());
    const Eigen::Vector3d s = drive.sensor_pose(static_cast<double>(t - drive.start_ns()) * 1e-9).p;
    min_to_sensor = std::min(min_to_sensor, (nmea - s.head<2>()).norm());
  }
  INFO(matched << " fixes: at most " << max_to_antenna << " m from the antenna, at least " << min_to_sensor << " m from the sensor");
  CHECK(matched > 60);
  CHECK(max_to_antenna < 0.002);
  CHECK(min_to_sensor == Approx(std::hypot(0.5, 0.4)).margin(0.05));  // the lever arm, the car nearly level
}

TEST_CASE("people walk on the pavements and cyclists ride by the kerb, at their speeds, and the sensor sees them", "[sim][drive][people]") {
  auto c = quiet_config("rough", 25.0);
  REQUIRE(c.world.pedestrians == 60);
  REQUIRE(c.world.cyclists == 8);
  noise_off(c);
  const sim::Drive drive(c);
  std::size_t walkers = 0, riders = 0;
  // The street centre lines are the grid's lines (urban-loop's pitch: route length / 10); the
  // kerb is 8 m from them, the pavement 3.5 m wide behind it.
  const double pitch = c.route.length_m / 10.0;
  const auto from_centre_line = [pitch](const Eigen::Vector2d& p) {
    const auto off = [pitch](double v) { return std::abs(v - pitch * std::round(v / pitch)); };
    return std::min(off(p.x()), off(p.y()));
  };
  for (const auto& m : drive.world().movers()) {
    if (m.material != sim::Material::person) continue;
    const bool walker = m.length < 1.0;
    (walker ? walkers : riders)++;
    CHECK(m.speed >= (walker ? 1.1 : 4.0));
    CHECK(m.speed <= (walker ? 1.6 : 6.0));
    for (double s = 0; s < m.path.length(); s += 1.0) {
      const double d = from_centre_line(m.path.at(s).position);
      if (walker) {
        CHECK(d > 8.0 + 0.25);  // on the pavement, off the kerb's edge
        CHECK(d < 8.0 + 3.5);
      } else {
        CHECK(d > 6.5);  // by the kerb, out of the car's lane (2.5 m +- 1)
        CHECK(d < 7.5);
      }
    }
  }
  CHECK(walkers == 60);
  CHECK(riders == 8);
  // Points of the drive inside a person's box at the point's own time: the sensor sees them.
  const auto dir = scratch_dir("sim-people");
  drive.write(dir);
  const auto d = decode_capture(dir / "drive.pcap", {});
  CHECK(packet_losses(d) == 0);
  std::size_t on_people = 0;
  std::vector<sim::MoverBox> boxes;
  for (const auto& s : d.sweeps) {
    for (std::size_t i = 0; i < s.points.size(); i += 3) {
      const auto& p = s.points[i];
      const double t = static_cast<double>(p.stamp_ns - drive.start_ns()) * 1e-9;
      const sim::Pose pose = drive.sensor_pose(t);
      const Eigen::Vector3d w = pose.p + pose.q * Eigen::Vector3d(p.x, p.y, p.z);
      drive.world().movers_at(t, w, 2.0, boxes);
      for (const auto& b : boxes) {
        if (b.material != sim::Material::person) continue;
        const Eigen::Vector3d q = w - b.centre;
        const double along = q.x() * b.cos_yaw + q.y() * b.sin_yaw, across = -q.x() * b.sin_yaw + q.y() * b.cos_yaw;
        if (std::abs(along) < b.half.x() + 0.05 && std::abs(across) < b.half.y() + 0.05 && std::abs(q.z()) < b.half.z() + 0.05) {
          ++on_people;
        }
      }
    }
  }
  INFO(on_people << " points (one in three) on people");
  CHECK(on_people > 100);
}
