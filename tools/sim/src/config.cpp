#include "pceslam/sim/config.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <sstream>

#include "pceslam/sim/scenario.hpp"

namespace pceslam::sim {
namespace {

constexpr std::int64_t kNmeaFirstNs = 315'532'800'000'000'000LL;  // 1980-01-01T00:00:00Z
constexpr std::int64_t kNmeaEndNs = 3'471'292'800'000'000'000LL;   // 2080-01-01T00:00:00Z

constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

const settings::Table<SimConfig>& parameter_table() {
  static const settings::Table<SimConfig> table = [] {
    settings::Table<SimConfig> t;
    t.choice("scenario", scenario_names(), "world and route: urban-loop, parking, tunnel, repeated-streets, demo, rough, city, highway",
             [](auto& c) -> auto& { return c.scenario; });
    t.integer("seed", "", std::numeric_limits<std::uint64_t>::min(), std::numeric_limits<std::uint64_t>::max(), "seed of what varies between drives (traffic, noise, dropouts, intensity, start azimuth, GPS errors); same seeds, same bytes",
              [](auto& c) -> auto& { return c.seed; });
    t.integer("world_seed", "", std::numeric_limits<std::uint64_t>::min(), std::numeric_limits<std::uint64_t>::max(), "seed of the static world (terrain, buildings, kerbs, poles, trees, parked cars), 0 to 2^64-1; 0 = seed",
              [](auto& c) -> auto& { return c.world_seed; });
    t.string("start_time", "UTC of the first firing, ISO 8601, years 1980 to 2079 (NMEA)",
             [](auto& c) -> auto& { return c.start_time; });
    t.real("duration_s", "", 0, 86400, "seconds of data; 0 = one pass of the route, longer = standing at the end",
           [](auto& c) -> auto& { return c.duration_s; });
    t.real("route.length_m", "", 50, 100000, "target route length in metres (scales the world)",
           [](auto& c) -> auto& { return c.route.length_m; });
    t.real("route.max_speed_mps", "", 0, 40, "speed limit on straights in m/s; 0 = the sensor stands still",
           [](auto& c) -> auto& { return c.route.max_speed_mps; });
    t.real("route.lateral_accel_mps2", "", 0.2, 8, "lateral acceleration in curves, m/s^2",
           [](auto& c) -> auto& { return c.route.lateral_accel_mps2; });
    t.real("route.accel_mps2", "", 0.1, 5, "longitudinal acceleration, m/s^2",
           [](auto& c) -> auto& { return c.route.accel_mps2; });
    t.real("route.decel_mps2", "", 0.1, 8, "braking, m/s^2",
           [](auto& c) -> auto& { return c.route.decel_mps2; });
    t.real("route.corner_radius_m", "", 2, 3000, "radius of the turns, m; at most 12 in the streets, 10 in the car park, 3000 on the highway",
           [](auto& c) -> auto& { return c.route.corner_radius_m; });
    t.integer("route.stop_every", "", std::int64_t{0}, std::int64_t{1000}, "stop at every n-th junction passed (0 = never)",
              [](auto& c) -> auto& { return c.route.stop_every; });
    t.real("route.stop_duration_s", "", 0, 600, "standing time at a stop, s",
           [](auto& c) -> auto& { return c.route.stop_duration_s; });
    t.real("route.swerve_every_m", "", 0, 100000, "a swerve on a straight about this often, m (0 = never)",
           [](auto& c) -> auto& { return c.route.swerve_every_m; });
    t.real("route.swerve_m", "", 0.1, 1.5, "how far a swerve goes out to the left and back, m (within the car's own side of the road)",
           [](auto& c) -> auto& { return c.route.swerve_m; });
    t.real("route.swerve_accel_mps2", "", 0.5, 8, "a swerve's peak lateral acceleration at the speed limit, m/s^2",
           [](auto& c) -> auto& { return c.route.swerve_accel_mps2; });
    t.real("route.lane_change_every_m", "", 0, 100000, "highway: into the fast lane, 150-400 m there, and back, about this often, m, when no overtaking vehicle is in the way (0 = never)",
           [](auto& c) -> auto& { return c.route.lane_change_every_m; });
    t.real("route.lane_change_accel_mps2", "", 0.5, 8, "a lane change's peak lateral acceleration at the speed limit, m/s^2",
           [](auto& c) -> auto& { return c.route.lane_change_accel_mps2; });
    t.boolean("route.reverse_into_bay", "parking: at the end of the route, past a free bay, stop and reverse into it (rear first, a 5 m arc, at up to 1.5 m/s)",
              [](auto& c) -> auto& { return c.route.reverse_into_bay; });
    t.real("route.hump_speed_mps", "", 1, 15, "the speed over a speed hump, m/s (it brakes before at decel_mps2)",
           [](auto& c) -> auto& { return c.route.hump_speed_mps; });
    t.integer("world.traffic", "", std::int64_t{0}, std::int64_t{200}, "moving vehicles, at least 15 m apart on each road they share",
              [](auto& c) -> auto& { return c.world.traffic; });
    t.integer("world.pedestrians", "", std::int64_t{0}, std::int64_t{2000}, "people walking round the blocks on the pavements at 1.1-1.6 m/s (street scenarios)",
              [](auto& c) -> auto& { return c.world.pedestrians; });
    t.integer("world.cyclists", "", std::int64_t{0}, std::int64_t{500}, "cyclists riding round the blocks by the kerb at 4-6 m/s (street scenarios)",
              [](auto& c) -> auto& { return c.world.cyclists; });
    t.real("world.parked_cars", "", 0, 1, "fraction of kerb places with a parked car",
           [](auto& c) -> auto& { return c.world.parked_cars; });
    t.real("world.trees", "", 0, 1, "fraction of pavement places with a tree",
           [](auto& c) -> auto& { return c.world.trees; });
    t.real("world.glass", "", 0, 1, "fraction of buildings with glass facades: the beam is mirrored (a ghost behind the pane, or no return), 3 degrees from head-on the pane itself",
           [](auto& c) -> auto& { return c.world.glass; });
    t.real("world.facade_albedo", "", 0.01, 1, "diffuse reflectance of the buildings' walls at 905 nm (the VLP-16 reports it as reflectivity 0-100 times the cosine of the incidence)",
           [](auto& c) -> auto& { return c.world.facade_albedo; });
    t.real("world.asphalt_albedo", "", 0.01, 1, "diffuse reflectance of the road's asphalt at 905 nm",
           [](auto& c) -> auto& { return c.world.asphalt_albedo; });
    t.real("world.dark_cars", "", 0, 1, "fraction of cars, parked and moving, painted black: reflectance 0.05 at 905 nm against 0.4",
           [](auto& c) -> auto& { return c.world.dark_cars; });
    t.boolean("world.wet_road", "a water film on the asphalt: a 0.25 asphalt returns 62 % of its dry figure head-on, 27 % at 80 degrees' incidence, 11 % at 85 (Fresnel at the film, light held in it by total internal reflection: Lekner and Dorf 1988)",
              [](auto& c) -> auto& { return c.world.wet_road; });
    t.real("world.open_squares", "", 0, 1, "fraction of the street grid's blocks that are open squares: paved, lamp posts and a few trees, no buildings (few features constrain the motion)",
           [](auto& c) -> auto& { return c.world.open_squares; });
    t.real("world.foliage_depth_m", "", 0, 1, "mean depth a beam goes into a tree's crown before it returns, m (exponential, at most 1.5 m, drawn anew at each firing: leaves moving in the wind); 0 = a solid crown",
           [](auto& c) -> auto& { return c.world.foliage_depth_m; });
    t.real("world.hump_every_m", "", 0, 100000, "a round-top speed hump (3.7 m long) across the street about this often along the route, m, on straights clear of stops (0 = none; not on the highway or in the car park)",
           [](auto& c) -> auto& { return c.world.hump_every_m; });
    t.real("world.hump_height_m", "", 0.025, 0.1, "a speed hump's height, m (25-100 mm: the UK's Highways (Road Humps) Regulations 1999)",
           [](auto& c) -> auto& { return c.world.hump_height_m; });
    t.real("world.pothole_every_m", "", 0, 100000, "a pothole in the left or right wheel track about this often along the route, m (0 = none; the streets, not the highway or the car park)",
           [](auto& c) -> auto& { return c.world.pothole_every_m; });
    t.real("world.pothole_depth_m", "", 0.01, 0.15, "a pothole's depth, m (0.8 m long, 0.7 m wide, round-bottomed; 40 mm is a usual repair threshold)",
           [](auto& c) -> auto& { return c.world.pothole_depth_m; });
    t.real("world.terrain_slope_m", "", 0, 20, "amplitude of the gentle slopes, m",
           [](auto& c) -> auto& { return c.world.terrain_slope_m; });
    t.real("world.terrain_bump_m", "", 0, 0.5, "amplitude of the road bumps, m",
           [](auto& c) -> auto& { return c.world.terrain_bump_m; });
    t.real("world.tunnel_length_m", "", 50, 5000, "tunnel scenario: length of the tunnel, m",
           [](auto& c) -> auto& { return c.world.tunnel_length_m; });
    t.choice("sensor.model", std::vector<std::string>{"vlp16", "vlp16-hires"}, "vlp16 or vlp16-hires",
             [](auto& c) -> auto& { return c.sensor.model; });
    t.real("sensor.rpm", "", 300, 1200, "rotation rate, 300 to 1200 rpm",
           [](auto& c) -> auto& { return c.sensor.rpm; });
    t.choice("sensor.return_mode", std::vector<std::string>{"strongest", "last", "dual"}, "strongest, last or dual",
             [](auto& c) -> auto& { return c.sensor.return_mode; });
    t.real("sensor.range_noise_m", "", 0, 1, "sigma of the range noise, m",
           [](auto& c) -> auto& { return c.sensor.range_noise_m; });
    t.real("sensor.dropout", "", 0, 1, "probability that a return is lost",
           [](auto& c) -> auto& { return c.sensor.dropout; });
    t.real("sensor.max_range_m", "", 1, 130, "no return beyond this range, m",
           [](auto& c) -> auto& { return c.sensor.max_range_m; });
    t.real("sensor.range_1pct_m", "", 0, 1000, "detection floor: a diffuse 1 % target met head-on returns out to this range, reflectivity r out to it times sqrt(r / 1 %), m; retro-reflectors always (0 = no floor)",
           [](auto& c) -> auto& { return c.sensor.range_1pct_m; });
    t.real("sensor.mount_x_m", "", -3, 3, "the sensor's origin in the vehicle frame, forward of its origin, m",
           [](auto& c) -> auto& { return c.sensor.mount_x_m; });
    t.real("sensor.mount_y_m", "", -1.5, 1.5, "the sensor's origin in the vehicle frame, left of its origin, m",
           [](auto& c) -> auto& { return c.sensor.mount_y_m; });
    t.real("sensor.mount_height_m", "", 0.3, 5, "sensor origin above the ground (the vehicle frame's origin), m",
           [](auto& c) -> auto& { return c.sensor.mount_height_m; });
    t.real("sensor.mount_roll_deg", "", -10, 10, "the sensor's roll on the vehicle (about x, first), degrees",
           [](auto& c) -> auto& { return c.sensor.mount_roll_deg; });
    t.real("sensor.mount_pitch_deg", "", -10, 10, "the sensor's pitch on the vehicle (about y, second), degrees",
           [](auto& c) -> auto& { return c.sensor.mount_pitch_deg; });
    t.real("sensor.mount_yaw_deg", "", -180, 180, "the sensor's yaw on the vehicle (about z, last), degrees",
           [](auto& c) -> auto& { return c.sensor.mount_yaw_deg; });
    t.real("sensor.beam_divergence_deg", "", 0, 2, "beam width; an edge inside it gives two returns, degrees",
           [](auto& c) -> auto& { return c.sensor.beam_divergence_deg; });
    t.real("sensor.cut_azimuth_deg", "", 0, 359.99, "azimuth where a sweep starts (as the driver cuts), degrees",
           [](auto& c) -> auto& { return c.sensor.cut_azimuth_deg; });
    t.real("sensor.start_azimuth_deg", "", -1, 359.99, "rotor azimuth at the start, degrees; < 0 = from the seed",
           [](auto& c) -> auto& { return c.sensor.start_azimuth_deg; });
    t.integer("sensor.unit_seed", "", std::numeric_limits<std::uint64_t>::min(), std::numeric_limits<std::uint64_t>::max(), "seed of this unit's calibration errors (the same unit in every drive); 0 = world_seed",
              [](auto& c) -> auto& { return c.sensor.unit_seed; });
    t.real("sensor.elevation_error_deg", "", 0, 2, "sigma of each laser's true elevation against the nominal table, degrees",
           [](auto& c) -> auto& { return c.sensor.elevation_error_deg; });
    t.real("sensor.elevation_bias_deg", "", -1, 1, "every laser's true elevation this much above the nominal table, degrees (KITTI's HDL-64E: 0.205, found by IMLS-SLAM; the decoded sweep bends down with the range)",
           [](auto& c) -> auto& { return c.sensor.elevation_bias_deg; });
    t.real("sensor.azimuth_error_deg", "", 0, 2, "sigma of each laser's azimuth offset, degrees",
           [](auto& c) -> auto& { return c.sensor.azimuth_error_deg; });
    t.real("sensor.range_offset_m", "", 0, 0.5, "sigma of each laser's range offset, m",
           [](auto& c) -> auto& { return c.sensor.range_offset_m; });
    t.real("sensor.range_scale_ppm", "", 0, 10000, "sigma of each laser's range scale error, parts per million",
           [](auto& c) -> auto& { return c.sensor.range_scale_ppm; });
    t.real("sensor.range_walk_m", "", 0, 0.5, "range bias of the weakest returns, 0 at reflectivity 100, as much shorter on the brightest retro-reflector, m",
           [](auto& c) -> auto& { return c.sensor.range_walk_m; });
    t.real("sensor.clock_ppm", "", -500, 500, "the sensor clock's rate error against GPS time (restarted by each PPS pulse when locked), ppm",
           [](auto& c) -> auto& { return c.sensor.clock_ppm; });
    t.boolean("gps.enabled", "position packets carry NMEA sentences",
              [](auto& c) -> auto& { return c.gps.enabled; });
    t.real("gps.origin_lat_deg", "", -85, 85, "latitude of the world origin, degrees",
           [](auto& c) -> auto& { return c.gps.origin_lat_deg; });
    t.real("gps.origin_lon_deg", "", -180, 180, "longitude of the world origin, degrees",
           [](auto& c) -> auto& { return c.gps.origin_lon_deg; });
    t.real("gps.origin_alt_m", "", -500, 9000, "ellipsoidal height of the world origin, m",
           [](auto& c) -> auto& { return c.gps.origin_alt_m; });
    t.real("gps.sigma_h_m", "", 0, 100, "horizontal error sigma per axis, m",
           [](auto& c) -> auto& { return c.gps.sigma_h_m; });
    t.real("gps.sigma_v_m", "", 0, 200, "vertical error sigma, m",
           [](auto& c) -> auto& { return c.gps.sigma_v_m; });
    t.real("gps.drift_tau_s", "", 0.1, 36000, "correlation time of the drift, s",
           [](auto& c) -> auto& { return c.gps.drift_tau_s; });
    t.real("gps.white_fraction", "", 0, 1, "share of the error variance that is white noise",
           [](auto& c) -> auto& { return c.gps.white_fraction; });
    t.real("gps.rate_hz", "", 1, 10, "fixes per second: 1, 2, 5 or 10",
           [](auto& c) -> auto& { return c.gps.rate_hz; });
    t.string("gps.outages", "extra outages, \"t0-t1,t2-t3\" in seconds from the start",
             [](auto& c) -> auto& { return c.gps.outages; });
    t.real("gps.reacquire_s", "", 0, 600, "seconds without a fix after leaving a covered area",
           [](auto& c) -> auto& { return c.gps.reacquire_s; });
    t.real("gps.uere_m", "", 0.01, 100, "user equivalent range error; HDOP = sigma_h / uere, m",
           [](auto& c) -> auto& { return c.gps.uere_m; });
    t.real("gps.antenna_x_m", "", -5, 5, "the antenna in the vehicle frame, forward of its origin, m (NMEA is the antenna's path)",
           [](auto& c) -> auto& { return c.gps.antenna_x_m; });
    t.real("gps.antenna_y_m", "", -3, 3, "the antenna in the vehicle frame, left of its origin, m",
           [](auto& c) -> auto& { return c.gps.antenna_y_m; });
    t.real("gps.antenna_z_m", "", 0, 6, "the antenna in the vehicle frame, above the ground, m",
           [](auto& c) -> auto& { return c.gps.antenna_z_m; });
    t.integer("gps.position_every", "", std::int64_t{1}, std::int64_t{10000}, "one position packet per this many data packets",
              [](auto& c) -> auto& { return c.gps.position_every; });
    t.real("motion.roll_deg_per_mps2", "", 0, 2, "body roll per lateral acceleration, degrees per m/s^2 (0: a rigid body)",
           [](auto& c) -> auto& { return c.motion.roll_deg_per_mps2; });
    t.real("motion.pitch_deg_per_mps2", "", 0, 2, "body pitch per longitudinal acceleration (nose down when braking), degrees per m/s^2",
           [](auto& c) -> auto& { return c.motion.pitch_deg_per_mps2; });
    t.real("motion.body_lag_s", "", 0, 2, "the body follows the mean acceleration of this many seconds, s",
           [](auto& c) -> auto& { return c.motion.body_lag_s; });
    t.real("motion.vibration_m", "", 0, 0.05, "RMS of the roof's vertical vibration at 10 m/s and above (20 % at rest), m",
           [](auto& c) -> auto& { return c.motion.vibration_m; });
    t.real("motion.vibration_deg", "", 0, 2, "RMS of the roof's roll and pitch vibration each at 10 m/s and above, degrees",
           [](auto& c) -> auto& { return c.motion.vibration_deg; });
    t.real("motion.vibration_low_hz", "", 0.5, 200, "lowest frequency of the vibration, Hz",
           [](auto& c) -> auto& { return c.motion.vibration_low_hz; });
    t.real("motion.vibration_high_hz", "", 0.5, 200, "highest frequency of the vibration, Hz",
           [](auto& c) -> auto& { return c.motion.vibration_high_hz; });
    t.real("motion.suspension_hz", "", 0, 20, "the body's natural frequency on its springs, Hz: the wheels' heave, pitch and roll reach it through a second-order low-pass (0 = a rigid body on its wheels)",
           [](auto& c) -> auto& { return c.motion.suspension_hz; });
    t.real("motion.suspension_damping", "", 0.05, 2, "the suspension's damping ratio",
           [](auto& c) -> auto& { return c.motion.suspension_damping; });
    t.integer("network.data_port", "", std::int64_t{1}, std::int64_t{65535}, "UDP port of the data packets",
              [](auto& c) -> auto& { return c.network.data_port; });
    t.integer("network.position_port", "", std::int64_t{1}, std::int64_t{65535}, "UDP port of the position packets",
              [](auto& c) -> auto& { return c.network.position_port; });
    t.real("network.latency_us", "", 0, 1e6, "from a packet's last firing to its capture stamp, us",
           [](auto& c) -> auto& { return c.network.latency_us; });
    return t;
  }();
  return table;
}

namespace {

template <class T>
bool parse_number(std::string_view text, T& out) {
  const char* b = text.data();
  const char* e = text.data() + text.size();
  const auto r = std::from_chars(b, e, out);
  return r.ec == std::errc{} && r.ptr == e;
}

}  // namespace

const std::vector<std::string>& scenario_names() {
  static const std::vector<std::string> names{"urban-loop", "parking", "tunnel", "repeated-streets", "demo", "rough", "city", "highway"};
  return names;
}

std::optional<SimConfig> scenario_defaults(std::string_view name) {
  SimConfig c;
  c.scenario = std::string(name);
  if (name == "urban-loop") {
    return c;
  }
  if (name == "parking") {
    c.route.length_m = 540.0;
    c.route.max_speed_mps = 3.0;
    c.route.lateral_accel_mps2 = 1.5;
    c.route.corner_radius_m = 4.5;
    c.route.stop_every = 4;
    c.route.stop_duration_s = 2.0;
    c.world.traffic = 2;
    c.world.parked_cars = 0.7;
    c.world.terrain_slope_m = 0.4;
    c.world.terrain_bump_m = 0.02;
    return c;
  }
  if (name == "tunnel") {
    c.route.stop_every = 0;
    c.route.max_speed_mps = 14.0;
    c.world.traffic = 2;
    return c;
  }
  if (name == "repeated-streets") {
    c.route.length_m = 1500.0;
    c.route.stop_every = 4;
    return c;
  }
  if (name == "rough") {
    // urban-loop's streets, driven like a hurried driver in town (issue 18's magnitudes): hard
    // braking and acceleration (3-5 m/s^2), fast corners (lateral 4-6 m/s^2), a stop at every
    // second junction; the body rolls and pitches with it and the roof shakes (mm and tenths of
    // a degree, a few Hz to tens of Hz). The roll and pitch gradients are assumptions of a
    // passenger car's order (0.4 and 0.25 degrees per m/s^2: 2 degrees of roll at 5 m/s^2, a
    // 1.1 degree nose dive at 4.5 m/s^2), not measurements; BENCHMARK.md lists them as such.
    c.route.max_speed_mps = 15.0;
    c.route.lateral_accel_mps2 = 5.0;
    c.route.accel_mps2 = 3.5;
    c.route.decel_mps2 = 4.5;
    c.route.stop_every = 2;
    c.route.stop_duration_s = 2.0;
    c.route.swerve_every_m = 120.0;  // round a parked van, a cyclist, a pothole: 1.5 m out at 5 m/s^2
    c.world.hump_every_m = 250.0;    // traffic calming: brake hard to 15 mph, over, and off again
    c.motion.roll_deg_per_mps2 = 0.4;
    c.motion.pitch_deg_per_mps2 = 0.25;
    c.motion.vibration_m = 0.002;
    c.motion.vibration_deg = 0.05;
    // A town in the day: people on the pavements and cyclists by the kerb, moving past the car.
    c.world.pedestrians = 60;
    c.world.cyclists = 8;
    return c;
  }
  if (name == "city") {
    // A drive of 5 km (9.5 minutes) through a town that comes back to where it has been: the
    // streets 111 m apart, a speed limit of 50 km/h, a stop at every third junction, traffic,
    // people on the pavements and cyclists by the kerb. (The corners' arcs cut 40 m off the
    // 5,100 m of centre line.)
    c.route.length_m = 5100.0;
    c.route.max_speed_mps = 13.9;
    c.world.traffic = 24;
    c.world.pedestrians = 80;
    c.world.cyclists = 12;
    return c;
  }
  if (name == "highway") {
    // 6 km of motorway at 100 km/h (3.6 minutes): bends of 1.5 km radius (0.5 m/s^2 at that
    // speed), no stops, traffic overtaking in the fast lane and coming the other way, few trees.
    c.route.length_m = 6000.0;
    c.route.max_speed_mps = 27.8;
    c.route.corner_radius_m = 1500.0;
    c.route.stop_every = 0;
    c.world.traffic = 10;
    c.world.trees = 0.3;
    c.world.parked_cars = 0.0;
    return c;
  }
  if (name == "demo") {
    // One lap of two blocks (about 58 s with a stop), then standing until 60 s.
    c.route.length_m = 300.0;
    c.route.max_speed_mps = 12.0;
    c.route.stop_every = 3;
    c.world.traffic = 2;
    c.duration_s = 60.0;
    return c;
  }
  return std::nullopt;
}

const std::vector<std::string>& profile_names() {
  static const std::vector<std::string> names{"real", "ideal"};
  return names;
}

void apply_profile(SimConfig& c, std::string_view profile) {
  if (profile == "ideal") return;
  if (profile != "real") throw settings::ConfigError("--profile " + std::string(profile) + ": '" + std::string(profile) + "' is not one of real|ideal");
  // The unit (BENCHMARK.md "A road as hard as the real one" gives each magnitude's source):
  // per-laser elevation 0.1 deg and azimuth 0.05 deg (assumptions: the datasheet gives no
  // angular accuracy), range offset 1.5 cm (the datasheet's +-3 cm typical, with the 2 cm noise),
  // range scale 500 ppm and walk 3 cm (assumptions), a clock 20 ppm off (a quartz's tolerance).
  c.sensor.elevation_error_deg = 0.1;
  // And every laser 0.205 deg above the table, as KITTI's HDL-64E was: the error IMLS-SLAM
  // (Deschaud, ICRA 2018) found in that unit's intrinsic calibration, which KISS-ICP and CT-ICP
  // correct on KITTI. A real unit's measured error, though of another model: no VLP-16's is
  // published, and this project's own captures cannot give one (BENCHMARK.md).
  c.sensor.elevation_bias_deg = 0.205;
  c.sensor.azimuth_error_deg = 0.05;
  c.sensor.range_offset_m = 0.015;
  c.sensor.range_scale_ppm = 500.0;
  c.sensor.range_walk_m = 0.03;
  c.sensor.clock_ppm = 20.0;
  // The mount: a roof rack set by eye (an assumption): tilted by 1-2 degrees, 0.6 m forward and
  // 0.2 m left of the vehicle's origin.
  c.sensor.mount_x_m = 0.6;
  c.sensor.mount_y_m = 0.2;
  c.sensor.mount_roll_deg = 1.0;
  c.sensor.mount_pitch_deg = -1.5;
  c.sensor.mount_yaw_deg = 2.0;
  // The body: rough's roll and pitch with the acceleration (a passenger car's order, an
  // assumption) and the roof's vibration (issue 18's mm and sub-degree, 3-30 Hz).
  c.motion.roll_deg_per_mps2 = 0.4;
  c.motion.pitch_deg_per_mps2 = 0.25;
  c.motion.vibration_m = 0.002;
  c.motion.vibration_deg = 0.05;
  // The streets: a round-top speed hump (75 mm, TRL's standard 3.7 m) every 300 m or so of the
  // route where a straight leaves room (an assumption of a traffic-calmed town; rough has 250 m).
  if (c.world.hump_every_m == 0.0) c.world.hump_every_m = 300.0;
  c.route.reverse_into_bay = true;  // in the car park: parked rear first, as drivers do
  // Tree crowns porous and moving: returns from 0.3 m into them on average (an assumption).
  if (c.world.foliage_depth_m == 0.0) c.world.foliage_depth_m = 0.3;
  // A town has its squares: one block in ten open (an assumption).
  if (c.world.open_squares == 0.0) c.world.open_squares = 0.1;
  // On the highway: overtaking, about every 1.5 km, briskly (3 m/s^2 at 100 km/h: an assumption).
  if (c.route.lane_change_every_m == 0.0) c.route.lane_change_every_m = 1500.0;
  // What the surfaces return, against a real VLP-16 on a car in a town (the OpenDaVINCI
  // downtown capture, `pceslam-decode --rings`; BENCHMARK.md has the table): its upward rings
  // report walls at a median 11-19 (0.5 gave 38), its ground rings asphalt at 4-6 at 75-81
  // degrees' incidence (0.12 gave 3), and it returns ground at 40 m reported at 0-1, so a 1 %
  // target comes back from at least 57 m.
  c.world.facade_albedo = 0.2;
  c.world.asphalt_albedo = 0.25;
  c.sensor.range_1pct_m = 60.0;
  // About a fifth of cars are black (Axalta's global colour popularity reports: 18-19 %).
  if (c.world.dark_cars == 0.0) c.world.dark_cars = 0.19;
  // The body on its springs: a passenger car's body bounces at 1-1.5 Hz with a damping ratio of
  // 0.2-0.4 (Gillespie, Fundamentals of Vehicle Dynamics, 1992); and a pothole 40 mm deep (a
  // usual repair threshold) in a wheel track about every 150 m of street (an assumption).
  if (c.motion.suspension_hz == 0.0) c.motion.suspension_hz = 1.2;
  if (c.world.pothole_every_m == 0.0) c.world.pothole_every_m = 150.0;
  // One building in ten with a glass curtain wall (an assumption of a town centre's share).
  if (c.world.glass == 0.0) c.world.glass = 0.1;
}

std::vector<std::string> validate(const SimConfig& c) {
  std::vector<std::string> errors;
  if (!scenario_defaults(c.scenario)) errors.push_back("scenario: unknown '" + c.scenario + "'");
  if (const auto start = parse_utc(c.start_time); !start) {
    errors.push_back("start_time: '" + c.start_time + "' is not YYYY-MM-DDThh:mm:ss[.fff]Z");
  } else if (const double d = c.duration_s > 0 && c.duration_s <= 86400 ? c.duration_s : 0.0;
             *start < kNmeaFirstNs || *start + static_cast<std::int64_t>(d * 1e9) >= kNmeaEndNs) {
    // RMC dates have two-digit years, which decoders read as 1980-2079 (80-99 are 19xx).
    errors.push_back("start_time: '" + c.start_time + "': the drive must lie in the years 1980 to 2079 (NMEA two-digit years)");
  }
  if (!parse_intervals(c.gps.outages)) errors.push_back("gps.outages: '" + c.gps.outages + "' is not \"t0-t1,t2-t3\" with t0 < t1");
  const double r = c.gps.rate_hz;
  if (r != 1.0 && r != 2.0 && r != 5.0 && r != 10.0) errors.push_back("gps.rate_hz: must be 1, 2, 5 or 10");
  if (c.network.data_port == c.network.position_port) errors.push_back("network: data_port and position_port are equal");
  if (c.motion.vibration_low_hz >= c.motion.vibration_high_hz) {
    errors.push_back("motion.vibration_low_hz: must be below motion.vibration_high_hz");
  }
  // Ranges again: a config built in code bypasses the parser.
  for (auto& p : parameter_table().problems(c)) errors.push_back(std::move(p));
  // What the scenario's layout allows (route length, corner radius, traffic).
  for (auto& p : scenario_problems(c)) errors.push_back(std::move(p));
  return errors;
}

std::string to_yaml(const SimConfig& config) {
  std::ostringstream out;
  out << "# pceslam-sim: every parameter of this drive. Reproduce it with\n"
         "#   pceslam-sim --config scenario.yaml --out DIR\n"
         "# Frames: groundtruth.tum (T_world_sensor) = groundtruth_vehicle.tum (T_world_vehicle)\n"
         "#   * T_vehicle_sensor (sensor.mount_*) * the roof's vibration (motion.vibration_*);\n"
         "#   groundtruth_antenna.csv = T_world_vehicle * gps.antenna_* (what NMEA reports).\n";
  out << parameter_table().to_yaml(config);
  return out.str();
}

SimConfig load_yaml(const std::filesystem::path& path) {
  const auto& table = parameter_table();
  const std::vector<settings::FileValue> values = settings::read_yaml(path, table.keys());
  // The scenario's defaults first, whatever the order of the file; then every key as written.
  const std::size_t scenario = *table.find("scenario");
  SimConfig c;
  for (const auto& v : values) {
    if (v.index == scenario) table.apply(c, {v});
  }
  if (auto d = scenario_defaults(c.scenario)) {
    c = *d;
  }
  table.apply(c, values);
  return c;
}

std::optional<std::int64_t> parse_utc(std::string_view iso) {
  int y = 0, mo = 0, d = 0, h = 0, mi = 0, s = 0, n = 0;
  const std::string text(iso);
  if (std::sscanf(text.c_str(), "%4d-%2d-%2dT%2d:%2d:%2d%n", &y, &mo, &d, &h, &mi, &s, &n) != 6) return std::nullopt;
  std::size_t pos = static_cast<std::size_t>(n);
  std::int64_t frac_ns = 0;
  if (pos < text.size() && text[pos] == '.') {
    std::int64_t scale = 100'000'000;
    ++pos;
    if (pos >= text.size() || !std::isdigit(static_cast<unsigned char>(text[pos]))) return std::nullopt;
    while (pos < text.size() && std::isdigit(static_cast<unsigned char>(text[pos]))) {
      frac_ns += (text[pos] - '0') * scale;
      scale /= 10;
      ++pos;
    }
  }
  if (pos + 1 != text.size() || text[pos] != 'Z') return std::nullopt;
  if (y < 1970 || y > 2200 || mo < 1 || mo > 12 || d < 1 || d > 31 || h > 23 || mi > 59 || s > 59) return std::nullopt;
  std::tm tm{};
  tm.tm_year = y - 1900;
  tm.tm_mon = mo - 1;
  tm.tm_mday = d;
  tm.tm_hour = h;
  tm.tm_min = mi;
  tm.tm_sec = s;
  const std::time_t t = timegm(&tm);
  std::tm back{};
  gmtime_r(&t, &back);
  if (back.tm_mday != d) return std::nullopt;  // 31 April and the like
  return static_cast<std::int64_t>(t) * 1'000'000'000 + frac_ns;
}

std::optional<std::vector<std::pair<double, double>>> parse_intervals(std::string_view text) {
  std::vector<std::pair<double, double>> out;
  std::size_t pos = 0;
  while (pos < text.size()) {
    const std::size_t comma = std::min(text.find(',', pos), text.size());
    const std::string_view item = text.substr(pos, comma - pos);
    const std::size_t dash = item.find('-');
    if (dash == std::string_view::npos) return std::nullopt;
    double a = 0, b = 0;
    if (!parse_number(item.substr(0, dash), a) || !parse_number(item.substr(dash + 1), b)) return std::nullopt;
    if (!(a >= 0 && b > a)) return std::nullopt;
    out.emplace_back(a, b);
    pos = comma + 1;
  }
  return out;
}

}  // namespace pceslam::sim
