#pragma once
/// Every parameter of a simulated drive, with its default, unit and range. scenario.yaml is
/// this struct written out; a run is reproduced from it byte for byte (`--config`).
///
/// Two seeds: `world_seed` draws what stands still (terrain, buildings, kerbs, poles, trees,
/// parked cars, districts), and with it the ground truth path; `seed` draws what changes from
/// one drive to the next (moving traffic, range noise, dropouts, intensity jitter, the rotor's
/// start azimuth, GPS errors). A localisation test maps one drive and localises a second one
/// with the same world_seed and another seed.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "pceslam/settings/table.hpp"

namespace pceslam::sim {

/// Scenario names the simulator builds.
[[nodiscard]] const std::vector<std::string>& scenario_names();

struct RouteConfig {
  double length_m = 1000.0;           ///< target route length (scales the world's grid)
  double max_speed_mps = 15.0;        ///< speed limit on straights; 0 = the sensor stands still
  double lateral_accel_mps2 = 2.5;    ///< sets the speed in curves: v = sqrt(a r)
  double accel_mps2 = 1.5;            ///< longitudinal acceleration
  double decel_mps2 = 2.0;            ///< braking
  double corner_radius_m = 9.0;       ///< radius of the turns at junctions (at most 12; parking 10)
  std::int64_t stop_every = 3;        ///< stop at every n-th junction passed (0 = never)
  double stop_duration_s = 3.0;       ///< standing time at each stop
  double swerve_every_m = 0.0;        ///< a swerve on a straight about this often (0 = never)
  double swerve_m = 1.5;              ///< how far out to the left and back
  double swerve_accel_mps2 = 5.0;     ///< its peak lateral acceleration at the speed limit
  double lane_change_every_m = 0.0;   ///< highway: into the fast lane and back about this often (0 = never)
  double lane_change_accel_mps2 = 3.0;  ///< a lane change's peak lateral acceleration at the speed limit
  bool reverse_into_bay = false;      ///< parking: at the end, past a free bay, reverse into it
  double hump_speed_mps = 6.7;        ///< over a speed hump (15 mph: 75 mm humps keep speeds below 20 mph, TRL 186)
};

struct WorldConfig {
  std::int64_t traffic = 4;           ///< moving vehicles
  std::int64_t pedestrians = 0;       ///< people walking round the blocks on the pavements
  std::int64_t cyclists = 0;          ///< cyclists riding round the blocks by the kerb
  double parked_cars = 0.6;           ///< fraction of kerb places taken by parked cars
  double trees = 0.5;                 ///< fraction of pavement places with a tree
  double glass = 0.0;                 ///< fraction of buildings with glass facades (mirrors: ghosts behind, or nothing)
  double facade_albedo = 0.5;         ///< diffuse reflectance of the buildings' walls at 905 nm
  double asphalt_albedo = 0.12;       ///< diffuse reflectance of the road's asphalt at 905 nm
  double dark_cars = 0.0;             ///< fraction of cars, parked and moving, painted black (Material::dark_car)
  bool wet_road = false;              ///< a water film on the asphalt: darker, as Lekner and Dorf's model says
  double open_squares = 0.0;          ///< fraction of a street grid's blocks that are open squares (no buildings)
  double foliage_depth_m = 0.0;       ///< mean depth a beam goes into a tree's crown, redrawn each firing (0: a solid crown)
  double terrain_slope_m = 1.5;       ///< amplitude of the gentle slopes (wavelengths 150-400 m)
  double terrain_bump_m = 0.04;       ///< amplitude of the road bumps (wavelengths 6-15 m)
  double tunnel_length_m = 500.0;     ///< tunnel scenario: length of the featureless tube
  double hump_every_m = 0.0;          ///< a speed hump across the street about this often along the route (0 = none)
  double hump_height_m = 0.075;       ///< its height (3.7 m long, round-top)
  double pothole_every_m = 0.0;       ///< a pothole in a wheel track about this often along the route (0 = none)
  double pothole_depth_m = 0.04;      ///< its depth (0.8 m long, 0.7 m wide, round-bottomed)
};

struct SensorConfig {
  std::string model = "vlp16";        ///< vlp16 or vlp16-hires
  double rpm = 600.0;                 ///< 300 to 1200
  std::string return_mode = "strongest";  ///< strongest, last or dual
  double range_noise_m = 0.02;        ///< sigma of the range noise
  double dropout = 0.002;             ///< probability that a return is lost
  double max_range_m = 100.0;         ///< no return beyond
  /// The detection floor: a diffuse target of 1 % reflectivity met head-on is returned out to
  /// this range, one of reflectivity r out to range_1pct_m * sqrt(r / 1 %) (the received power
  /// of an extended target falls with the range squared); 0 = every surface within max_range_m.
  double range_1pct_m = 0.0;
  /// T_vehicle_sensor: the sensor's origin in the vehicle frame (x forward, y left, z up, origin
  /// on the ground between the wheels) and its tilt there (roll about x, then pitch about y, then
  /// yaw about z, degrees: a roof rack is not level). groundtruth.tum is groundtruth_vehicle.tum
  /// times this, times the roof's vibration (motion.*).
  double mount_x_m = 0.0;
  double mount_y_m = 0.0;
  double mount_height_m = 1.9;        ///< sensor origin above the ground
  double mount_roll_deg = 0.0;
  double mount_pitch_deg = 0.0;
  double mount_yaw_deg = 0.0;
  double beam_divergence_deg = 0.17;  ///< beam width: returns split on edges it straddles (3 mrad)
  double cut_azimuth_deg = 0.0;       ///< where a sweep starts (as the driver cuts it) in groundtruth.tum
  double start_azimuth_deg = -1.0;    ///< rotor azimuth at the start; < 0 = drawn from the seed
  /// This unit's calibration errors (UnitCalibration): each laser's offsets drawn from these
  /// sigmas with unit_seed (0: the world seed); the decoder keeps the nominal table.
  std::uint64_t unit_seed = 0;
  double elevation_error_deg = 0.0;   ///< sigma of a laser's true elevation against the table
  double elevation_bias_deg = 0.0;    ///< every laser's true elevation this much above the table (the sweep's cones open)
  double azimuth_error_deg = 0.0;     ///< sigma of a laser's azimuth offset
  double range_offset_m = 0.0;        ///< sigma of a laser's range offset
  double range_scale_ppm = 0.0;       ///< sigma of a laser's range scale error
  double range_walk_m = 0.0;          ///< range bias of the weakest returns (0 at reflectivity 100, the negative on retro-reflectors)
  double clock_ppm = 0.0;             ///< the sensor clock's rate error against GPS time
};

struct GpsConfig {
  bool enabled = true;                ///< position packets carry NMEA at all
  double origin_lat_deg = 48.137154;  ///< geodetic origin of the world frame (x east, y north, z up)
  double origin_lon_deg = 11.576124;
  double origin_alt_m = 520.0;        ///< ellipsoidal height of the origin
  double sigma_h_m = 1.5;             ///< horizontal error sigma, per axis (east, north)
  double sigma_v_m = 3.0;             ///< vertical error sigma
  double drift_tau_s = 60.0;          ///< correlation time of the slow drift
  double white_fraction = 0.2;        ///< share of the variance that is white (the rest drifts)
  double rate_hz = 1.0;               ///< fixes per second (1, 2, 5 or 10)
  std::string outages;                ///< extra outages "t0-t1,t2-t3" in seconds from the start
  double reacquire_s = 3.0;           ///< after leaving a covered area, seconds until the next fix
  double uere_m = 1.0;                ///< user equivalent range error: HDOP = sigma_h / uere
  /// The antenna's phase centre in the vehicle frame, m: NMEA positions are the antenna's
  /// (groundtruth_antenna.csv), not the sensor's. The default is where the default sensor sits.
  double antenna_x_m = 0.0;
  double antenna_y_m = 0.0;
  double antenna_z_m = 1.9;
  std::int64_t position_every = 14;   ///< one position packet per this many data packets (VLP-16 manual 8.2.2)
};

/// How the sensor moves on the vehicle's body, beyond the body resting on the road (issue 18).
/// All zero is the rigid car of the first simulator (every scenario but rough).
struct MotionConfig {
  /// Body roll per lateral acceleration and pitch per longitudinal acceleration, degrees per
  /// m/s^2, about the ground under the sensor (so the roof sways as well as tilts). The body
  /// follows the acceleration of the last `body_lag_s` (its suspension is not instantaneous).
  double roll_deg_per_mps2 = 0.0;
  double pitch_deg_per_mps2 = 0.0;
  double body_lag_s = 0.3;
  /// The roof's vibration (engine and road): band-limited between low_hz and high_hz, RMS of the
  /// vertical displacement and of roll and pitch each at 10 m/s and above; at rest 20 % of it
  /// (the engine alone), in between in proportion to the speed. Drawn from `seed`.
  double vibration_m = 0.0;
  double vibration_deg = 0.0;
  double vibration_low_hz = 3.0;
  double vibration_high_hz = 30.0;
  /// The body on its springs: the heave, pitch and roll the four wheels' contact points give a
  /// rigid body, through a second-order low-pass of this natural frequency and damping ratio
  /// (0 Hz: the body rigid on its wheels, as before).
  double suspension_hz = 0.0;
  double suspension_damping = 0.3;
};

struct NetworkConfig {
  std::int64_t data_port = 2368;
  std::int64_t position_port = 8308;
  double latency_us = 150.0;          ///< from the packet's last firing to the capture stamp
};

struct SimConfig {
  std::string scenario = "urban-loop";
  std::uint64_t seed = 1;             ///< traffic, sensor noise, start azimuth, GPS errors
  std::uint64_t world_seed = 0;       ///< the static world and so the route's ground; 0 = seed
  std::string start_time = "2026-06-01T10:00:00Z";  ///< UTC of the first firing (ISO 8601), 1980 to 2079
  double duration_s = 0.0;            ///< 0 = one pass of the route; else cut or extended (standing)
  RouteConfig route;
  WorldConfig world;
  SensorConfig sensor;
  GpsConfig gps;
  MotionConfig motion;
  NetworkConfig network;
};

/// The seed the static world is built from: world_seed, or seed when world_seed is 0 (so a
/// configuration without world_seed builds the world it always did).
[[nodiscard]] constexpr std::uint64_t world_seed_of(const SimConfig& config) noexcept {
  return config.world_seed != 0 ? config.world_seed : config.seed;
}

/// The defaults of a scenario; nullopt when the name is unknown. They are the ideal sensor and
/// vehicle (exact geometry): apply_profile(c, "real") adds the imperfections.
[[nodiscard]] std::optional<SimConfig> scenario_defaults(std::string_view name);

/// "real" and "ideal": pceslam-sim's --profile (real the default).
[[nodiscard]] const std::vector<std::string>& profile_names();
/// "real": the unit's calibration errors, the mount's tilt and offset and the body's roll,
/// pitch and vibration at the magnitudes BENCHMARK.md lists with their sources (several are
/// assumptions); "ideal": nothing changed (a scenario's own defaults). Returns an error for any
/// other name: throws settings::ConfigError.
void apply_profile(SimConfig& config, std::string_view profile);

/// Every settable parameter by its dotted key ("sensor.rpm"): type, range, default, what it is;
/// what --set, --list and scenario.yaml take.
[[nodiscard]] const settings::Table<SimConfig>& parameter_table();

/// Checks ranges and combinations; returns the problems (empty when the configuration is valid).
[[nodiscard]] std::vector<std::string> validate(const SimConfig& config);

/// The configuration as YAML with one comment per key.
[[nodiscard]] std::string to_yaml(const SimConfig& config);

/// Reads a YAML file written by to_yaml() (or by hand): the scenario's defaults first, then
/// every key in the file. Throws settings::ConfigError naming the file, the line, the column and
/// the reason.
[[nodiscard]] SimConfig load_yaml(const std::filesystem::path& path);

/// start_time as ns since the Unix epoch; nullopt when it is not "YYYY-MM-DDThh:mm:ss[.f]Z".
[[nodiscard]] std::optional<std::int64_t> parse_utc(std::string_view iso);

/// Parses "t0-t1,t2-t3" (seconds); nullopt when malformed.
[[nodiscard]] std::optional<std::vector<std::pair<double, double>>> parse_intervals(std::string_view text);

}  // namespace pceslam::sim
