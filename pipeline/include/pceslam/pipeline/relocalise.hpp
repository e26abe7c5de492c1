#pragma once
/// Finding the vehicle in a stored map from a rough guess: ICP started from a grid of positions
/// and headings around it, the best few refined, the one that explains most points kept.
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/config.hpp"
#include "pceslam/pipeline/local_map.hpp"
#include "pceslam/pipeline/registration.hpp"

namespace pceslam::pipeline {

struct PoseSearch {
  double radius_m = 0.0;        ///< positions within this of the guess (horizontally)
  double step_m = 2.0;          ///< grid spacing of the positions tried (ICP's basin is about this wide)
  double yaw_range_deg = 0.0;   ///< headings within this of the guess's, either way (180: all)
  double yaw_step_deg = 15.0;   ///< spacing of the headings tried
  std::size_t refine = 4;       ///< candidates refined with the full ICP
};

struct PoseSearchResult {
  IcpResult best;               ///< the full ICP from the best candidate
  std::size_t candidates = 0;   ///< poses tried
  double inlier_fraction = 0.0; ///< of the points, those paired with the map at the best pose
};

/// `points` (sensor frame, at rest) against `map`, from every candidate around `guess`
/// (T_world_sensor). Candidates run in parallel unless MappingConfig::cached_fits (which fills
/// the snapshot's cache from one registration at a time).
[[nodiscard]] PoseSearchResult search_pose(const std::vector<Eigen::Vector3f>& points, const MapSnapshot& map, const Pose& guess,
                                           const PoseSearch& search, const MappingConfig& config);

}  // namespace pceslam::pipeline
