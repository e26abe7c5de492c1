#pragma once
/// Where a map frame is on the Earth, found while mapping by fitting the GPS fixes to the
/// trajectory, and the conversions between the map frame and WGS-84 that it gives.
#include <cstddef>
#include <cstdint>
#include <deque>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/odometry.hpp"

namespace pceslam::pipeline {

/// The map frame on the Earth: its origin, the direction of its x axis, and how well the fit
/// that found them agreed with the fixes. The map's z axis is taken as up (the first sweep's
/// sensor frame, level to within the mount's tilt).
struct GeoFrame {
  double lat_deg = 0.0;         ///< WGS-84 latitude of the map's origin
  double lon_deg = 0.0;
  double alt_m = 0.0;           ///< ellipsoidal height of the map's origin
  double heading_deg = 0.0;     ///< the map's x axis, counter-clockwise from east (ENU yaw)
  double sigma_m = 0.0;         ///< RMS horizontal residual of the fixes against the fit
  /// The sensor's yaw minus the GPS course (both counter-clockwise, in ENU) while moving: how
  /// the sensor sits in the vehicle, so that a course gives a heading. Unknown: no course seen.
  std::optional<double> course_to_sensor_yaw_deg;
};

/// A point of the map frame in WGS-84 and back (through a local tangent plane at the origin,
/// GeographicLib::LocalCartesian, rotated by the heading).
struct Geodetic {
  double lat_deg = 0.0, lon_deg = 0.0, alt_m = 0.0;
};
[[nodiscard]] Geodetic to_geodetic(const GeoFrame& frame, const Eigen::Vector3d& map_xyz);
[[nodiscard]] Eigen::Vector3d to_map(const GeoFrame& frame, const Geodetic& g);

/// Fits a GeoFrame to fixes taken along a trajectory. Poses (the sensor's, in the map frame, at
/// their stamps) and fixes (at their UTC times) come in any interleaving; a fix is paired with
/// the trajectory interpolated at its time once a pose at or after it has arrived. Fixes outside
/// the poses' time span, or across a gap of more than a second between poses, are not paired.
class GeoFit {
 public:
  void add_pose(std::int64_t stamp_ns, const Pose& T_map_sensor);
  /// `course_deg` clockwise from north with `speed_mps`, as NMEA RMC gives them (optional). A
  /// fix with the time of the one before of its kind (with or without height: GGA or RMC) is
  /// the same fix again, and ignored.
  void add_fix(std::int64_t time_ns, const Geodetic& fix, bool has_altitude, std::optional<double> speed_mps = std::nullopt,
               std::optional<double> course_deg = std::nullopt);

  [[nodiscard]] std::size_t pairs() const noexcept { return pairs_.size(); }
  /// The diagonal of the paired positions' horizontal bounding box (the fit's baseline), m.
  [[nodiscard]] double span_m() const noexcept { return span_m_; }
  /// The 2-D rigid fit (rotation about up, translation; height from the mean offset) of the
  /// paired positions to the fixes, least squares, with fixes farther than 3 sigma (at least
  /// `min_outlier_m`) from a first fit left out of the second. Needs `min_pairs` pairs over a
  /// baseline of `min_span_m`, and a residual of at most `max_sigma_m` (more: the trajectory
  /// and the fixes disagree, and the fit would place the map wrongly); else nullopt.
  [[nodiscard]] std::optional<GeoFrame> solve(std::size_t min_pairs = 20, double min_span_m = 50.0, double min_outlier_m = 5.0,
                                              double max_sigma_m = 10.0) const;

 private:
  struct Pair {
    Geodetic fix;
    bool has_altitude = false;
    Eigen::Vector3d map = Eigen::Vector3d::Zero();
    std::optional<double> sensor_yaw_minus_course_in_map;  ///< sensor yaw (map) + course angle (ENU, ccw)
  };
  struct Pending {
    std::int64_t time_ns = 0;
    Geodetic fix;
    bool has_altitude = false;
    std::optional<double> course_enu_deg;  ///< counter-clockwise from east, when moving
  };
  void match();

  std::deque<std::pair<std::int64_t, Pose>> poses_;  ///< the last few seconds, in time order
  std::deque<Pending> pending_;
  std::optional<std::int64_t> last_fix_ns_[2];  ///< the last fix's time, without and with height
  std::vector<Pair> pairs_;
  double span_m_ = 0.0;
  Eigen::Vector2d min_ = Eigen::Vector2d::Constant(1e300), max_ = Eigen::Vector2d::Constant(-1e300);
};

}  // namespace pceslam::pipeline
