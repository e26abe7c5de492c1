#pragma once
/// Every parameter of the SLAM pipeline in one place, with its default and unit.
#include <cstddef>
#include <string>
#include <vector>

#include "pceslam/settings/table.hpp"

namespace pceslam::pipeline {

/// How mapping features are corrected for the motion during the sweep.
enum class Deskew {
  none,        ///< points used as measured (input already motion-compensated, e.g. KITTI)
  batch,       ///< with each ring batch's sweep-to-sweep estimate at the point's time (PCE-SLAM)
  continuous,  ///< with the motion between the previous and the current refined pose, re-applied in every ICP iteration
};

struct FeatureConfig {
  std::size_t neighbours = 5;            ///< points either side for the smoothness (LOAM)
  std::size_t sub_regions = 4;           ///< per ring
  std::size_t edges_per_region = 8;      ///< sweep-to-sweep: sharpest edges per sub-region
  std::size_t planes_per_region = 16;    ///< sweep-to-sweep: flattest planes per sub-region
  std::size_t map_factor = 5;            ///< sweep-to-map takes this many times more
  /// Smoothness c = |sum of (X_j - X_i)| / (2 k |X_i|) (LOAM eq. 1, range-normalised, so the
  /// thresholds hold at any range): a right-angle corner seen at 0.2 degree spacing gives about
  /// 0.004, a flat wall with 2 cm noise at 10 m below 0.001.
  double edge_threshold = 0.002;         ///< smoothness above which a point is an edge
  double plane_threshold = 0.001;        ///< smoothness below which a point is planar
  double min_range_m = 1.0;              ///< closer points are ignored (the car itself)
  double max_range_m = 100.0;             ///< farther points are ignored
  double occlusion_ratio = 0.1;          ///< depth jump (relative) that marks an occluded edge
  double parallel_ratio = 0.02;          ///< gap to a neighbour (relative to range) that marks a grazing beam
};

struct SweepToSweepConfig {
  /// Off by default (issue 16, BENCHMARK.md "Sweep-to-sweep with the constant-velocity prior"):
  /// its prediction beats constant velocity's in translation (demo drive 1.17 against 1.57 cm
  /// median, 6.3 against 12.0 cm p99) and in yaw-rate steps (0.48 against 2.27 deg p99), but is
  /// worse in rotation at the median (0.033 against 0.027 deg) and after a 1 s gap (2.4 against
  /// 0.8 deg); ICP, which estimates the sweep's start and end with its own constant-velocity
  /// prior, ends where it ends from either (ATE demo 0.0221 / 0.0219 m, urban-loop 0.0796 /
  /// 0.0774 m, the same ICP iterations), and the batches cost 4-5 ms a sweep (7.6 -> 12.4 ms).
  bool enabled = false;
  std::size_t batches = 4;               ///< ring batches, solved in parallel
  std::size_t max_iterations = 12;       ///< Levenberg-Marquardt iterations per batch
  double max_correspondence_m = 1.5;     ///< nearest-neighbour distance limit
  double lambda0 = 1e-3;                 ///< initial LM damping (relative to the diagonal)
  std::size_t min_correspondences = 12;  ///< a batch with fewer pairs says nothing (6 unknowns, noisy pairs; the prior stands)
  /// Standard deviation of a point-to-plane or point-to-line distance between two sweeps (m):
  /// it turns the pairs' normal matrix into information, to be weighed against the prior's.
  /// Two VLP-16 ranges of about 2 cm noise each and a plane fitted to 5 sparse points: the
  /// robust RMS of the pairs is 2.7-4.5 cm on the static VeloView capture.
  double residual_sigma_m = 0.03;
  /// Cauchy kernel width (m). 0.2 m before issue 16: prediction error on the demo drive 2.3 cm /
  /// 0.14 deg median; 0.05 m: 1.7 cm / 0.10 deg; 1 m: 12 cm / 0.33 deg.
  double kernel_m = 0.05;
  /// The constant-velocity prior: how far one sweep's motion differs from the last one's (one
  /// standard deviation over a sweep as long as the last; after a gap it grows with the square of
  /// the elapsed time, as a bounded acceleration makes it). A car's 2 m/s^2 changes a 0.1 s
  /// sweep's translation by 2 cm; the demo drive's constant-velocity error is 1.6 cm and 0.027
  /// degrees at the median.
  double prior_sigma_m = 0.02;
  double prior_sigma_deg = 0.03;         ///< the same for roll and pitch (deg)
  /// ... and for yaw (deg): wider, so that a batch's LM reaches a yaw-rate step (the simulator's
  /// arcs meet their straights with one: 3 degrees in one sweep, 100 sigma of a 0.03 degree
  /// prior, whose Cauchy-weighted pairs then cannot pull the LM off it). Demo drive, p99 of the
  /// prediction's rotation error: 0.03 deg 2.25 deg (constant velocity 2.27); 0.09: 1.81;
  /// 0.3: 0.48 (the median 0.028 -> 0.033 deg); 0.9: 0.62.
  double prior_sigma_yaw_deg = 0.3;
  /// A batch's error its normal matrix does not show (one standard deviation per sweep), added
  /// to its covariance in the fusion. Measured on the demo drive: the batches' roll and pitch are
  /// biased with speed (the top batch's pitch by -0.2 to -0.34 degrees at 0.4-1 m per sweep)
  /// where their normal matrices claim 0.03 degrees; their yaw is unbiased (mean within 0.02
  /// degrees); the lowest batch's forward translation is 4.5 cm short on average. The fusion
  /// therefore takes roll and pitch from the prior, yaw (turns) and translation (speed changes)
  /// mostly from the batches.
  double batch_sigma_deg = 0.3;          ///< roll and pitch (deg)
  double batch_sigma_yaw_deg = 0.02;     ///< yaw, about the sensor's z (deg)
  double batch_sigma_m = 0.04;           ///< translation (m)
};

struct MappingConfig {
  /// Map points within this of the vehicle form the local map. 80 m since 2026-12-14 (PCE-SLAM
  /// uses 100 m): a base tree a third smaller to build every 10 sweeps, end-to-end p99 26.0 ->
  /// 24.2 ms, the same accuracy (urban-loop 0.113 -> 0.117 m, demo 0.0329 -> 0.0323 m, KITTI equal).
  double local_radius_m = 80.0;
  double voxel_m = 0.5;                  ///< map voxel filter: at most one point per voxel
  double source_voxel_m = 0.5;           ///< the sweep's points registered: at most one per voxel (0 = all)
  std::size_t downsample_every = 10;     ///< sweeps between crops of the map to the local radius
  std::size_t max_iterations = 25;       ///< ICP iterations
  double error_threshold_m = 0.001;      ///< stop when the mean absolute residual is below this
  double min_error_change = 0.001;       ///< stop when the mean residual changes by less than this fraction
  double max_correspondence_m = 1.0;     ///< point-to-plane pairs farther apart are rejected (wider while the prediction is uncertain)
  double initial_prediction_sigma_m = 1.0;  ///< how wrong the first prediction (standing still) may be
  /// ICP searches the map again once the estimate moved this far ... (0.05 m / 0.25 deg before
  /// 2026-12-14: the same accuracy, and the slowest sweeps searched 7-10 times; BENCHMARK.md)
  double reassociate_m = 0.15;
  double reassociate_deg = 0.75;         ///< ... or turned this much since the last search
  /// Continuous deskew: how far the sweep's start may be from the last pose (that pose's error);
  /// the sweep's motion is estimated with its pose, held by this and the constant velocity.
  /// 5 mm: at 2 mm the start took the last pose's error and the end the opposite one where
  /// little but the ground holds the height (open squares, a car park): the height alternated
  /// from sweep to sweep and grew (+-0.4 m on urban-loop `real`; the car park 17 m ATE, the
  /// highway 1,109 m). At 1 cm the tunnel's axis slid (0.41 -> 1.10 m), and the height alone
  /// loosened left the car park failing: BENCHMARK "The sweep's start held within 5 mm".
  double continuity_sigma_m = 0.005;
  double continuity_sigma_deg = 0.01;
  /// Until ICP first settles, only every n-th point is searched and used (1: all). 4 since
  /// 2026-12-14: map searches per sweep on the demo drive -37 % at the median, -30 % at p99,
  /// the same accuracy (demo 0.0326 -> 0.0329 m, urban-loop 0.125 -> 0.113 m, KITTI within 1 mm).
  std::size_t coarse_stride = 4;
  double max_plane_rms_m = 0.1;          ///< map neighbourhoods less planar than this give no normal
  std::size_t normal_neighbours = 5;     ///< map points per plane or line fit (at most 8)
  double degeneracy_eigenvalue = 50.0;   ///< directions of the ICP normal matrix below this keep the prediction
  bool async_search = true;              ///< search the next local map on its own thread
  double tile_m = 50.0;                  ///< edge of the map's tiles (a fixed world grid)
  double ram_radius_m = 150.0;           ///< tiles farther than this leave RAM (at least 1.2 local radii)
  bool update_map = true;                ///< add each sweep's points to the map (false: localise in it)
};

/// Keeping the track through lost data, silent sensors and failed registrations
/// (Odometry::predict and Odometry::register_sweep).
struct TrackingConfig {
  std::size_t min_pairs = 30;            ///< ICP pairs below which a registration is not taken
  /// Of the registered points, the share paired with the map at the result, against the recent
  /// registrations' share: below this ratio a registration is not taken. A registration into the
  /// wrong place pairs few; a new map pairs few too (0.41-0.58 in the first five sweeps of the
  /// simulated drives, 0.75-0.95 later), so the share is compared with the recent ones, not with
  /// a fixed floor (0.4 lost a new map's track when its first sweep was cut short).
  double min_paired_ratio = 0.5;
  /// In a stored map (continued or localised in), the first registration's share of points
  /// paired below which it is not taken: the map holds the place, a wrong start pairs few.
  double min_stored_paired_share = 0.4;
  double max_jump_m = 2.0;               ///< a result farther than this from the prediction (plus 3 sigma of it) is not taken
  double max_jump_deg = 10.0;            ///< ... or turned this much more than the prediction (plus 3 sigma)
  /// How fast the velocity may change while no data arrives (a car braking hard, 3-5 m/s^2): the
  /// prediction's uncertainty grows by a t^2 / 2 over a gap of t seconds.
  double accel_mps2 = 3.0;
  double yaw_accel_dps2 = 20.0;          ///< the same for the heading (deg/s^2): a car entering a turn
  /// A gap of more than two sweeps is bridged with the mean velocity over this much of the last
  /// registered sweeps (one sweep's error would grow with the gap).
  double velocity_window_s = 1.0;
  double turn_hold_s = 1.5;              ///< over a longer gap the heading turns on no further than over this
  /// A registration whose mean residual is over this many times the recent ones' (and over
  /// min_error_gate_m) is not taken: 3.0 on the demo drive and 5.8 on urban-loop are the
  /// largest ratios of good sweeps (moving traffic); a registration into the wrong place after
  /// a 1 s gap left 65 times.
  double max_error_ratio = 10.0;
  /// After a gap, a registration taken with a mean residual over this many times the recent
  /// ones' (and over min_error_gate_m) is checked by a search around the prediction: the lower
  /// residual of the two is taken.
  double doubt_error_ratio = 3.0;
  double min_error_gate_m = 0.1;
  double max_search_radius_m = 12.0;     ///< the search covers 3 sigma of the prediction, at most this far
  double max_search_yaw_deg = 90.0;      ///< ... and headings this far either way at most (a junction turned within a 2-3 s gap)
  /// Lost at least this long (data time), the search in vain and the prediction's 3 sigma beyond
  /// max_search_radius_m: a new map restarts from the dead-reckoned pose (Track::restarted).
  double restart_after_s = 3.0;
  double search_interval_s = 1.0;        ///< while lost, a search at most this often (of data time); the sweeps between are dead-reckoned
  /// The search's grid is coarsened to stay within this many starts (about 10 ms each on the
  /// demo drive's sweeps, 2 cores).
  std::size_t max_search_candidates = 150;
};

/// Standstill (standstill.hpp): a registration that shows no motion from the pose where the
/// sensor came to rest keeps that pose.
struct StandstillConfig {
  bool enabled = true;
  /// The chi-square bound of 6 degrees of freedom on standstill_d2(): 16.8 is 99 % of a still
  /// sensor's registrations (a creep of 1 cm per sweep shows within two to three sweeps at the
  /// static capture's 4 mm).
  double max_d2 = 16.8;
  /// Only where the points would show a motion of this much in their worst-measured direction
  /// (at max_d2): the most a slow creep can be held before it shows.
  double resolution_m = 0.03;
  double resolution_deg = 0.5;
};


/// Where the sensor sits on the vehicle: T_vehicle_sensor (vehicle frame x forward, y left, z
/// up, origin on the ground between the wheels; roll about x first, then pitch, then yaw).
struct MountConfig {
  double x_m = 0.0, y_m = 0.0, z_m = 0.0;
  double roll_deg = 0.0, pitch_deg = 0.0, yaw_deg = 0.0;
};

/// GPS fixes in the pose graph (backend.hpp): the receiver's error model and the gates.
struct GpsFusionConfig {
  bool fusion = true;                    ///< fuse the fixes (false: the poses are the odometry's)
  /// The antenna's phase centre in the vehicle frame (m): NMEA positions are its, not the sensor's.
  double antenna_x_m = 0.0, antenna_y_m = 0.0, antenna_z_m = 0.0;
  /// User equivalent range error (m): a fix's horizontal sigma per axis is HDOP times this.
  /// About 1 m for a modern single-frequency receiver with SBAS (GPS SPS Performance Standard
  /// 2020: 95 % URE of 0.6-1.2 m over the constellation, plus the receiver and the atmosphere).
  double uere_m = 1.0;
  double default_hdop = 2.0;             ///< for a fix whose sentence has no HDOP (RMC alone)
  double vertical_ratio = 2.0;           ///< vertical sigma over horizontal (VDOP is typically 1.5-2 HDOP)
  /// Share of a fix's error variance that is slow (satellite orbits, the atmosphere, multipath
  /// that changes with the geometry), modelled as a first-order Gauss-Markov bias with this
  /// correlation time: consecutive fixes share it, so a minute of fixes does not average it away.
  double correlated_share = 0.8;
  double correlation_s = 60.0;
  double max_hdop = 10.0;                ///< worse fixes are not used (low_quality)
  std::size_t min_satellites = 4;        ///< ... nor fixes from fewer satellites
  /// Chi-square gate (3 degrees of freedom) on a fix's innovation against the graph's estimate:
  /// 16.27 is 99.9 % of fixes that agree with it.
  double gate_chi2 = 16.27;
  /// This many fixes in a row rejected by the gate, but agreeing with one another (their
  /// residuals within the gate of their mean): the odometry drifted beyond the gate (a long
  /// outage), and they are taken.
  std::size_t rejoin_fixes = 5;
  /// A fix at the previous fix's position (within 1 cm) while the odometry moved this far is
  /// a frozen receiver, not used.
  double frozen_motion_m = 1.0;
  /// The map frame's tilt from level (m), one sigma: the map's z axis is the first sweep's
  /// sensor z, tilted by the mount and the road; the GPS heights refine it.
  double map_tilt_sigma_deg = 3.0;
  double min_span_m = 50.0;              ///< the map is placed on the Earth once the fixes span this (and 20 of them)
  double outage_s = 5.0;                 ///< no fix used for this long: the pose rests on the odometry (Basis::outage)
};

/// The pose graph behind the odometry (backend.hpp): keyframes, the odometry's drift, the window.
struct BackendConfig {
  double keyframe_m = 2.0;               ///< a keyframe after this much travel ...
  double keyframe_deg = 10.0;            ///< ... or this much turn ...
  double keyframe_s = 1.0;               ///< ... or this much time (moving or not)
  /// The odometry's error between keyframes. Its drift is mostly its rotation's: a heading
  /// (and a tilt) error that grows as a random walk, one sigma after 100 m travelled, bends the
  /// path smoothly as odometry drift does. The LOAM family and KISS-ICP drift 0.2-0.5 deg per
  /// 100 m on KITTI; this project's odometry 0.03-0.25 deg per 100 m on the simulator's
  /// `--profile real` drives (BENCHMARK.md), more in tilt than in heading.
  double drift_deg_per_100m = 0.1;       ///< heading (about the sensor's z)
  double tilt_drift_deg_per_100m = 0.1;  ///< roll and pitch
  /// A systematic tilt per distance travelled, estimated with the poses (PoseGraph::
  /// set_tilt_rate_prior): its prior's standard deviation (0: not estimated). A common elevation
  /// error of the lasers makes one (BENCHMARK.md, "The odometry's systematic tilt").
  double tilt_rate_deg_per_100m = 1.0;
  /// The rate is kept only when rate' C^-1 rate of its marginal covariance reaches this
  /// (chi-square, 2 degrees of freedom; 11.8: 3 sigma); 0: always kept. Ungated, over a small
  /// extent the fixes' slow vertical error decides the rate and bends the trajectory.
  double tilt_rate_gate_chi2 = 11.8;
  /// The translation of each edge, one sigma as a share of its length, independent between
  /// edges (a scale error, which does not accumulate as the heading's does).
  double step_sigma_pct = 0.1;
  double drift_floor_m = 0.01;           ///< per keyframe, even when standing
  double drift_floor_deg = 0.02;
  /// The map's first metres: registered against a map seen from about one place (the rings'
  /// sparse circles on the ground), the odometry takes a tilt there that it then keeps (0.7-0.8
  /// degrees at every start of the simulator's drives, BENCHMARK.md "What no closure can see").
  /// The edges of the first young_map_m of travel carry young_map_tilt_deg more tilt between
  /// them, one sigma, so that a closure or the fixes put that tilt where it was taken.
  double young_map_m = 10.0;
  double young_map_tilt_deg = 1.0;
  /// The heading's and the tilt's random walk after `d` metres of travel, one sigma (rad): the
  /// back end's edges and the loop closures' heading search.
  double heading_sigma_rad(double d) const;
  double tilt_sigma_rad(double d) const;
  /// What that drift makes of a position after `d` metres, one sigma (m): the heading's walk
  /// (the offset across the travel grows as d^1.5), the same with the steps' own error, and the
  /// tilt's, up. One formula for the back end's GPS gate and published sigma and for the loop
  /// closures' search.
  double heading_drift_m(double d) const;
  double across_drift_m(double d) const;
  double up_drift_m(double d) const;
  /// The ICP's own covariance of a sweep's pose (sigma^2 times the inverse normal matrix) is added
  /// for each sweep of an edge; a direction it does not constrain (a tunnel) is left to the GPS.
  double icp_sigma_m = 0.03;
  double max_icp_sigma_m = 10.0;         ///< a sweep's ICP covariance is capped at this (degenerate directions)
  /// The sliding window: the graph is solved over the keyframes of this much data time after
  /// each fix (older ones held), and over all of them at the end.
  double window_s = 300.0;
  std::size_t max_iterations = 20;       ///< Ceres iterations per solve

