#include "pceslam/pipeline/config.hpp"

#include <cmath>
#include <limits>
#include <numbers>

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
constexpr double kInf = std::numeric_limits<double>::infinity();
}  // namespace

const settings::Table<PipelineConfig>& parameter_table() {
  static const settings::Table<PipelineConfig> table = [] {
    settings::Table<PipelineConfig> t;
    t.choice("deskew", std::vector<std::pair<std::string, Deskew>>{{"none", Deskew::none}, {"batch", Deskew::batch}, {"continuous", Deskew::continuous}},
             "none, batch or continuous: motion correction of the mapping features", [](auto& c) -> auto& { return c.deskew; });
    t.integer("features.neighbours", "", std::size_t{1}, std::size_t{20}, "points either side for the smoothness (LOAM)", [](auto& c) -> auto& { return c.features.neighbours; });
    t.integer("features.sub_regions", "", std::size_t{1}, std::size_t{64}, "sub-regions per ring", [](auto& c) -> auto& { return c.features.sub_regions; });
    t.integer("features.edges_per_region", "", std::size_t{0}, std::size_t{1000}, "sweep-to-sweep: sharpest edges per sub-region", [](auto& c) -> auto& { return c.features.edges_per_region; });
    t.integer("features.planes_per_region", "", std::size_t{0}, std::size_t{1000}, "sweep-to-sweep: flattest planes per sub-region", [](auto& c) -> auto& { return c.features.planes_per_region; });
    t.integer("features.map_factor", "", std::size_t{1}, std::size_t{100}, "sweep-to-map takes this many times more features", [](auto& c) -> auto& { return c.features.map_factor; });
    t.real("features.edge_threshold", "", 0, 10, "smoothness above which a point is an edge", [](auto& c) -> auto& { return c.features.edge_threshold; });
    t.real("features.plane_threshold", "", 0, 10, "smoothness below which a point is planar", [](auto& c) -> auto& { return c.features.plane_threshold; });
    t.real("features.min_range_m", "m", 0, 1000, "closer points are ignored (the vehicle itself)", [](auto& c) -> auto& { return c.features.min_range_m; });
    t.real("features.max_range_m", "m", 0, 1000, "farther points are ignored", [](auto& c) -> auto& { return c.features.max_range_m; });
    t.real("features.occlusion_ratio", "", 0, 10, "relative depth jump that marks an occluded edge", [](auto& c) -> auto& { return c.features.occlusion_ratio; });
    t.real("features.parallel_ratio", "", 0, 10, "gap to a neighbour (relative to range) that marks a grazing beam", [](auto& c) -> auto& { return c.features.parallel_ratio; });
    t.boolean("sweep_to_sweep.enabled", "estimate the motion sweep to sweep (else constant velocity)", [](auto& c) -> auto& { return c.sweep_to_sweep.enabled; });
    t.integer("sweep_to_sweep.batches", "", std::size_t{1}, std::size_t{16}, "ring batches, solved in parallel", [](auto& c) -> auto& { return c.sweep_to_sweep.batches; });
    t.integer("sweep_to_sweep.max_iterations", "", std::size_t{1}, std::size_t{100}, "Levenberg-Marquardt iterations per batch", [](auto& c) -> auto& { return c.sweep_to_sweep.max_iterations; });
    t.real("sweep_to_sweep.max_correspondence_m", "m", 0.01, 100, "nearest-neighbour distance limit", [](auto& c) -> auto& { return c.sweep_to_sweep.max_correspondence_m; });
    t.real("sweep_to_sweep.lambda0", "", 0, 1e6, "initial LM damping (relative to the diagonal)", [](auto& c) -> auto& { return c.sweep_to_sweep.lambda0; });
    t.integer("sweep_to_sweep.min_correspondences", "", std::size_t{6}, std::size_t{100000}, "a batch with fewer pairs says nothing (the prior stands)", [](auto& c) -> auto& { return c.sweep_to_sweep.min_correspondences; });
    t.real("sweep_to_sweep.residual_sigma_m", "m", 0.001, 10, "standard deviation of a point-to-plane or point-to-line distance between two sweeps", [](auto& c) -> auto& { return c.sweep_to_sweep.residual_sigma_m; });
    t.real("sweep_to_sweep.kernel_m", "m", 0.001, 10, "Cauchy kernel width of the pairs", [](auto& c) -> auto& { return c.sweep_to_sweep.kernel_m; });
    t.real("sweep_to_sweep.prior_sigma_m", "m", 0.0001, 100, "constant-velocity prior: standard deviation of a sweep's translation from the last one's", [](auto& c) -> auto& { return c.sweep_to_sweep.prior_sigma_m; });
    t.real("sweep_to_sweep.prior_sigma_deg", "deg", 0.0001, 180, "constant-velocity prior: standard deviation of a sweep's roll and pitch from the last one's", [](auto& c) -> auto& { return c.sweep_to_sweep.prior_sigma_deg; });
    t.real("sweep_to_sweep.prior_sigma_yaw_deg", "deg", 0.0001, 180, "constant-velocity prior: standard deviation of a sweep's yaw from the last one's", [](auto& c) -> auto& { return c.sweep_to_sweep.prior_sigma_yaw_deg; });
    t.real("sweep_to_sweep.batch_sigma_deg", "deg", 0, 180, "a batch's roll and pitch error its normal matrix does not show (standard deviation)", [](auto& c) -> auto& { return c.sweep_to_sweep.batch_sigma_deg; });
    t.real("sweep_to_sweep.batch_sigma_yaw_deg", "deg", 0, 180, "a batch's yaw error its normal matrix does not show (standard deviation)", [](auto& c) -> auto& { return c.sweep_to_sweep.batch_sigma_yaw_deg; });
    t.real("sweep_to_sweep.batch_sigma_m", "m", 0, 100, "a batch's translation error its normal matrix does not show (standard deviation)", [](auto& c) -> auto& { return c.sweep_to_sweep.batch_sigma_m; });
    t.real("mapping.local_radius_m", "m", 1, 10000, "map points within this of the vehicle form the local map", [](auto& c) -> auto& { return c.mapping.local_radius_m; });
    t.real("mapping.voxel_m", "m", 0.01, 100, "map voxel filter: at most one point per voxel", [](auto& c) -> auto& { return c.mapping.voxel_m; });
    t.real("mapping.source_voxel_m", "m", 0, 100, "registered points: at most one per voxel (0 = all)", [](auto& c) -> auto& { return c.mapping.source_voxel_m; });
    t.integer("mapping.downsample_every", "", std::size_t{1}, std::size_t{100000}, "sweeps between crops of the map to the local radius", [](auto& c) -> auto& { return c.mapping.downsample_every; });
    t.integer("mapping.max_iterations", "", std::size_t{1}, std::size_t{1000}, "ICP iterations", [](auto& c) -> auto& { return c.mapping.max_iterations; });
    t.real("mapping.error_threshold_m", "m", 0, 10, "ICP stops when the mean absolute residual is below this", [](auto& c) -> auto& { return c.mapping.error_threshold_m; });
    t.real("mapping.min_error_change", "", 0, 1, "ICP stops when the mean residual changes by less than this fraction", [](auto& c) -> auto& { return c.mapping.min_error_change; });
    t.real("mapping.max_correspondence_m", "m", 0.01, 100, "point-to-plane pairs farther apart are rejected", [](auto& c) -> auto& { return c.mapping.max_correspondence_m; });
    t.real("mapping.initial_prediction_sigma_m", "m", 0, 100, "how wrong the first prediction (standing still) may be", [](auto& c) -> auto& { return c.mapping.initial_prediction_sigma_m; });
    t.real("mapping.reassociate_m", "m", 0, 100, "ICP searches the map again once the estimate moved this far", [](auto& c) -> auto& { return c.mapping.reassociate_m; });
    t.real("mapping.reassociate_deg", "deg", 0, 180, "... or turned this much since the last search", [](auto& c) -> auto& { return c.mapping.reassociate_deg; });
    t.integer("mapping.coarse_stride", "", std::size_t{1}, std::size_t{64}, "until ICP first settles, only every n-th point is searched and used (1: all)", [](auto& c) -> auto& { return c.mapping.coarse_stride; });
    t.real("mapping.continuity_sigma_m", "m", 1e-6, 100, "continuous deskew: how far the sweep's start may be from the last pose", [](auto& c) -> auto& { return c.mapping.continuity_sigma_m; });
    t.real("mapping.continuity_sigma_deg", "deg", 1e-6, 180, "... and how far turned from it", [](auto& c) -> auto& { return c.mapping.continuity_sigma_deg; });
    t.real("mapping.max_plane_rms_m", "m", 0, 10, "map neighbourhoods less planar than this give no plane", [](auto& c) -> auto& { return c.mapping.max_plane_rms_m; });
    t.integer("mapping.normal_neighbours", "", std::size_t{4}, std::size_t{8}, "map points per plane or line fit", [](auto& c) -> auto& { return c.mapping.normal_neighbours; });
    t.real("mapping.degeneracy_eigenvalue", "", 0, kInf, "ICP normal-matrix eigenvalue below which a direction keeps the prediction", [](auto& c) -> auto& { return c.mapping.degeneracy_eigenvalue; });
    t.boolean("mapping.async_search", "search the next local map on its own thread", [](auto& c) -> auto& { return c.mapping.async_search; });
    t.real("mapping.tile_m", "m", 1, 600, "edge of the map's tiles (a fixed world grid)", [](auto& c) -> auto& { return c.mapping.tile_m; });
    t.real("mapping.ram_radius_m", "m", 1, 100000, "tiles farther than this leave RAM (at least 1.2 local radii)", [](auto& c) -> auto& { return c.mapping.ram_radius_m; });
    t.integer("tracking.min_pairs", "", std::size_t{3}, std::size_t{100000}, "ICP pairs below which a registration is not taken", [](auto& c) -> auto& { return c.tracking.min_pairs; });
    t.real("tracking.min_paired_ratio", "", 0, 1, "a registration pairing less of its points than this ratio of the recent registrations' share is not taken", [](auto& c) -> auto& { return c.tracking.min_paired_ratio; });
    t.real("tracking.min_stored_paired_share", "", 0, 1, "in a stored map, the first registration's share of points paired below which it is not taken", [](auto& c) -> auto& { return c.tracking.min_stored_paired_share; });
    t.real("tracking.max_jump_m", "m", 0, 1000, "a registration farther than this from the prediction (plus 3 sigma) is not taken", [](auto& c) -> auto& { return c.tracking.max_jump_m; });
    t.real("tracking.max_jump_deg", "deg", 0, 180, "... or turned this much more than predicted (plus 3 sigma)", [](auto& c) -> auto& { return c.tracking.max_jump_deg; });
    t.real("tracking.accel_mps2", "m/s^2", 0, 100, "how fast the velocity may change unseen: the prediction's uncertainty grows by a t^2/2 over a gap", [](auto& c) -> auto& { return c.tracking.accel_mps2; });
    t.real("tracking.yaw_accel_dps2", "deg/s^2", 0, 10000, "the same for the heading", [](auto& c) -> auto& { return c.tracking.yaw_accel_dps2; });
    t.real("tracking.velocity_window_s", "s", 0, 60, "a gap of more than two sweeps is bridged with the mean velocity over this much of the last sweeps", [](auto& c) -> auto& { return c.tracking.velocity_window_s; });
    t.real("tracking.turn_hold_s", "s", 0, 3600, "over a longer gap the heading turns on no further than over this", [](auto& c) -> auto& { return c.tracking.turn_hold_s; });
    t.real("tracking.doubt_error_ratio", "", 1, 1000, "after a gap, a registration with a mean residual over this many times the recent ones' is checked by a search around the prediction (the lower residual is taken)", [](auto& c) -> auto& { return c.tracking.doubt_error_ratio; });
    t.real("tracking.max_error_ratio", "", 1, 1000, "a registration whose mean residual is over this many times the recent ones' is not taken", [](auto& c) -> auto& { return c.tracking.max_error_ratio; });
    t.real("tracking.min_error_gate_m", "m", 0, 100, "the residual gate is at least this", [](auto& c) -> auto& { return c.tracking.min_error_gate_m; });
    t.real("tracking.max_search_radius_m", "m", 0, 1000, "the pose search covers 3 sigma of the prediction, at most this far", [](auto& c) -> auto& { return c.tracking.max_search_radius_m; });
    t.real("tracking.max_search_yaw_deg", "deg", 0, 180, "... and headings this far either way at most", [](auto& c) -> auto& { return c.tracking.max_search_yaw_deg; });
    t.real("tracking.restart_after_s", "s", 0, 3600, "lost this long, the search in vain and the vehicle beyond its reach: a new map restarts from the dead-reckoned pose", [](auto& c) -> auto& { return c.tracking.restart_after_s; });
    t.real("tracking.search_interval_s", "s", 0, 3600, "while lost, a pose search at most this often (data time)", [](auto& c) -> auto& { return c.tracking.search_interval_s; });
    t.integer("tracking.max_search_candidates", "", std::size_t{1}, std::size_t{1000000}, "the pose search's grid is coarsened to stay within this many starts", [](auto& c) -> auto& { return c.tracking.max_search_candidates; });
    t.boolean("standstill.enabled", "a registration that shows no motion from where the sensor came to rest keeps that pose", [](auto& c) -> auto& { return c.standstill.enabled; });
    t.real("standstill.max_d2", "", 0, 1000, "chi-square bound (6 degrees of freedom) on the registration's distance from the resting pose", [](auto& c) -> auto& { return c.standstill.max_d2; });
    t.real("standstill.resolution_m", "m", 0, 10, "held only where the points would show a motion of this much in every direction", [](auto& c) -> auto& { return c.standstill.resolution_m; });
    t.real("standstill.resolution_deg", "deg", 0, 180, "... and a turn of this much", [](auto& c) -> auto& { return c.standstill.resolution_deg; });
    t.real("sensor.mount_x_m", "m", -10, 10, "the sensor in the vehicle frame: forward of its origin (T_vehicle_sensor)", [](auto& c) -> auto& { return c.mount.x_m; });
    t.real("sensor.mount_y_m", "m", -10, 10, "... left of it", [](auto& c) -> auto& { return c.mount.y_m; });
    t.real("sensor.mount_z_m", "m", -10, 10, "... above it (the vehicle frame's origin is on the ground)", [](auto& c) -> auto& { return c.mount.z_m; });
    t.real("sensor.mount_roll_deg", "deg", -180, 180, "the sensor's roll on the vehicle (about x, first)", [](auto& c) -> auto& { return c.mount.roll_deg; });
    t.real("sensor.mount_pitch_deg", "deg", -90, 90, "... pitch (about y, second)", [](auto& c) -> auto& { return c.mount.pitch_deg; });
    t.real("sensor.mount_yaw_deg", "deg", -180, 180, "... yaw (about z, last)", [](auto& c) -> auto& { return c.mount.yaw_deg; });
    t.boolean("gps.fusion", "fuse the GPS fixes in the pose graph (false: the poses are the odometry's)", [](auto& c) -> auto& { return c.gps.fusion; });
    t.real("gps.antenna_x_m", "m", -10, 10, "the GPS antenna in the vehicle frame: forward of its origin", [](auto& c) -> auto& { return c.gps.antenna_x_m; });
    t.real("gps.antenna_y_m", "m", -10, 10, "... left of it", [](auto& c) -> auto& { return c.gps.antenna_y_m; });
    t.real("gps.antenna_z_m", "m", -10, 10, "... above it", [](auto& c) -> auto& { return c.gps.antenna_z_m; });
    t.real("gps.uere_m", "m", 0.001, 100, "user equivalent range error: a fix's horizontal sigma per axis is HDOP times this", [](auto& c) -> auto& { return c.gps.uere_m; });
    t.real("gps.default_hdop", "", 0.1, 100, "HDOP of a fix whose sentence gives none (RMC alone)", [](auto& c) -> auto& { return c.gps.default_hdop; });
    t.real("gps.vertical_ratio", "", 0.1, 100, "a fix's vertical sigma over its horizontal one", [](auto& c) -> auto& { return c.gps.vertical_ratio; });
    t.real("gps.correlated_share", "", 0, 0.99, "share of a fix's error variance that is a slow bias (Gauss-Markov)", [](auto& c) -> auto& { return c.gps.correlated_share; });
    t.real("gps.correlation_s", "s", 0.1, 86400, "correlation time of that bias", [](auto& c) -> auto& { return c.gps.correlation_s; });
    t.real("gps.max_hdop", "", 0.1, 100, "fixes with a larger HDOP are not used", [](auto& c) -> auto& { return c.gps.max_hdop; });
    t.integer("gps.min_satellites", "", std::size_t{0}, std::size_t{64}, "fixes from fewer satellites are not used", [](auto& c) -> auto& { return c.gps.min_satellites; });
    t.real("gps.gate_chi2", "", 0.1, 1e6, "chi-square gate (3 degrees of freedom) on a fix against the graph's estimate", [](auto& c) -> auto& { return c.gps.gate_chi2; });
    t.integer("gps.rejoin_fixes", "", std::size_t{1}, std::size_t{1000}, "this many gated fixes in a row that agree with one another are taken (the odometry drifted)", [](auto& c) -> auto& { return c.gps.rejoin_fixes; });
    t.real("gps.frozen_motion_m", "m", 0, 1000, "a fix at the last fix's position while the odometry moved this far is a frozen receiver", [](auto& c) -> auto& { return c.gps.frozen_motion_m; });
    t.real("gps.map_tilt_sigma_deg", "deg", 0.001, 90, "the map frame's tilt from level, one sigma (refined by the GPS heights)", [](auto& c) -> auto& { return c.gps.map_tilt_sigma_deg; });
    t.real("gps.min_span_m", "m", 1, 100000, "the map is placed on the Earth once the fixes span this much", [](auto& c) -> auto& { return c.gps.min_span_m; });
    t.real("gps.outage_s", "s", 0.1, 3600, "no fix used for this long: the pose's status says it rests on the odometry", [](auto& c) -> auto& { return c.gps.outage_s; });
    t.real("backend.keyframe_m", "m", 0.01, 1000, "a keyframe after this much travel", [](auto& c) -> auto& { return c.backend.keyframe_m; });
    t.real("backend.keyframe_deg", "deg", 0.01, 180, "... or this much turn", [](auto& c) -> auto& { return c.backend.keyframe_deg; });
    t.real("backend.keyframe_s", "s", 0.01, 3600, "... or this much time", [](auto& c) -> auto& { return c.backend.keyframe_s; });
    t.real("backend.drift_deg_per_100m", "deg", 0.0001, 180, "the odometry's heading drift, one sigma after 100 m travelled (a random walk)", [](auto& c) -> auto& { return c.backend.drift_deg_per_100m; });
    t.real("backend.tilt_drift_deg_per_100m", "deg", 0.0001, 180, "... and its roll's and pitch's", [](auto& c) -> auto& { return c.backend.tilt_drift_deg_per_100m; });
    t.real("backend.tilt_rate_deg_per_100m", "deg", 0, 180, "a systematic tilt of the odometry per distance travelled (a common elevation error of the lasers), estimated with the poses: its prior's standard deviation (0: not estimated)", [](auto& c) -> auto& { return c.backend.tilt_rate_deg_per_100m; });
    t.real("backend.tilt_rate_gate_chi2", "", 0, 1000, "the tilt rate is kept only when the graph tells it from zero: rate' C^-1 rate of its marginal covariance at least this (2 degrees of freedom; 11.8: 3 sigma; 0: always kept)", [](auto& c) -> auto& { return c.backend.tilt_rate_gate_chi2; });
    t.real("backend.step_sigma_pct", "%", 0.001, 100, "an edge's translation sigma as a share of its length (independent between edges)", [](auto& c) -> auto& { return c.backend.step_sigma_pct; });
    t.real("backend.drift_floor_m", "m", 1e-6, 100, "an edge's translation sigma at least, even standing", [](auto& c) -> auto& { return c.backend.drift_floor_m; });
    t.real("backend.drift_floor_deg", "deg", 1e-6, 180, "... and its rotation's", [](auto& c) -> auto& { return c.backend.drift_floor_deg; });
    t.real("backend.young_map_m", "m", 0, 1000, "the map's first metres of travel, registered against a map seen from about one place ...", [](auto& c) -> auto& { return c.backend.young_map_m; });
    t.real("backend.young_map_tilt_deg", "deg", 0, 90, "... carry this much more tilt between their edges, one sigma (0: none)", [](auto& c) -> auto& { return c.backend.young_map_tilt_deg; });
    t.real("backend.icp_sigma_m", "m", 1e-6, 10, "sigma of an ICP residual: a sweep's covariance is its square times the inverse normal matrix", [](auto& c) -> auto& { return c.backend.icp_sigma_m; });
    t.real("backend.max_icp_sigma_m", "m", 0.001, 1000, "a sweep's ICP covariance is capped at this (degenerate directions)", [](auto& c) -> auto& { return c.backend.max_icp_sigma_m; });
    t.real("backend.window_s", "s", 1, 1e6, "the graph is solved over this much data time of keyframes after each fix", [](auto& c) -> auto& { return c.backend.window_s; });
    t.integer("backend.max_iterations", "", std::size_t{1}, std::size_t{1000}, "Ceres iterations per solve", [](auto& c) -> auto& { return c.backend.max_iterations; });
    t.boolean("backend.loop_closure", "close loops: a keyframe that finds a place driven before, verified by ICP, joins the two in the pose graph", [](auto& c) -> auto& { return c.backend.loop_closure; });
    t.real("backend.loop_every_m", "m", 0.1, 1000, "a keyframe every this much travel keeps its points and place descriptor and is tried for a closure", [](auto& c) -> auto& { return c.backend.loop_every_m; });
    t.real("backend.loop_min_age_s", "s", 0, 1e6, "a keyframe more recent than this is no closure candidate ...", [](auto& c) -> auto& { return c.backend.loop_min_age_s; });
    t.real("backend.loop_min_travel_m", "m", 0, 1e6, "... nor one fewer metres of travel back than this", [](auto& c) -> auto& { return c.backend.loop_min_travel_m; });
    t.real("backend.loop_radius_m", "m", 0, 1000, "the nearest keyframe within this plus 3 sigma of the graph's uncertainty between the two is a candidate", [](auto& c) -> auto& { return c.backend.loop_radius_m; });
    t.real("backend.loop_descriptor_distance", "", 0, 1, "Scan Context distance under which the best match is a candidate (0: same, 1: nothing alike)", [](auto& c) -> auto& { return c.backend.loop_descriptor_distance; });
    t.real("backend.loop_max_search_m", "m", 0, 100, "a candidate's registration searches positions at most this far from its guess", [](auto& c) -> auto& { return c.backend.loop_max_search_m; });
    t.real("backend.loop_submap_m", "m", 0, 1000, "a candidate's map: the loop keyframes within this much travel of it", [](auto& c) -> auto& { return c.backend.loop_submap_m; });
    t.real("backend.loop_min_overlap", "", 0, 1, "a closure pairs at least this share of the keyframe's points with the candidate's map ...", [](auto& c) -> auto& { return c.backend.loop_min_overlap; });
    t.real("backend.loop_max_residual_m", "m", 0, 10, "... with a mean residual of at most this", [](auto& c) -> auto& { return c.backend.loop_max_residual_m; });
    t.real("backend.loop_memory_mb", "MB", 1, 1e6, "the RAM the kept keyframes' points and descriptors may take (about 4.5 MB per km); beyond it the oldest are let go and no loop closes against them", [](auto& c) -> auto& { return c.backend.loop_memory_mb; });
    t.real("backend.loop_sigma_m", "m", 0, 10, "added to a closure's ICP sigma (its rotation's: this over 20 m)", [](auto& c) -> auto& { return c.backend.loop_sigma_m; });
    return t;
  }();
  return table;
}

}  // namespace pceslam::pipeline
