#pragma once
/// Every parameter of the SLAM pipeline in one place, with its default and unit.
#include <cstddef>
#include <string>
#include <vector>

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
  /// Off by default: measured today, its prediction is worse than constant velocity (demo drive:
  /// 0.14 against 0.03 degrees median error per sweep) and it jumps on a static indoor capture.
  bool enabled = false;
  std::size_t batches = 4;               ///< ring batches, solved in parallel
  std::size_t max_iterations = 12;       ///< Levenberg-Marquardt iterations per batch
  double max_correspondence_m = 1.5;     ///< nearest-neighbour distance limit
  double lambda0 = 1e-3;                 ///< initial LM damping (relative to the diagonal)
  double degeneracy_eigenvalue = 10.0;   ///< directions of the normal matrix below this keep the initial guess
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
  std::size_t deskew_passes = 2;         ///< continuous deskew: times the points are deskewed (prediction, then each settled estimate)
  /// Until ICP first settles, only every n-th point is searched and used (1: all). 4 since
  /// 2026-12-14: map searches per sweep on the demo drive -37 % at the median, -30 % at p99,
  /// the same accuracy (demo 0.0326 -> 0.0329 m, urban-loop 0.125 -> 0.113 m, KITTI within 1 mm).
  std::size_t coarse_stride = 4;
  double max_plane_rms_m = 0.1;          ///< map neighbourhoods less planar than this give no normal
  bool cached_fits = false;              ///< fit each map point's neighbourhood once per local map (1-NN pairs), not each query's
  std::size_t normal_neighbours = 5;     ///< map points per plane or line fit (at most 8)
  double degeneracy_eigenvalue = 50.0;   ///< directions of the ICP normal matrix below this keep the prediction
  bool async_search = true;              ///< search the next local map on its own thread
  double tile_m = 50.0;                  ///< edge of the map's tiles (a fixed world grid)
  double ram_radius_m = 150.0;           ///< tiles farther than this leave RAM (at least 1.2 local radii)
  bool update_map = true;                ///< add each sweep's points to the map (false: localise in it)
};

struct PipelineConfig {
  FeatureConfig features;
  SweepToSweepConfig sweep_to_sweep;
  MappingConfig mapping;
  Deskew deskew = Deskew::continuous;
};

[[nodiscard]] std::string to_string(Deskew d);

/// One parameter of PipelineConfig by name ("mapping.voxel_m"), for command lines and YAML.
struct ParameterInfo {
  std::string key;
  std::string type;         ///< "real", "count", "flag" or "deskew"
  std::string unit;         ///< "m", "deg", "" ...
  std::string description;
  double min = 0, max = 0;  ///< the accepted range (real and count)
};
[[nodiscard]] const std::vector<ParameterInfo>& parameters();
/// Sets `key` from its text form; std::invalid_argument naming the key and the reason when the
/// key is unknown, the value does not parse or is out of range.
void set_parameter(PipelineConfig& config, const std::string& key, const std::string& value);
/// The value of `key` as text.
[[nodiscard]] std::string get_parameter(const PipelineConfig& config, const std::string& key);

}  // namespace pceslam::pipeline