  /// Loop closure (loop_closure.hpp): a keyframe every loop_every_m of travel keeps its points
  /// and a place descriptor, and is tried against the older ones.
  bool loop_closure = true;
  double loop_every_m = 5.0;
  double loop_min_age_s = 30.0;          ///< a keyframe more recent than this is no candidate ...
  double loop_min_travel_m = 50.0;       ///< ... nor one fewer metres of travel back than this
  /// A keyframe within this plus 3 sigma of the graph's uncertainty between the two is a
  /// candidate (the nearest such); the descriptor proposes the best match anywhere.
  double loop_radius_m = 5.0;
  double loop_descriptor_distance = 0.25;  ///< Scan Context distance under which a match is a candidate
  double loop_max_search_m = 8.0;        ///< the registration searches positions at most this far from its guess
  double loop_submap_m = 25.0;           ///< the candidate's map: the keyframes within this much travel of it
  double loop_min_overlap = 0.5;         ///< of the keyframe's points, the share paired with that map at least ...
  double loop_max_residual_m = 0.15;     ///< ... and their mean residual at most this
  double loop_sigma_m = 0.05;            ///< added to a closure's ICP sigma (rotation: this over 20 m)
  /// The kept keyframes' points and descriptors may take this much RAM (6 bytes a point, 5 KB a
  /// descriptor: about 4.5 MB per km of travel); beyond it the oldest keyframes let both go, and
  /// no loop closes against them.
  double loop_memory_mb = 128.0;
};

struct PipelineConfig {
  FeatureConfig features;
  SweepToSweepConfig sweep_to_sweep;
  MappingConfig mapping;
  TrackingConfig tracking;
  StandstillConfig standstill;
  MountConfig mount;
  GpsFusionConfig gps;
  BackendConfig backend;
  Deskew deskew = Deskew::continuous;
};

[[nodiscard]] std::string to_string(Deskew d);

/// Every parameter of PipelineConfig by name ("mapping.voxel_m"), with its unit, range, default
/// and description: what command lines (--set) and the daemon's YAML (under pipeline.) take.
[[nodiscard]] const settings::Table<PipelineConfig>& parameter_table();

}  // namespace pceslam::pipeline
