#pragma once
/// LOAM edge and planar features: local smoothness along each ring, unreliable points removed
/// (occluded edges, beams nearly parallel to the surface), each ring in sub-regions.
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "pceslam/drivers/sweep.hpp"
#include "pceslam/pipeline/config.hpp"

namespace pceslam::pipeline {

struct FeaturePoint {
  Eigen::Vector3f p = Eigen::Vector3f::Zero();  ///< sensor frame at the point's own time
  float time = 0.0F;                            ///< fraction of the sweep, 0 at its start, 1 at its end
  std::uint16_t ring = 0;
  float curvature = 0.0F;
  std::uint8_t intensity = 0;                   ///< the sensor's calibrated reflectivity
};

struct FeatureSet {
  std::vector<FeaturePoint> edges;        ///< sharpest: sweep-to-sweep sources
  std::vector<FeaturePoint> planes;       ///< flattest: sweep-to-sweep sources
  std::vector<FeaturePoint> map_edges;    ///< map_factor times as many (include `edges`)
  std::vector<FeaturePoint> map_planes;   ///< the same for planes
  std::size_t rings = 0;
  std::size_t points = 0;                 ///< valid points considered
};

/// Features of one sweep; `rings` is the sensor's ring count (16 for a VLP-16).
[[nodiscard]] FeatureSet extract_features(const drivers::Sweep& sweep, std::size_t rings, const FeatureConfig& config);

}  // namespace pceslam::pipeline
