#include "pceslam/pipeline/config.hpp"

#include <charconv>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <variant>

namespace pceslam::pipeline {

double BackendConfig::heading_sigma_rad(double d) const { return drift_deg_per_100m * std::numbers::pi / 180.0 * std::sqrt(d / 100.0); }
double BackendConfig::tilt_sigma_rad(double d) const { return tilt_drift_deg_per_100m * std::numbers::pi / 180.0 * std::sqrt(d / 100.0); }
double BackendConfig::heading_drift_m(double d) const { return heading_sigma_rad(d) * d; }
double BackendConfig::across_drift_m(double d) const { return heading_drift_m(d) + step_sigma_pct / 100.0 * d; }
double BackendConfig::up_drift_m(double d) const { return tilt_sigma_rad(d) * d; }

std::string to_string(Deskew d) {
  switch (d) {
    case Deskew::none: return "none";
    case Deskew::batch: return "batch";
    case Deskew::continuous: return "continuous";
  }
  return "?";
}

namespace {

using Field = std::variant<double*, std::size_t*, bool*, Deskew*>;

struct Entry {
  ParameterInfo info;
  std::function<Field(PipelineConfig&)> field;
};

constexpr double kInf = std::numeric_limits<double>::infinity();

const std::vector<Entry>& table() {
  static const std::vector<Entry> entries = [] {
    std::vector<Entry> t;
    auto real = [&](std::string key, std::string unit, double lo, double hi, std::string what, auto get) {
      t.push_back({{std::move(key), "real", std::move(unit), std::move(what), lo, hi}, [get](PipelineConfig& c) -> Field { return get(c); }});
    };
    auto count = [&](std::string key, double lo, double hi, std::string what, auto get) {
      t.push_back({{std::move(key), "count", "", std::move(what), lo, hi}, [get](PipelineConfig& c) -> Field { return get(c); }});
    };
    auto flag = [&](std::string key, std::string what, auto get) {
      t.push_back({{std::move(key), "flag", "", std::move(what), 0, 1}, [get](PipelineConfig& c) -> Field { return get(c); }});
    };
    t.push_back({{"deskew", "deskew", "", "none, batch or continuous: motion correction of the mapping features", 0, 0},
                 [](PipelineConfig& c) -> Field { return &c.deskew; }});
    count("features.neighbours", 1, 20, "points either side for the smoothness (LOAM)", [](PipelineConfig& c) { return &c.features.neighbours; });
    count("features.sub_regions", 1, 64, "sub-regions per ring", [](PipelineConfig& c) { return &c.features.sub_regions; });
    count("features.edges_per_region", 0, 1000, "sweep-to-sweep: sharpest edges per sub-region", [](PipelineConfig& c) { return &c.features.edges_per_region; });
    count("features.planes_per_region", 0, 1000, "sweep-to-sweep: flattest planes per sub-region", [](PipelineConfig& c) { return &c.features.planes_per_region; });
    count("features.map_factor", 1, 100, "sweep-to-map takes this many times more features", [](PipelineConfig& c) { return &c.features.map_factor; });
    real("features.edge_threshold", "", 0, 10, "smoothness above which a point is an edge", [](PipelineConfig& c) { return &c.features.edge_threshold; });
    real("features.plane_threshold", "", 0, 10, "smoothness below which a point is planar", [](PipelineConfig& c) { return &c.features.plane_threshold; });
    real("features.min_range_m", "m", 0, 1000, "closer points are ignored (the vehicle itself)", [](PipelineConfig& c) { return &c.features.min_range_m; });
    real("features.max_range_m", "m", 0, 1000, "farther points are ignored", [](PipelineConfig& c) { return &c.features.max_range_m; });
    real("features.occlusion_ratio", "", 0, 10, "relative depth jump that marks an occluded edge", [](PipelineConfig& c) { return &c.features.occlusion_ratio; });
    real("features.parallel_ratio", "", 0, 10, "gap to a neighbour (relative to range) that marks a grazing beam", [](PipelineConfig& c) { return &c.features.parallel_ratio; });
    flag("sweep_to_sweep.enabled", "estimate the motion sweep to sweep (else constant velocity)", [](PipelineConfig& c) { return &c.sweep_to_sweep.enabled; });
    count("sweep_to_sweep.batches", 1, 16, "ring batches, solved in parallel", [](PipelineConfig& c) { return &c.sweep_to_sweep.batches; });
    count("sweep_to_sweep.max_iterations", 1, 100, "Levenberg-Marquardt iterations per batch", [](PipelineConfig& c) { return &c.sweep_to_sweep.max_iterations; });
    real("sweep_to_sweep.max_correspondence_m", "m", 0.01, 100, "nearest-neighbour distance limit", [](PipelineConfig& c) { return &c.sweep_to_sweep.max_correspondence_m; });
    real("sweep_to_sweep.lambda0", "", 0, 1e6, "initial LM damping (relative to the diagonal)", [](PipelineConfig& c) { return &c.sweep_to_sweep.lambda0; });
    count("sweep_to_sweep.min_correspondences", 6, 100000, "a batch with fewer pairs says nothing (the prior stands)", [](PipelineConfig& c) { return &c.sweep_to_sweep.min_correspondences; });
    real("sweep_to_sweep.residual_sigma_m", "m", 0.001, 10, "standard deviation of a point-to-plane or point-to-line distance between two sweeps", [](PipelineConfig& c) { return &c.sweep_to_sweep.residual_sigma_m; });
    real("sweep_to_sweep.kernel_m", "m", 0.001, 10, "Cauchy kernel width of the pairs", [](PipelineConfig& c) { return &c.sweep_to_sweep.kernel_m; });
    real("sweep_to_sweep.prior_sigma_m", "m", 0.0001, 100, "constant-velocity prior: standard deviation of a sweep's translation from the last one's", [](PipelineConfig& c) { return &c.sweep_to_sweep.prior_sigma_m; });
    real("sweep_to_sweep.prior_sigma_deg", "deg", 0.0001, 180, "constant-velocity prior: standard deviation of a sweep's roll and pitch from the last one's", [](PipelineConfig& c) { return &c.sweep_to_sweep.prior_sigma_deg; });
    real("sweep_to_sweep.prior_sigma_yaw_deg", "deg", 0.0001, 180, "constant-velocity prior: standard deviation of a sweep's yaw from the last one's", [](PipelineConfig& c) { return &c.sweep_to_sweep.prior_sigma_yaw_deg; });
    real("sweep_to_sweep.batch_sigma_deg", "deg", 0, 180, "a batch's roll and pitch error its normal matrix does not show (standard deviation)", [](PipelineConfig& c) { return &c.sweep_to_sweep.batch_sigma_deg; });
    real("sweep_to_sweep.batch_sigma_yaw_deg", "deg", 0, 180, "a batch's yaw error its normal matrix does not show (standard deviation)", [](PipelineConfig& c) { return &c.sweep_to_sweep.batch_sigma_yaw_deg; });
    real("sweep_to_sweep.batch_sigma_m", "m", 0, 100, "a batch's translation error its normal matrix does not show (standard deviation)", [](PipelineConfig& c) { return &c.sweep_to_sweep.batch_sigma_m; });
    real("mapping.local_radius_m", "m", 1, 10000, "map points within this of the vehicle form the local map", [](PipelineConfig& c) { return &c.mapping.local_radius_m; });
    real("mapping.voxel_m", "m", 0.01, 100, "map voxel filter: at most one point per voxel", [](PipelineConfig& c) { return &c.mapping.voxel_m; });
    real("mapping.source_voxel_m", "m", 0, 100, "registered points: at most one per voxel (0 = all)", [](PipelineConfig& c) { return &c.mapping.source_voxel_m; });
    count("mapping.downsample_every", 1, 100000, "sweeps between crops of the map to the local radius", [](PipelineConfig& c) { return &c.mapping.downsample_every; });
    count("mapping.max_iterations", 1, 1000, "ICP iterations", [](PipelineConfig& c) { return &c.mapping.max_iterations; });
    real("mapping.error_threshold_m", "m", 0, 10, "ICP stops when the mean absolute residual is below this", [](PipelineConfig& c) { return &c.mapping.error_threshold_m; });
    real("mapping.min_error_change", "", 0, 1, "ICP stops when the mean residual changes by less than this fraction", [](PipelineConfig& c) { return &c.mapping.min_error_change; });
    real("mapping.max_correspondence_m", "m", 0.01, 100, "point-to-plane pairs farther apart are rejected", [](PipelineConfig& c) { return &c.mapping.max_correspondence_m; });
    real("mapping.initial_prediction_sigma_m", "m", 0, 100, "how wrong the first prediction (standing still) may be", [](PipelineConfig& c) { return &c.mapping.initial_prediction_sigma_m; });
    real("mapping.reassociate_m", "m", 0, 100, "ICP searches the map again once the estimate moved this far", [](PipelineConfig& c) { return &c.mapping.reassociate_m; });
    real("mapping.reassociate_deg", "deg", 0, 180, "... or turned this much since the last search", [](PipelineConfig& c) { return &c.mapping.reassociate_deg; });
    count("mapping.coarse_stride", 1, 64, "until ICP first settles, only every n-th point is searched and used (1: all)", [](PipelineConfig& c) { return &c.mapping.coarse_stride; });
    real("mapping.continuity_sigma_m", "m", 1e-6, 100, "continuous deskew: how far the sweep's start may be from the last pose", [](PipelineConfig& c) { return &c.mapping.continuity_sigma_m; });
    real("mapping.continuity_sigma_deg", "deg", 1e-6, 180, "... and how far turned from it", [](PipelineConfig& c) { return &c.mapping.continuity_sigma_deg; });
    real("mapping.max_plane_rms_m", "m", 0, 10, "map neighbourhoods less planar than this give no plane", [](PipelineConfig& c) { return &c.mapping.max_plane_rms_m; });
    count("mapping.normal_neighbours", 4, 8, "map points per plane or line fit", [](PipelineConfig& c) { return &c.mapping.normal_neighbours; });
    real("mapping.degeneracy_eigenvalue", "", 0, kInf, "ICP normal-matrix eigenvalue below which a direction keeps the prediction", [](PipelineConfig& c) { return &c.mapping.degeneracy_eigenvalue; });
    flag("mapping.async_search", "search the next local map on its own thread", [](PipelineConfig& c) { return &c.mapping.async_search; });
    real("mapping.tile_m", "m", 1, 600, "edge of the map's tiles (a fixed world grid)", [](PipelineConfig& c) { return &c.mapping.tile_m; });
    real("mapping.ram_radius_m", "m", 1, 100000, "tiles farther than this leave RAM (at least 1.2 local radii)", [](PipelineConfig& c) { return &c.mapping.ram_radius_m; });
    count("tracking.min_pairs", 3, 100000, "ICP pairs below which a registration is not taken", [](PipelineConfig& c) { return &c.tracking.min_pairs; });
    real("tracking.min_paired_ratio", "", 0, 1, "a registration pairing less of its points than this ratio of the recent registrations' share is not taken", [](PipelineConfig& c) { return &c.tracking.min_paired_ratio; });
    real("tracking.min_stored_paired_share", "", 0, 1, "in a stored map, the first registration's share of points paired below which it is not taken", [](PipelineConfig& c) { return &c.tracking.min_stored_paired_share; });
    real("tracking.max_jump_m", "m", 0, 1000, "a registration farther than this from the prediction (plus 3 sigma) is not taken", [](PipelineConfig& c) { return &c.tracking.max_jump_m; });
    real("tracking.max_jump_deg", "deg", 0, 180, "... or turned this much more than predicted (plus 3 sigma)", [](PipelineConfig& c) { return &c.tracking.max_jump_deg; });
    real("tracking.accel_mps2", "m/s^2", 0, 100, "how fast the velocity may change unseen: the prediction's uncertainty grows by a t^2/2 over a gap", [](PipelineConfig& c) { return &c.tracking.accel_mps2; });
    real("tracking.yaw_accel_dps2", "deg/s^2", 0, 10000, "the same for the heading", [](PipelineConfig& c) { return &c.tracking.yaw_accel_dps2; });
    real("tracking.velocity_window_s", "s", 0, 60, "a gap of more than two sweeps is bridged with the mean velocity over this much of the last sweeps", [](PipelineConfig& c) { return &c.tracking.velocity_window_s; });
    real("tracking.turn_hold_s", "s", 0, 3600, "over a longer gap the heading turns on no further than over this", [](PipelineConfig& c) { return &c.tracking.turn_hold_s; });
    real("tracking.doubt_error_ratio", "", 1, 1000, "after a gap, a registration with a mean residual over this many times the recent ones' is checked by a search around the prediction (the lower residual is taken)", [](PipelineConfig& c) { return &c.tracking.doubt_error_ratio; });
    real("tracking.max_error_ratio", "", 1, 1000, "a registration whose mean residual is over this many times the recent ones' is not taken", [](PipelineConfig& c) { return &c.tracking.max_error_ratio; });
    real("tracking.min_error_gate_m", "m", 0, 100, "the residual gate is at least this", [](PipelineConfig& c) { return &c.tracking.min_error_gate_m; });
    real("tracking.max_search_radius_m", "m", 0, 1000, "the pose search covers 3 sigma of the prediction, at most this far", [](PipelineConfig& c) { return &c.tracking.max_search_radius_m; });
    real("tracking.max_search_yaw_deg", "deg", 0, 180, "... and headings this far either way at most", [](PipelineConfig& c) { return &c.tracking.max_search_yaw_deg; });
    real("tracking.restart_after_s", "s", 0, 3600, "lost this long, the search in vain and the vehicle beyond its reach: a new map restarts from the dead-reckoned pose", [](PipelineConfig& c) { return &c.tracking.restart_after_s; });
    real("tracking.search_interval_s", "s", 0, 3600, "while lost, a pose search at most this often (data time)", [](PipelineConfig& c) { return &c.tracking.search_interval_s; });
    count("tracking.max_search_candidates", 1, 1000000, "the pose search's grid is coarsened to stay within this many starts", [](PipelineConfig& c) { return &c.tracking.max_search_candidates; });
    flag("standstill.enabled", "a registration that shows no motion from where the sensor came to rest keeps that pose", [](PipelineConfig& c) { return &c.standstill.enabled; });
    real("standstill.max_d2", "", 0, 1000, "chi-square bound (6 degrees of freedom) on the registration's distance from the resting pose", [](PipelineConfig& c) { return &c.standstill.max_d2; });
    real("standstill.resolution_m", "m", 0, 10, "held only where the points would show a motion of this much in every direction", [](PipelineConfig& c) { return &c.standstill.resolution_m; });
    real("standstill.resolution_deg", "deg", 0, 180, "... and a turn of this much", [](PipelineConfig& c) { return &c.standstill.resolution_deg; });
    real("sensor.mount_x_m", "m", -10, 10, "the sensor in the vehicle frame: forward of its origin (T_vehicle_sensor)", [](PipelineConfig& c) { return &c.mount.x_m; });
    real("sensor.mount_y_m", "m", -10, 10, "... left of it", [](PipelineConfig& c) { return &c.mount.y_m; });
    real("sensor.mount_z_m", "m", -10, 10, "... above it (the vehicle frame's origin is on the ground)", [](PipelineConfig& c) { return &c.mount.z_m; });
    real("sensor.mount_roll_deg", "deg", -180, 180, "the sensor's roll on the vehicle (about x, first)", [](PipelineConfig& c) { return &c.mount.roll_deg; });
    real("sensor.mount_pitch_deg", "deg", -90, 90, "... pitch (about y, second)", [](PipelineConfig& c) { return &c.mount.pitch_deg; });
    real("sensor.mount_yaw_deg", "deg", -180, 180, "... yaw (about z, last)", [](PipelineConfig& c) { return &c.mount.yaw_deg; });
    flag("gps.fusion", "fuse the GPS fixes in the pose graph (false: the poses are the odometry's)", [](PipelineConfig& c) { return &c.gps.fusion; });
    real("gps.antenna_x_m", "m", -10, 10, "the GPS antenna in the vehicle frame: forward of its origin", [](PipelineConfig& c) { return &c.gps.antenna_x_m; });
    real("gps.antenna_y_m", "m", -10, 10, "... left of it", [](PipelineConfig& c) { return &c.gps.antenna_y_m; });
    real("gps.antenna_z_m", "m", -10, 10, "... above it", [](PipelineConfig& c) { return &c.gps.antenna_z_m; });
    real("gps.uere_m", "m", 0.001, 100, "user equivalent range error: a fix's horizontal sigma per axis is HDOP times this", [](PipelineConfig& c) { return &c.gps.uere_m; });
    real("gps.default_hdop", "", 0.1, 100, "HDOP of a fix whose sentence gives none (RMC alone)", [](PipelineConfig& c) { return &c.gps.default_hdop; });
    real("gps.vertical_ratio", "", 0.1, 100, "a fix's vertical sigma over its horizontal one", [](PipelineConfig& c) { return &c.gps.vertical_ratio; });
    real("gps.correlated_share", "", 0, 0.99, "share of a fix's error variance that is a slow bias (Gauss-Markov)", [](PipelineConfig& c) { return &c.gps.correlated_share; });
    real("gps.correlation_s", "s", 0.1, 86400, "correlation time of that bias", [](PipelineConfig& c) { return &c.gps.correlation_s; });
    real("gps.max_hdop", "", 0.1, 100, "fixes with a larger HDOP are not used", [](PipelineConfig& c) { return &c.gps.max_hdop; });
    count("gps.min_satellites", 0, 64, "fixes from fewer satellites are not used", [](PipelineConfig& c) { return &c.gps.min_satellites; });
    real("gps.gate_chi2", "", 0.1, 1e6, "chi-square gate (3 degrees of freedom) on a fix against the graph's estimate", [](PipelineConfig& c) { return &c.gps.gate_chi2; });
    count("gps.rejoin_fixes", 1, 1000, "this many gated fixes in a row that agree with one another are taken (the odometry drifted)", [](PipelineConfig& c) { return &c.gps.rejoin_fixes; });
    real("gps.frozen_motion_m", "m", 0, 1000, "a fix at the last fix's position while the odometry moved this far is a frozen receiver", [](PipelineConfig& c) { return &c.gps.frozen_motion_m; });
    real("gps.map_tilt_sigma_deg", "deg", 0.001, 90, "the map frame's tilt from level, one sigma (refined by the GPS heights)", [](PipelineConfig& c) { return &c.gps.map_tilt_sigma_deg; });
    real("gps.min_span_m", "m", 1, 100000, "the map is placed on the Earth once the fixes span this much", [](PipelineConfig& c) { return &c.gps.min_span_m; });
    real("gps.outage_s", "s", 0.1, 3600, "no fix used for this long: the pose's status says it rests on the odometry", [](PipelineConfig& c) { return &c.gps.outage_s; });
    real("backend.keyframe_m", "m", 0.01, 1000, "a keyframe after this much travel", [](PipelineConfig& c) { return &c.backend.keyframe_m; });
    real("backend.keyframe_deg", "deg", 0.01, 180, "... or this much turn", [](PipelineConfig& c) { return &c.backend.keyframe_deg; });
    real("backend.keyframe_s", "s", 0.01, 3600, "... or this much time", [](PipelineConfig& c) { return &c.backend.keyframe_s; });
    real("backend.drift_deg_per_100m", "deg", 0.0001, 180, "the odometry's heading drift, one sigma after 100 m travelled (a random walk)", [](PipelineConfig& c) { return &c.backend.drift_deg_per_100m; });
    real("backend.tilt_drift_deg_per_100m", "deg", 0.0001, 180, "... and its roll's and pitch's", [](PipelineConfig& c) { return &c.backend.tilt_drift_deg_per_100m; });
    real("backend.tilt_rate_deg_per_100m", "deg", 0, 180, "a systematic tilt of the odometry per distance travelled (a common elevation error of the lasers), estimated with the poses: its prior's standard deviation (0: not estimated)", [](PipelineConfig& c) { return &c.backend.tilt_rate_deg_per_100m; });
    real("backend.tilt_rate_gate_chi2", "", 0, 1000, "the tilt rate is kept only when the graph tells it from zero: rate' C^-1 rate of its marginal covariance at least this (2 degrees of freedom; 11.8: 3 sigma; 0: always kept)", [](PipelineConfig& c) { return &c.backend.tilt_rate_gate_chi2; });
    real("backend.step_sigma_pct", "%", 0.001, 100, "an edge's translation sigma as a share of its length (independent between edges)", [](PipelineConfig& c) { return &c.backend.step_sigma_pct; });
    real("backend.drift_floor_m", "m", 1e-6, 100, "an edge's translation sigma at least, even standing", [](PipelineConfig& c) { return &c.backend.drift_floor_m; });
    real("backend.drift_floor_deg", "deg", 1e-6, 180, "... and its rotation's", [](PipelineConfig& c) { return &c.backend.drift_floor_deg; });
    real("backend.young_map_m", "m", 0, 1000, "the map's first metres of travel, registered against a map seen from about one place ...", [](PipelineConfig& c) { return &c.backend.young_map_m; });
    real("backend.young_map_tilt_deg", "deg", 0, 90, "... carry this much more tilt between their edges, one sigma (0: none)", [](PipelineConfig& c) { return &c.backend.young_map_tilt_deg; });
    real("backend.icp_sigma_m", "m", 1e-6, 10, "sigma of an ICP residual: a sweep's covariance is its square times the inverse normal matrix", [](PipelineConfig& c) { return &c.backend.icp_sigma_m; });
    real("backend.max_icp_sigma_m", "m", 0.001, 1000, "a sweep's ICP covariance is capped at this (degenerate directions)", [](PipelineConfig& c) { return &c.backend.max_icp_sigma_m; });
    real("backend.window_s", "s", 1, 1e6, "the graph is solved over this much data time of keyframes after each fix", [](PipelineConfig& c) { return &c.backend.window_s; });
    count("backend.max_iterations", 1, 1000, "Ceres iterations per solve", [](PipelineConfig& c) { return &c.backend.max_iterations; });
    flag("backend.loop_closure", "close loops: a keyframe that finds a place driven before, verified by ICP, joins the two in the pose graph", [](PipelineConfig& c) { return &c.backend.loop_closure; });
    real("backend.loop_every_m", "m", 0.1, 1000, "a keyframe every this much travel keeps its points and place descriptor and is tried for a closure", [](PipelineConfig& c) { return &c.backend.loop_every_m; });
    real("backend.loop_min_age_s", "s", 0, 1e6, "a keyframe more recent than this is no closure candidate ...", [](PipelineConfig& c) { return &c.backend.loop_min_age_s; });
    real("backend.loop_min_travel_m", "m", 0, 1e6, "... nor one fewer metres of travel back than this", [](PipelineConfig& c) { return &c.backend.loop_min_travel_m; });
    real("backend.loop_radius_m", "m", 0, 1000, "the nearest keyframe within this plus 3 sigma of the graph's uncertainty between the two is a candidate", [](PipelineConfig& c) { return &c.backend.loop_radius_m; });
    real("backend.loop_descriptor_distance", "", 0, 1, "Scan Context distance under which the best match is a candidate (0: same, 1: nothing alike)", [](PipelineConfig& c) { return &c.backend.loop_descriptor_distance; });
    real("backend.loop_max_search_m", "m", 0, 100, "a candidate's registration searches positions at most this far from its guess", [](PipelineConfig& c) { return &c.backend.loop_max_search_m; });
    real("backend.loop_submap_m", "m", 0, 1000, "a candidate's map: the loop keyframes within this much travel of it", [](PipelineConfig& c) { return &c.backend.loop_submap_m; });
    real("backend.loop_min_overlap", "", 0, 1, "a closure pairs at least this share of the keyframe's points with the candidate's map ...", [](PipelineConfig& c) { return &c.backend.loop_min_overlap; });
    real("backend.loop_max_residual_m", "m", 0, 10, "... with a mean residual of at most this", [](PipelineConfig& c) { return &c.backend.loop_max_residual_m; });
    real("backend.loop_memory_mb", "MB", 1, 1e6, "the RAM the kept keyframes' points and descriptors may take (about 4.5 MB per km); beyond it the oldest are let go and no loop closes against them", [](PipelineConfig& c) { return &c.backend.loop_memory_mb; });
    real("backend.loop_sigma_m", "m", 0, 10, "added to a closure's ICP sigma (its rotation's: this over 20 m)", [](PipelineConfig& c) { return &c.backend.loop_sigma_m; });
    return t;
  }();
  return entries;
}

const Entry& find(const std::string& key) {
  for (const auto& e : table()) {
    if (e.info.key == key) return e;
  }
  throw std::invalid_argument("unknown pipeline parameter '" + key + "'");
}

std::string format(double v) {
  std::ostringstream o;
  o.precision(10);
  o << v;
  return o.str();
}

}  // namespace

const std::vector<ParameterInfo>& parameters() {
  static const std::vector<ParameterInfo> infos = [] {
    std::vector<ParameterInfo> out;
    for (const auto& e : table()) out.push_back(e.info);
    return out;
  }();
  return infos;
}

void set_parameter(PipelineConfig& config, const std::string& key, const std::string& value) {
  const Entry& e = find(key);
  auto bad = [&](const std::string& why) { return std::invalid_argument(key + "=" + value + ": " + why); };
  const Field f = e.field(config);
  if (auto* d = std::get_if<Deskew*>(&f)) {
    if (value == "none") **d = Deskew::none;
    else if (value == "batch") **d = Deskew::batch;
    else if (value == "continuous") **d = Deskew::continuous;
    else throw bad("must be none, batch or continuous");
    return;
  }
  if (auto* b = std::get_if<bool*>(&f)) {
    if (value == "true" || value == "1" || value == "on") **b = true;
    else if (value == "false" || value == "0" || value == "off") **b = false;
    else throw bad("must be true or false");
    return;
  }
  double v = 0;
  const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), v);
  if (ec != std::errc() || end != value.data() + value.size() || !std::isfinite(v)) throw bad("not a number");
  if (v < e.info.min || v > e.info.max) throw bad("out of range [" + format(e.info.min) + ", " + format(e.info.max) + "]");
  if (auto* n = std::get_if<std::size_t*>(&f)) {
    if (v != std::floor(v)) throw bad("must be a whole number");
    **n = static_cast<std::size_t>(v);
    return;
  }
  *std::get<double*>(f) = v;
}

std::string get_parameter(const PipelineConfig& config, const std::string& key) {
  const Entry& e = find(key);
  PipelineConfig copy = config;
  const Field f = e.field(copy);
  if (auto* d = std::get_if<Deskew*>(&f)) return to_string(**d);
  if (auto* b = std::get_if<bool*>(&f)) return **b ? "true" : "false";
  if (auto* n = std::get_if<std::size_t*>(&f)) return std::to_string(**n);
  return format(*std::get<double*>(f));
}

}  // namespace pceslam::pipeline
