#pragma once
/// The procedural scenarios: a world and the route through it.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pceslam/sim/config.hpp"
#include "pceslam/sim/path.hpp"
#include "pceslam/sim/world.hpp"

namespace pceslam::sim {

/// An axis-aligned area without sky view (GPS lost inside).
struct CoveredArea {
  Eigen::Vector2d min, max;
  [[nodiscard]] bool contains(const Eigen::Vector2d& p) const noexcept {
    return p.x() >= min.x() && p.x() <= max.x() && p.y() >= min.y() && p.y() <= max.y();
  }
};

struct Scenario {
  std::unique_ptr<World> world;
  Path route;
  std::vector<Stop> stops;
  std::vector<SlowZone> slow;  ///< over the speed humps
  std::optional<Path> reverse;  ///< driven rear first after the route (route.reverse_into_bay)
  double passing_lane_m = 0.0;  ///< how far left of the route a lane of the same direction runs (0: none)
  DriveLimits reverse_limits;
  DriveLimits limits;
  std::vector<CoveredArea> covered;
  std::string description;
};

/// Builds the world and route of `config.scenario`: the static world from world_seed_of(config),
/// the moving traffic from `config.seed`. Throws std::invalid_argument when the parameters do not
/// make a valid world (naming the parameter).
[[nodiscard]] Scenario build_scenario(const SimConfig& config);

/// Why build_scenario would refuse `config`, from the parameters alone (no world is built): a
/// route too short for the scenario's layout, corners wider than its streets, more traffic than
/// its roads hold. Empty for an unknown scenario (validate() reports that).
[[nodiscard]] std::vector<std::string> scenario_problems(const SimConfig& config);

}  // namespace pceslam::sim
