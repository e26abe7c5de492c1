#pragma once
/// Finding the vehicle in a stored map from a rough guess: ICP started from a grid of positions
/// and headings around it, the best few refined, the one that explains most points kept.
#include <cstddef>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/local_map.hpp"
#include "pceslam/pipeline/sweep_to_map.hpp"

namespace pceslam::pipeline {

struct PoseSearch {
  double radius_m = 0.0;        ///< positions within this of the guess (horizontally)
  double step_m = 2.0;          ///< grid spacing of the positions tried (ICP's basin is about this wide)
  double yaw_range_deg = 0.0;   ///< headings within this of the guess's, either way (180: all)
  double yaw_step_deg = 15.0;   ///< spacing of the headings tried
  std::size_t refine = 4;       ///< candidates refined with the full ICP
  /// The guess's height is unknown (a GPS fix's is metres off): taken instead from the ground,
  /// the map's lowest points around the guess against the scan's lowest points.
  bool height_from_ground = false;
};

struct PoseSearchResult {
  IcpResult best;               ///< the full ICP from the best candidate
  std::size_t candidates = 0;   ///< poses tried
  double inlier_fraction = 0.0; ///< of the points, those paired with the map at the best pose
  /// Of the points, those within a map voxel (MappingConfig::voxel_m) of a map point at the best
  /// pose: the overlap the candidates are ranked by, stricter than ICP's pairs.
  double near_fraction = 0.0;
};

/// The height of the ground around (x, y): the 5th percentile of the heights of `points` within
/// `radius_m` horizontally; nullopt with fewer than 20 such points.
[[nodiscard]] std::optional<double> ground_height(const std::vector<Eigen::Vector3f>& points, double x_m, double y_m, double radius_m);

/// `points` (sensor frame, at rest) against `map`, from every candidate around `guess`
/// (T_world_sensor). Candidates run in parallel.
[[nodiscard]] PoseSearchResult search_pose(const std::vector<Eigen::Vector3f>& points, const MapSnapshot& map, const Pose& guess,
                                           const PoseSearch& search, const MappingConfig& config);

}  // namespace pceslam::pipeline
