#pragma once
/// pceslam-run's outputs on the Earth (issue 19): the back end's final trajectory in an ENU
/// frame, the GPS fixes in it, both as GeoJSON, and a PNG of them over the map.
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pceslam/drivers/sweep.hpp"
#include "pceslam/eval/trajectory.hpp"
#include "pceslam/pipeline/backend.hpp"

namespace pceslam::run {

struct GeoOutputs {
  std::string enu_tum;      ///< --out-enu: the final estimate, TUM, in the ENU frame at `origin`
  std::string gps_tum;      ///< --out-gps: the fixes with a height, TUM without rotation, same frame
  std::string geojson;      ///< --geo: the final trajectory and the fixes, WGS-84
  std::string png;          ///< --plot-enu: fused (red), odometry (black) and GPS (blue) over the map
  std::string live_tum;     ///< --out-live-enu: the fused pose as it was published at each sweep, same frame
  std::optional<pipeline::Geodetic> origin;  ///< the ENU frame's origin (default: the map's origin)
  [[nodiscard]] bool any() const { return !enu_tum.empty() || !gps_tum.empty() || !geojson.empty() || !png.empty() || !live_tum.empty(); }
};

/// A pose as the back end's live correction put it on the Earth when it was published: the
/// sensor in the ENU frame at `origin` (the placement's origin then).
struct LivePose {
  double t = 0.0;
  pipeline::Geodetic origin;
  pipeline::Pose T_enu_sensor = pipeline::Pose::Identity();
};
/// The live pose of the sweep with odometry pose T_map_sensor, if the map was placed by then.
std::optional<LivePose> live_pose(double t, const pipeline::Correction& c, const pipeline::Pose& T_map_sensor);

/// Writes what `out` asks for. `odometry` and `fused` are in the map frame, one pose per sweep;
/// `map` (may be empty) the map's points in the map frame. Throws std::runtime_error naming the
/// file and why (no placement: the fixes did not place the map on the Earth).
void write_geo_outputs(const GeoOutputs& out, const std::optional<pipeline::Placement>& placement, const eval::Trajectory& odometry,
                       const eval::Trajectory& fused, const std::vector<drivers::GpsFix>& fixes, const std::vector<Eigen::Vector3f>& map,
                       const std::vector<LivePose>& live = {});

}  // namespace pceslam::run
