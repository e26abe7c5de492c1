#pragma once
// The top-down picture of a map: one pixel per cell, the highest point's height or the mean
// intensity as colour, with a trajectory drawn over it.
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace pceslam::mapcli {

struct RenderOptions {
  std::string colour = "height";  ///< height or intensity
  double metres_per_pixel = 0.0;  ///< 0: the map's extent in at most max_px pixels
  int max_px = 4000;
};

struct RenderStats {
  int width = 0, height = 0;
  double metres_per_pixel = 0.0;
  std::size_t cells = 0;  ///< pixels holding a point
};

/// Renders `points` (world x east, y north) with their intensity and the trajectory's positions
/// (may be empty) to a PNG. Throws std::runtime_error naming the path on failure.
RenderStats render_png(const std::filesystem::path& png, const std::vector<Eigen::Vector3f>& points,
                       const std::vector<std::uint8_t>& intensity, const std::vector<Eigen::Vector3d>& trajectory,
                       const RenderOptions& options);

}  // namespace pceslam::mapcli
