// Simulated drives read back by the project's own decoder: no packet lost, the simulated rate,
// points on the world's surfaces at their own times, sweeps where groundtruth says, GPS within its noise.
#include <catch2/catch.hpp>

#include <GeographicLib/LocalCartesian.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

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
std::pair<double, double> surface_distance(const sim::Drive& drive, const std::vector<drv::Sweep>& sweeps,
                                           std::size_t stride) {
  std::vector<double> d;
  for (const auto& s : sweeps) {
    for (std::size_t i = 0; i < s.points.size(); i += stride) {
      const auto& p = s.points[i];
      const sim::Pose pose = drive.sensor_pose(static_cast<double>(p.stamp_ns - drive.start_ns()) * 1e-9);
      const Eigen::Vector3d w = pose.p + pose.q * Eigen::Vector3d(p.x, p.y, p.z);
      d.push_back(drive.world().distance_to_surface(w, 5.0));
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
  std::vector<double> off;
  for (const auto& s : d.sweeps) {
    if (s.index < 12) continue;  // once the car is moving
    const sim::Pose pose = drive.sensor_pose(static_cast<double>(s.start_ns - drive.start_ns()) * 1e-9);
    for (std::size_t i = 0; i < s.points.size(); i += 11) {
      const auto& p = s.points[i];
      off.push_back(drive.world().distance_to_surface(pose.p + pose.q * Eigen::Vector3d(p.x, p.y, p.z), 5.0));
    }
  }
  REQUIRE(!off.empty());
  std::sort(off.begin(), off.end());
  CHECK(off[off.size() * 9 / 10] > 2 * p90);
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
    char buf[32];
    std::snprintf(buf, sizeof buf, "%lld.%09lld", static_cast<long long>(a / 1'000'000'000), static_cast<long long>(a % 1'000'000'000));
    CHECK(stamps.count(buf) == 1);
  }
  CHECK(stamps.size() >= 150);  // and 100 Hz
}

TEST_CASE("every scenario decodes without a lost packet at the simulated rate", "[sim][drive]") {
  for (const auto& [name, rpm, mode] : {std::tuple{"urban-loop", 600.0, "strongest"}, std::tuple{"parking", 300.0, "last"},
                                        std::tuple{"tunnel", 1200.0, "strongest"}, std::tuple{"repeated-streets", 900.0, "dual"},
                                        std::tuple{"demo", 600.0, "dual"}}) {
    INFO(name);
    auto c = quiet_config(name, 1.2);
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
    std::map<std::string, std::array<double, 3>> geo;
    std::ifstream in(dir / "groundtruth_geo.csv");
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      std::stringstream ss(line);
      std::string t, a, b, h;
      std::getline(ss, t, ',');
      std::getline(ss, a, ',');
      std::getline(ss, b, ',');
      std::getline(ss, h, ',');
      geo[t] = {std::stod(a), std::stod(b), std::stod(h)};
    }
    const GeographicLib::LocalCartesian enu(c.gps.origin_lat_deg, c.gps.origin_lon_deg, c.gps.origin_alt_m);
    const auto d = decode_capture(dir / "drive.pcap", {});
    REQUIRE(d.fixes.size() > 20);
    std::size_t matched = 0;
    for (const auto& f : d.fixes) {
      REQUIRE(f.utc_ns);
      const std::int64_t t = *f.utc_ns;
      char key[32];
      std::snprintf(key, sizeof key, "%lld.%09lld", static_cast<long long>(t / 1'000'000'000), static_cast<long long>(t % 1'000'000'000));
      const auto it = geo.find(key);
      if (it == geo.end()) continue;
      ++matched;
      double e = 0, n = 0, u = 0;
      enu.Forward(f.latitude_deg, f.longitude_deg, f.altitude_m.value_or(it->second[2]), e, n, u);
      double te = 0, tn = 0, tu = 0;
      enu.Forward(it->second[0], it->second[1], it->second[2], te, tn, tu);
      CHECK(std::hypot(e - te, n - tn) < 0.002);  // 1e-7 minutes of arc is 0.2 mm
      if (f.altitude_m) CHECK(std::abs(u - tu) < 0.002);
    }
    CHECK(matched > 20);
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
