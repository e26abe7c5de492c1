#include "pceslam/sim/drive.hpp"

#include <GeographicLib/LocalCartesian.hpp>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <stdexcept>

#include "pceslam/drivers/packet_writer.hpp"
#include "pceslam/drivers/sweep_assembler.hpp"
#include "pceslam/drivers/time_resolver.hpp"
#include "pceslam/drivers/tum.hpp"
#include "pceslam/sim/random.hpp"
#include "pceslam/pipeline/parallel.hpp"

namespace pceslam::sim {
namespace drv = pceslam::drivers;
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kDistanceUnit = 0.002;     // VLP-16: 2 mm per count
constexpr double kSeparableRange = 1.0;     // two returns closer than this merge into one
constexpr std::int64_t kSequenceNs = 55'296;
constexpr std::int64_t kLaserNs = 2'304;
constexpr std::uint64_t kSaltRange = 1, kSaltDrop = 2, kSaltIntensity = 3, kSaltRange2 = 4, kSaltFoliage = 5;
constexpr std::int64_t kNmeaEndNs = 3'471'292'800'000'000'000LL;  // 2080-01-01: RMC's two-digit years end

struct Return {
  double range = 0;
  double reflectivity = 0;  // 0-255 before rounding
  bool foliage = false;     // from a tree's crown: scattered from within it (world.foliage_depth_m)
};

/// `dir`: the beam's direction where it meets the surface; `energy`: the share of the beam it
/// gets, times what a mirror on the way reflected; `albedo`: the drive's, by material; `wet`:
/// a water film on the asphalt (world.wet_road). Reflectivity in the VLP-16's calibrated units:
/// 0-100 per cent for a diffuse surface, 101-255 for a retro-reflector.
double reflectivity(const Hit& h, const Eigen::Vector3d& dir, double energy,
                    const std::array<double, static_cast<std::size_t>(Material::count)>& albedo, bool wet) {
  const MaterialInfo& m = material_info(h.material);
  const double c = std::clamp(-h.normal.dot(dir), 0.0, 1.0);
  if (m.retro) return 101.0 + 154.0 * std::sqrt(c) * energy;
  if (m.mirror) return 100.0 * energy;  // a pane head-on: the specular reflection straight back
  const double a = albedo[static_cast<std::size_t>(h.material)];
  return 100.0 * a * c * energy * (wet && h.material == Material::asphalt ? wet_share(a, c) : 1.0);
}

std::uint8_t to_byte(double v, bool retro) {
  return static_cast<std::uint8_t>(std::clamp(std::lround(v), retro ? 101L : 0L, retro ? 255L : 100L));
}

/// ddmm.mmmmmmm (or dddmm...) with the hemisphere letter, rounded once so 60' never appears.
std::string nmea_angle(double deg, int degree_digits, char pos, char neg) {
  const auto units = static_cast<long long>(std::llround(std::abs(deg) * 60.0 * 1e7));
  const long long d = units / 600'000'000LL, rem = units % 600'000'000LL;
  char buf[48];
  std::snprintf(buf, sizeof buf, "%0*lld%02lld.%07lld,%c", degree_digits, d, rem / 10'000'000LL, rem % 10'000'000LL,
                deg >= 0 ? pos : neg);
  return buf;
}

std::string nmea_time(std::int64_t utc_ns) {
  const std::int64_t day_ns = ((utc_ns % 86'400'000'000'000LL) + 86'400'000'000'000LL) % 86'400'000'000'000LL;
  const std::int64_t cs = day_ns / 10'000'000;  // centiseconds
  char buf[24];
  std::snprintf(buf, sizeof buf, "%02lld%02lld%02lld.%02lld", static_cast<long long>(cs / 360000),
                static_cast<long long>(cs / 6000 % 60), static_cast<long long>(cs / 100 % 60), static_cast<long long>(cs % 100));
  return buf;
}

std::string nmea_date(std::int64_t utc_ns) {
  const std::time_t t = static_cast<std::time_t>(utc_ns / 1'000'000'000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[40];
  std::snprintf(buf, sizeof buf, "%02d%02d%02d", tm.tm_mday, tm.tm_mon + 1, tm.tm_year % 100);
  return buf;
}

/// Where a hurried driver swerves (route.swerve_*): on straights, clear of the stops, about every
/// swerve_every_m; each out by swerve_m and back over the length that makes its lateral
/// acceleration swerve_accel_mps2 at the speed limit. Drawn from the drive's seed.
std::vector<Swerve> place_swerves(const SimConfig& c, const Path& route, const std::vector<Stop>& stops) {
  std::vector<Swerve> out;
  const RouteConfig& r = c.route;
  if (r.swerve_every_m <= 0 || r.swerve_m <= 0 || r.max_speed_mps <= 0) return out;
  const double length = std::numbers::pi * r.max_speed_mps * std::sqrt(2.0 * r.swerve_m / r.swerve_accel_mps2);
  Rng rng = Rng::child(c.seed, 0x5e7e);
  const auto clear = [&](double a, double b) {
    for (double x = a - 10.0; x <= b + 10.0; x += 1.0) {
      if (x < 0 || x > route.length() || route.at(x).curvature != 0.0) return false;
    }
    return std::none_of(stops.begin(), stops.end(), [&](const Stop& st) { return st.s > a - 20.0 && st.s < b + 20.0; });
  };
  for (double s = r.swerve_every_m * rng.uniform(0.6, 1.4); s + length < route.length(); s += r.swerve_every_m * rng.uniform(0.6, 1.4)) {
    if (!clear(s, s + length)) continue;
    out.push_back({s, length, r.swerve_m});
    s += length;
  }
  return out;
}

/// Where the car changes into the passing lane and back (route.lane_change_*): about every
/// lane_change_every_m, out and back each over half the length that makes its lateral
/// acceleration lane_change_accel_mps2 at the speed limit, 150-400 m in the other lane; only
/// where no vehicle in that lane comes within 5 m of the car's body meanwhile (`timing` gives
/// when the car is where: swerves do not change it). Drawn from the drive's seed.
std::vector<Swerve> place_lane_changes(const SimConfig& c, const Scenario& sc, const Trajectory& timing) {
  std::vector<Swerve> out;
  const RouteConfig& r = c.route;
  if (r.lane_change_every_m <= 0 || sc.passing_lane_m <= 0 || r.max_speed_mps <= 0) return out;
  const double offset = sc.passing_lane_m;
  const double length = std::numbers::pi * r.max_speed_mps * std::sqrt(2.0 * offset / r.lane_change_accel_mps2);
  Rng rng = Rng::child(c.seed, 0x1a9ec4);
  std::vector<MoverBox> boxes;
  const auto clear = [&](const Swerve& w) {
    const Trajectory with(sc.route, sc.limits, sc.stops, {w}, sc.slow);
    for (double t = 0; t <= timing.duration(); t += 0.1) {
      const double s = timing.travel(t).first;
      if (s < w.s0 - 50.0) continue;
      if (s > w.s0 + w.length + w.hold + 50.0) break;
      const PathState st = with.at(s);
      sc.world->movers_at(t, {st.position.x(), st.position.y(), 0.0}, 30.0, boxes);
      const Eigen::Vector2d fwd(std::cos(st.heading), std::sin(st.heading)), left(-fwd.y(), fwd.x());
      for (const MoverBox& b : boxes) {
        const Eigen::Vector2d d = b.centre.head<2>() - st.position;
        if (std::abs(d.dot(fwd)) < b.half.x() + 2.3 + 5.0 && std::abs(d.dot(left)) < b.half.y() + 0.95 + 0.5) return false;
      }
    }
    return true;
  };
  for (double s = r.lane_change_every_m * rng.uniform(0.6, 1.4); s < sc.route.length(); s += r.lane_change_every_m * rng.uniform(0.6, 1.4)) {
    const Swerve w{s, length, offset, rng.uniform(150.0, 400.0)};
    if (w.s0 + w.length + w.hold > sc.route.length() - 100.0) break;
    if (!clear(w)) continue;
    out.push_back(w);
    s += w.length + w.hold;
  }
  return out;
}

/// The swerves and the lane changes, in order along the route.
std::vector<Swerve> place_moves(const SimConfig& c, const Scenario& sc) {
  std::vector<Swerve> out = place_swerves(c, sc.route, sc.stops);
  if (c.route.lane_change_every_m > 0 && sc.passing_lane_m > 0) {
    const auto lanes = place_lane_changes(c, sc, Trajectory(sc.route, sc.limits, sc.stops, {}, sc.slow));
    out.insert(out.end(), lanes.begin(), lanes.end());
    std::sort(out.begin(), out.end(), [](const Swerve& a, const Swerve& b) { return a.s0 < b.s0; });
  }
  return out;
}

}  // namespace

Drive::Drive(SimConfig config)
    : config_(std::move(config)),
      scenario_((
          [&] {
            const auto errors = validate(config_);
            if (!errors.empty()) throw std::invalid_argument(errors.front());
          }(),
          build_scenario(config_))),
      trajectory_(scenario_.route, scenario_.limits, scenario_.stops, place_moves(config_, scenario_), scenario_.slow),
      motion_(config_.motion, config_.seed),
      calib_(config_.sensor, config_.sensor.unit_seed != 0 ? config_.sensor.unit_seed : world_seed_of(config_), 16) {
  if (scenario_.reverse) trajectory_.then_reverse(*scenario_.reverse, scenario_.reverse_limits);
  const SensorConfig& sc = config_.sensor;
  mount_.p = Eigen::Vector3d(sc.mount_x_m, sc.mount_y_m, sc.mount_height_m);
  if (sc.mount_roll_deg != 0.0 || sc.mount_pitch_deg != 0.0 || sc.mount_yaw_deg != 0.0) {
    mount_.q = Eigen::AngleAxisd(sc.mount_yaw_deg * kDeg, Eigen::Vector3d::UnitZ()) *
               Eigen::AngleAxisd(sc.mount_pitch_deg * kDeg, Eigen::Vector3d::UnitY()) *
               Eigen::AngleAxisd(sc.mount_roll_deg * kDeg, Eigen::Vector3d::UnitX());
  }
  model_ = config_.sensor.model == "vlp16-hires" ? drv::SensorModel::vlp16_hires : drv::SensorModel::vlp16;
  mode_ = config_.sensor.return_mode == "dual"   ? drv::ReturnMode::dual
          : config_.sensor.return_mode == "last" ? drv::ReturnMode::last
                                                 : drv::ReturnMode::strongest;
  // Packet times are whole microseconds (the stamp's unit): start on one.
  start_ns_ = *parse_utc(config_.start_time) / 1000 * 1000;
  period_ns_ = mode_ == drv::ReturnMode::dual ? 12 * kSequenceNs : 24 * kSequenceNs;
  duration_s_ = config_.duration_s > 0 ? config_.duration_s : trajectory_.duration();
  if (duration_s_ <= 0) throw std::invalid_argument("duration_s: must be set when the sensor stands still (route.max_speed_mps = 0)");
  suspension_ = Suspension(config_.motion, trajectory_, world().terrain(), duration_s_ + 1.0);
  for (std::size_t m = 0; m < albedo_.size(); ++m) albedo_[m] = material_info(static_cast<Material>(m)).albedo;
  albedo_[static_cast<std::size_t>(Material::facade)] = config_.world.facade_albedo;
  albedo_[static_cast<std::size_t>(Material::asphalt)] = config_.world.asphalt_albedo;
  if (start_ns_ + static_cast<std::int64_t>(duration_s_ * 1e9) >= kNmeaEndNs) {
    throw std::invalid_argument("start_time: the drive runs into 2080, which NMEA's two-digit years cannot say");
  }
  packet_count_ = static_cast<std::uint64_t>(duration_s_ * 1e9 / static_cast<double>(period_ns_));
  start_azimuth_deg_ = config_.sensor.start_azimuth_deg >= 0 ? config_.sensor.start_azimuth_deg
                                                             : Rng::child(config_.seed, 0xa21).uniform(0.0, 360.0);
  outages_ = *parse_intervals(config_.gps.outages);
}

std::int64_t Drive::clock_error_ns(std::int64_t utc_ns) const {
  const double since_second = static_cast<double>(utc_ns % 1'000'000'000) * 1e-9;
  return calib_.clock_error_ns(static_cast<double>(utc_ns - start_ns_) * 1e-9, since_second, config_.gps.enabled);
}

Pose Drive::vehicle_pose(double t) const {
  t = std::max(0.0, t);
  const PathState st = trajectory_.state(t);
  const Pose rest = suspension_.sprung() ? body_pose(st, suspension_.attitude(t), 0.0) : pose_on_terrain(st, world().terrain(), 0.0);
  return motion_.tilt(rest, t, trajectory_);
}

Pose Drive::sensor_pose(double t) const {
  t = std::max(0.0, t);
  const Pose v = vehicle_pose(t);
  Pose s;
  s.p = v.p + v.q * mount_.p;
  s.q = v.q * mount_.q;  // exact for the identity (a level mount): drives without a tilt keep their bytes
  if (mount_.q.w() != 1.0) s.q.normalize();
  return motion_.vibrates() ? motion_.shake(s, t, std::abs(trajectory_.travel(t).second)) : s;  // the speed only when it matters
}

Eigen::Vector3d Drive::antenna_position(double t) const {
  const Pose v = vehicle_pose(t);
  return v.p + v.q * Eigen::Vector3d(config_.gps.antenna_x_m, config_.gps.antenna_y_m, config_.gps.antenna_z_m);
}

std::int64_t Drive::packet_time_ns(std::uint64_t k) const noexcept {
  // The nominal period is 1327.104 us; the stamp counts whole microseconds.
  const std::int64_t nominal = start_ns_ + static_cast<std::int64_t>(k) * period_ns_;
  return nominal / 1000 * 1000;
}

std::array<std::uint8_t, drv::kDataPacketSize> Drive::data_packet(std::uint64_t k, std::uint64_t* returns) const {
  const drv::LaserTable& table = drv::laser_table(model_);
  const std::uint8_t product = model_ == drv::SensorModel::vlp16_hires ? 0x24 : 0x22;
  drv::DataPacketBuilder pb(mode_, product);
  const std::int64_t t_ns = packet_time_ns(k);
  pb.set_stamp(static_cast<std::uint32_t>(((t_ns + clock_error_ns(t_ns)) % drv::kNsPerHour) / 1000));
  const double t0 = static_cast<double>(t_ns - start_ns_) * 1e-9;
  const double period = static_cast<double>(period_ns_) * 1e-9;
  const Pose pa = sensor_pose(t0), pb_pose = sensor_pose(t0 + period);
  const bool dual = mode_ == drv::ReturnMode::dual;
  const std::size_t sequences = dual ? 12 : 24;
  const double sigma = config_.sensor.range_noise_m;
  const double foliage_depth = config_.world.foliage_depth_m;
  const double floor_m = config_.sensor.range_1pct_m;
  const double half_beam = 0.5 * config_.sensor.beam_divergence_deg;
  const double max_range = config_.sensor.max_range_m;
  std::uint64_t n_returns = 0;
  std::vector<MoverBox> movers, reachable;
  for (std::size_t q = 0; q < sequences; ++q) {
    const std::int64_t seq_ns = static_cast<std::int64_t>(q) * kSequenceNs;
    const double tq = t0 + static_cast<double>(seq_ns) * 1e-9;
    // Block(s) this sequence is written to and their azimuth (at the block's first firing).
    const std::size_t block = dual ? 2 * (q / 2) : q / 2;
    const std::size_t channel0 = 16 * (q % 2);
    if (q % 2 == 0) {
      const double az = std::fmod(azimuth_deg(tq), 360.0);
      const auto cdeg = static_cast<std::uint16_t>(std::lround(az * 100.0) % 36000);
      pb.set_azimuth(block, cdeg);
      if (dual) pb.set_azimuth(block + 1, cdeg);
      // Moving vehicles where they are at this block's middle (55 us either side: < 1 mm at 15 m/s).
      world().movers_at(tq + 55.296e-6, pa.p, max_range + 5.0, movers);
    }
    const Eigen::Matrix3d R = interpolate(pa, pb_pose, (tq + 18.4e-6 - t0) / period).q.toRotationMatrix();
    // The sequence's 16 beams: centres and leading edges, each set one Embree packet.
    const std::size_t lasers = std::min<std::size_t>(table.lasers, 16);
    std::array<Eigen::Vector3d, 16> origins, d_centres, d_edges;
    std::array<std::optional<Hit>, 16> centres, edges;
    for (std::size_t l = 0; l < lasers; ++l) {
      const double tl = tq + static_cast<double>(l) * static_cast<double>(kLaserNs) * 1e-9;
      const Eigen::Vector3d p = pa.p + (pb_pose.p - pa.p) * ((tl - t0) / period);
      // The laser's true direction: the nominal table plus this unit's errors.
      const double el = (table.elevation_deg[l] + calib_.elevation_offset_deg(l)) * kDeg;
      const double az = (azimuth_deg(tl) + calib_.azimuth_offset_deg(l)) * kDeg;
      origins[l] = p + R * Eigen::Vector3d(0, 0, table.vertical_offset_m[l]);
      auto ray_dir = [&](double a) {
        return Eigen::Vector3d(std::cos(el) * std::cos(a), -std::cos(el) * std::sin(a), std::sin(el));
      };
      d_centres[l] = R * ray_dir(az);
      d_edges[l] = R * ray_dir(az + half_beam * kDeg);
    }
    // The moving boxes these beams can reach: those within their azimuth. A sequence's beams
    // point within a few hundredths of a degree of one another horizontally (a tilted sensor
    // spreads them more, so the spread is measured); without this, each of 16 beams was tested
    // against every person and car within 100 m (rough's 68 people made the drive 35 % slower).
    const Eigen::Vector2d mid = d_centres[lasers / 2].head<2>().normalized();
    double spread = 0.0;
    for (std::size_t l = 0; l < lasers; ++l) {
      for (const Eigen::Vector3d* d : {&d_centres[l], &d_edges[l]}) {
        spread = std::max(spread, std::acos(std::clamp(d->head<2>().normalized().dot(mid), -1.0, 1.0)));
      }
    }
    reachable.clear();
    for (const MoverBox& b : movers) {
      const Eigen::Vector2d to = b.centre.head<2>() - pa.p.head<2>();
      const double dist = to.norm();
      const double radius = std::hypot(b.half.x(), b.half.y()) + 0.5;  // + the packet's motion and the lasers' offsets
      if (dist <= radius ||
          std::acos(std::clamp(to.dot(mid) / dist, -1.0, 1.0)) <= std::asin(radius / dist) + spread + 1e-3) {
        reachable.push_back(b);
      }
    }
    world().cast16(origins.data(), d_centres.data(), lasers, max_range + 1.0, reachable, centres.data());
    if (half_beam > 0) world().cast16(origins.data(), d_edges.data(), lasers, max_range + 1.0, reachable, edges.data());
    // Beams that met glass: what comes back from the pane or by way of it (every mover: the
    // reflected beam goes elsewhere).
    std::array<double, 16> gain_c, gain_e;
    gain_c.fill(1.0);
    gain_e.fill(1.0);
    // (A return's reflectivity takes the beam centre's incidence, for the edge's return too.)
    std::array<Eigen::Vector3d, 16> along_c = d_centres, along_e = d_centres;
    for (std::size_t l = 0; l < lasers; ++l) {
      for (auto [h, d, gain, along] : {std::tuple{&centres[l], &d_centres[l], &gain_c[l], &along_c[l]},
                                       std::tuple{&edges[l], &d_edges[l], &gain_e[l], &along_e[l]}}) {
        if (*h && material_info((*h)->material).mirror) *h = world().through_mirror(**h, origins[l], *d, max_range + 1.0, movers, *gain, *along);
      }
    }
    for (std::size_t l = 0; l < lasers; ++l) {
      const std::size_t channel = channel0 + l;
      const std::uint64_t ray = block * 32 + channel;
      // The beam's centre and its leading edge: an edge between them splits the energy in two returns.
      const auto& h1 = centres[l];
      const auto& h2 = half_beam > 0 ? edges[l] : centres[l];
      std::array<Return, 2> ret{};
      std::array<bool, 2> retro{};
      std::size_t n = 0;
      if (h1 && h2 && std::abs(h1->distance - h2->distance) < kSeparableRange) {
        ret[n] = {h1->distance, reflectivity(*h1, along_c[l], gain_c[l], albedo_, config_.world.wet_road), h1->material == Material::foliage};
        retro[n++] = material_info(h1->material).retro;
      } else {
        const bool edge = half_beam > 0;  // else h2 is the centre
        for (const auto& [h, along, gain] : {std::tuple{&h1, &along_c[l], gain_c[l]},
                                             std::tuple{&h2, edge ? &along_e[l] : &along_c[l], edge ? gain_e[l] : gain_c[l]}}) {
          if (*h) {
            ret[n] = {(*h)->distance, reflectivity(**h, *along, 0.5 * gain, albedo_, config_.world.wet_road), (*h)->material == Material::foliage};
            retro[n++] = material_info((*h)->material).retro;
          }
        }
      }
      // Noise, dropout and quantisation per return.
      std::array<std::uint16_t, 2> raw{};
      std::array<std::uint8_t, 2> refl{};
      for (std::size_t i = 0; i < n; ++i) {
        const std::uint64_t salt = i == 0 ? kSaltRange : kSaltRange2;
        double range = ret[i].range;
        if (ret[i].foliage && foliage_depth > 0) {
          // A crown is not a surface: the beam goes in among the leaves (an exponential depth,
          // within 1.5 m), and the leaves move in the wind, so each firing meets others.
          const double u = unit_double(hash_keys(config_.seed, k, ray, kSaltFoliage + 32 * i));
          range += std::min(1.5, -foliage_depth * std::log(1.0 - u));
        }
        // Too faint for the receiver (sensor.range_1pct_m): the return's power, its reflectivity
        // over the range squared, under what a 1 % target gives at range_1pct_m.
        if (floor_m > 0 && !retro[i] && ret[i].reflectivity < (range / floor_m) * (range / floor_m)) continue;
        double r = calib_.measured_range(l, range, ret[i].reflectivity);
        if (sigma > 0) r += sigma * normal_from(hash_keys(config_.seed, k, ray, salt), hash_keys(config_.seed, k, ray, salt + 16));
        const bool lost = unit_double(hash_keys(config_.seed, k, ray, kSaltDrop + 32 * i)) < config_.sensor.dropout;
        if (lost || r <= 0.0 || r > max_range) continue;
        raw[i] = static_cast<std::uint16_t>(std::min(65535L, std::lround(r / kDistanceUnit)));
        const double jitter = 2.0 * (unit_double(hash_keys(config_.seed, k, ray, kSaltIntensity + 32 * i)) - 0.5);
        refl[i] = to_byte(ret[i].reflectivity + jitter, retro[i]);
      }
      // What the return mode reports (VLP-16 manual 9.3.1.4): last = farthest; strongest = brightest;
      // dual = last in the even block, the other (or the same, when only one) in the odd block.
      std::size_t far = 0, bright = 0;
      if (n == 2) {
        if (raw[0] == 0) far = bright = 1;
        else if (raw[1] != 0) {
          far = raw[1] > raw[0] ? 1 : 0;
          bright = refl[1] > refl[0] ? 1 : 0;
        }
      }
      if (dual) {
        const std::size_t other = (n == 2 && raw[0] != 0 && raw[1] != 0) ? 1 - far : far;
        pb.set_return(block, channel, raw[far], refl[far]);
        pb.set_return(block + 1, channel, raw[other], refl[other]);
        n_returns += static_cast<std::uint64_t>(raw[far] != 0) + static_cast<std::uint64_t>(raw[other] != 0 && other != far);
      } else {
        const std::size_t pick = mode_ == drv::ReturnMode::last ? far : bright;
        pb.set_return(block, channel, raw[pick], refl[pick]);
        n_returns += static_cast<std::uint64_t>(raw[pick] != 0);
      }
    }
  }
  if (returns) *returns = n_returns;
  return pb.bytes();
}

std::vector<std::int64_t> Drive::sweep_starts() const {
  std::vector<std::int64_t> out;
  const auto cut = static_cast<std::uint16_t>(std::lround(config_.sensor.cut_azimuth_deg * 100.0) % 36000);
  const std::size_t blocks = mode_ == drv::ReturnMode::dual ? 6 : 12;
  std::optional<std::uint16_t> prev;
  for (std::uint64_t k = 0; k < packet_count_; ++k) {
    const std::int64_t t_ns = packet_time_ns(k);
    for (std::size_t b = 0; b < blocks; ++b) {
      const std::int64_t block_ns = t_ns + static_cast<std::int64_t>(2 * b) * kSequenceNs;
      const double az = std::fmod(azimuth_deg(static_cast<double>(block_ns - start_ns_) * 1e-9), 360.0);
      const auto cdeg = static_cast<std::uint16_t>(std::lround(az * 100.0) % 36000);
      if (prev && drv::crosses_azimuth(*prev, cdeg, cut)) out.push_back(block_ns);
      prev = cdeg;
    }
  }
  return out;
}

bool Drive::gps_denied(double t) const {
  for (const auto& [a, b] : outages_) {
    if (t >= a && t < b) return true;
  }
  // Under cover now, or within reacquire_s after leaving it.
  for (double back = 0.0; back <= config_.gps.reacquire_s + 1e-9; back += 0.1) {
    if (t - back < 0) break;
    const Eigen::Vector2d p = antenna_position(t - back).head<2>();
    for (const auto& c : scenario_.covered) {
      if (c.contains(p)) return true;
    }
  }
  return false;
}

std::vector<GpsEpoch> Drive::gps_epochs() const {
  std::vector<GpsEpoch> out;
  if (!config_.gps.enabled) return out;
  const GpsConfig& g = config_.gps;
  const GeographicLib::LocalCartesian enu(g.origin_lat_deg, g.origin_lon_deg, g.origin_alt_m);
  Rng rng = Rng::child(config_.seed, 0x6e55);
  const auto step_ns = static_cast<std::int64_t>(std::llround(1e9 / g.rate_hz));
  std::int64_t t = (start_ns_ + step_ns - 1) / step_ns * step_ns;  // epochs on whole fractions of a second
  const double dt = static_cast<double>(step_ns) * 1e-9;
  const double phi = std::exp(-dt / g.drift_tau_s);
  const double sd_h = g.sigma_h_m * std::sqrt(1.0 - g.white_fraction), sw_h = g.sigma_h_m * std::sqrt(g.white_fraction);
  const double sd_v = g.sigma_v_m * std::sqrt(1.0 - g.white_fraction), sw_v = g.sigma_v_m * std::sqrt(g.white_fraction);
  // Drift starts in its stationary distribution.
  Eigen::Vector3d drift(sd_h * rng.normal(), sd_h * rng.normal(), sd_v * rng.normal());
  const double hdop = std::clamp(g.sigma_h_m / g.uere_m, 0.5, 50.0);
  const int sats = std::clamp(static_cast<int>(std::lround(4.0 + 8.0 / hdop)), 4, 12);
  const char quality = g.sigma_h_m < 0.05 ? '4' : g.sigma_h_m < 0.5 ? '2' : '1';
  // RMC mode (NMEA 4.1): R = RTK fixed (GGA 4), D = differential (GGA 2), A = autonomous.
  const char mode = quality == '4' ? 'R' : quality == '2' ? 'D' : 'A';
  // Doppler speed error, scaled with the position error: 0.05 m/s at the default 1.5 m, none when noise is off.
  const double sigma_speed = 0.05 / 1.5 * g.sigma_h_m;
  const std::int64_t end_ns = start_ns_ + static_cast<std::int64_t>(packet_count_) * period_ns_;
  for (; t < end_ns; t += step_ns) {
    const double ts = static_cast<double>(t - start_ns_) * 1e-9;
    const double q = std::sqrt(1.0 - phi * phi);
    drift = phi * drift + q * Eigen::Vector3d(sd_h * rng.normal(), sd_h * rng.normal(), sd_v * rng.normal());
    const Eigen::Vector3d white(sw_h * rng.normal(), sw_h * rng.normal(), sw_v * rng.normal());
    const Eigen::Vector3d measured = antenna_position(ts) + drift + white;
    // Velocity over ground from the trajectory.
    const auto [s, v] = trajectory_.travel(ts);
    const PathState st = trajectory_.at(s);
    const double travel_heading = v < 0 ? st.heading + std::numbers::pi : st.heading;  // reversing: course over ground behind
    double course = std::fmod(450.0 - travel_heading / kDeg, 360.0);
    if (course < 0) course += 360.0;
    const double speed_noise = std::abs(v + sigma_speed * rng.normal() * (v != 0));
    GpsEpoch e;
    e.utc_ns = t;
    e.fix = !gps_denied(ts);
    enu.Reverse(measured.x(), measured.y(), measured.z(), e.lat, e.lon, e.alt);
    char speed[64];
    std::snprintf(speed, sizeof speed, "%.3f,%.1f", speed_noise / 0.514444, course);
    const std::string time = nmea_time(t);
    if (e.fix) {
      e.rmc = drv::nmea_sentence("GPRMC," + time + ",A," + nmea_angle(e.lat, 2, 'N', 'S') + "," +
                                 nmea_angle(e.lon, 3, 'E', 'W') + "," + speed + "," + nmea_date(t) + ",,," + mode);
      char tail[96];
      // No geoid model: the separation is reported as 0, so the MSL field holds the ellipsoidal height.
      std::snprintf(tail, sizeof tail, ",%c,%02d,%.1f,%.3f,M,0.000,M,,", quality, sats, hdop, e.alt);
      e.gga = drv::nmea_sentence("GPGGA," + time + "," + nmea_angle(e.lat, 2, 'N', 'S') + "," +
                                 nmea_angle(e.lon, 3, 'E', 'W') + tail);
    } else {
      e.rmc = drv::nmea_sentence("GPRMC," + time + ",V,,,,,,," + nmea_date(t) + ",,,N");
      e.gga = drv::nmea_sentence("GPGGA," + time + ",,,,,0,00,,,M,,M,,");
    }
    out.push_back(std::move(e));
  }
  return out;
}

RunSummary Drive::write(const std::filesystem::path& dir, const std::function<void(double, double)>& progress) const {
  const auto wall0 = std::chrono::steady_clock::now();
  std::filesystem::create_directories(dir);
  RunSummary sum;
  sum.sim_seconds = static_cast<double>(packet_count_ * static_cast<std::uint64_t>(period_ns_)) * 1e-9;
  sum.route_length_m = scenario_.route.length();
  sum.distance_m = trajectory_.travel(sum.sim_seconds).first;
  sum.triangles = world().triangles();
  {
    std::ofstream yaml(dir / "scenario.yaml");
    yaml << "# " << scenario_.description << "\n" << to_yaml(config_);
    if (!yaml) throw std::runtime_error((dir / "scenario.yaml").string() + ": write failed");
  }
  // GPS sentences as they reach the sensor: RMC 50 ms after the epoch, GGA half an interval later.
  const auto epochs = gps_epochs();
  struct Sentence {
    std::int64_t arrive_ns;
    const std::string* text;
  };
  std::vector<Sentence> sentences;
  const auto step_ns = static_cast<std::int64_t>(std::llround(1e9 / config_.gps.rate_hz));
  for (const auto& e : epochs) {
    sentences.push_back({e.utc_ns + 50'000'000, &e.rmc});
    sentences.push_back({e.utc_ns + 50'000'000 + step_ns / 2, &e.gga});
    (e.fix ? sum.fixes : sum.outage_epochs) += 1;
  }
  std::size_t next_sentence = 0;
  const std::string* current = nullptr;
  const drv::PpsStatus pps = config_.gps.enabled ? drv::PpsStatus::locked : drv::PpsStatus::absent;

  drv::PcapWriter pcap(dir / "drive.pcap");
  const auto latency_ns = static_cast<std::int64_t>(config_.network.latency_us * 1000.0);
  constexpr std::uint64_t kChunk = 1024;
  std::vector<std::array<std::uint8_t, drv::kDataPacketSize>> chunk(kChunk);
  std::vector<std::uint64_t> chunk_returns(kChunk);
  const auto every = static_cast<std::uint64_t>(config_.gps.position_every);
  for (std::uint64_t first = 0; first < packet_count_; first += kChunk) {
    const std::uint64_t n = std::min(kChunk, packet_count_ - first);
    tbb::parallel_for(tbb::blocked_range<std::uint64_t>(0, n, 16), [&](const tbb::blocked_range<std::uint64_t>& r) {
      for (std::uint64_t i = r.begin(); i < r.end(); ++i) chunk[i] = data_packet(first + i, &chunk_returns[i]);
    });
    for (std::uint64_t i = 0; i < n; ++i) {
      const std::uint64_t k = first + i;
      const std::int64_t t_ns = packet_time_ns(k);
      if (k % every == 0) {
        // A position packet in the middle of this data packet's firings, with the latest sentence.
        const std::int64_t pos_ns = t_ns + period_ns_ / 2;
        while (next_sentence < sentences.size() && sentences[next_sentence].arrive_ns <= pos_ns) {
          current = sentences[next_sentence++].text;
        }
        const auto stamp = static_cast<std::uint32_t>(((pos_ns + clock_error_ns(pos_ns)) % drv::kNsPerHour) / 1000);
        const auto pkt = drv::build_position_packet(stamp, pps, current ? *current : std::string());
        pcap.write_udp(pos_ns + latency_ns, static_cast<std::uint16_t>(config_.network.position_port), pkt);
        ++sum.position_packets;
      }
      pcap.write_udp(t_ns + period_ns_ + latency_ns, static_cast<std::uint16_t>(config_.network.data_port), chunk[i]);
      sum.returns += chunk_returns[i];
    }
    sum.data_packets += n;
    sum.rays += n * (mode_ == drv::ReturnMode::dual ? 12 : 24) * 16 * (config_.sensor.beam_divergence_deg > 0 ? 2 : 1);
    if (progress) progress(static_cast<double>(first + n) * static_cast<double>(period_ns_) * 1e-9, sum.sim_seconds);
  }
  pcap.flush();

  // Ground truth: the pose at 100 Hz and at every sweep start; the sweeps; the geodetic path.
  const auto starts = sweep_starts();
  sum.sweeps = starts.size() > 1 ? starts.size() - 1 : 0;
  std::vector<std::int64_t> times;
  const std::int64_t end_ns = start_ns_ + static_cast<std::int64_t>(packet_count_) * period_ns_;
  for (std::int64_t t = start_ns_; t <= end_ns; t += 10'000'000) times.push_back(t);
  times.insert(times.end(), starts.begin(), starts.end());
  std::sort(times.begin(), times.end());
  times.erase(std::unique(times.begin(), times.end()), times.end());
  const auto seconds = drivers::format_seconds;
  // groundtruth.tum = groundtruth_vehicle.tum * T_vehicle_sensor (sensor.mount_*) * the roof's
  // vibration (motion.vibration_*).
  const auto write_tum = [&](const std::filesystem::path& path, const char* what, const std::function<Pose(double)>& pose) {
    std::ofstream tum(path);
    tum << "# " << what << ", world = ENU at the geodetic origin of scenario.yaml; at 100 Hz and at every sweep start\n"
           "# timestamp tx ty tz qx qy qz qw\n";
    for (std::int64_t t : times) {
      const Pose p = pose(static_cast<double>(t - start_ns_) * 1e-9);
      tum << drivers::tum_line(t, {p.p.x(), p.p.y(), p.p.z()}, {p.q.x(), p.q.y(), p.q.z(), p.q.w()});
    }
    if (!tum) throw std::runtime_error(path.string() + ": write failed");
  };
  write_tum(dir / "groundtruth.tum", "T_world_sensor", [this](double t) { return sensor_pose(t); });
  write_tum(dir / "groundtruth_vehicle.tum", "T_world_vehicle (x forward, y left, z up, origin on the ground between the wheels)",
            [this](double t) { return vehicle_pose(t); });
  {
    std::ofstream sw(dir / "sweeps.csv");
    sw << "index,start_s,end_s\n";
    for (std::size_t i = 0; i + 1 < starts.size(); ++i) sw << i << "," << seconds(starts[i]) << "," << seconds(starts[i + 1]) << "\n";
  }
  {
    // At 100 Hz on the Earth: the sensor's true path, and the GPS antenna's phase centre
    // (gps.antenna_*), whose position the NMEA sentences report.
    const GpsConfig& g = config_.gps;
    const GeographicLib::LocalCartesian enu(g.origin_lat_deg, g.origin_lon_deg, g.origin_alt_m);
    std::ofstream geo(dir / "groundtruth_geo.csv"), ant(dir / "groundtruth_antenna.csv");
    geo << "time_s,latitude_deg,longitude_deg,altitude_m,gps_fix\n";
    ant << "time_s,x_m,y_m,z_m,latitude_deg,longitude_deg,altitude_m\n";
    char line[200];
    double lat = 0, lon = 0, alt = 0;
    for (std::int64_t t = start_ns_; t <= end_ns; t += 10'000'000) {
      const double ts = static_cast<double>(t - start_ns_) * 1e-9;
      const Pose p = sensor_pose(ts);
      enu.Reverse(p.p.x(), p.p.y(), p.p.z(), lat, lon, alt);
      std::snprintf(line, sizeof line, ",%.9f,%.9f,%.4f,%d\n", lat, lon, alt, (g.enabled && !gps_denied(ts)) ? 1 : 0);
      geo << seconds(t) << line;
      const Eigen::Vector3d a = antenna_position(ts);
      enu.Reverse(a.x(), a.y(), a.z(), lat, lon, alt);
      std::snprintf(line, sizeof line, ",%.6f,%.6f,%.6f,%.9f,%.9f,%.4f\n", a.x(), a.y(), a.z(), lat, lon, alt);
      ant << seconds(t) << line;
    }
    if (!geo || !ant) throw std::runtime_error((dir / "groundtruth_geo.csv").string() + " or groundtruth_antenna.csv: write failed");
  }
  write_overview(*this, dir / "overview.png");
  sum.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return sum;
}

}  // namespace pceslam::sim
