#include "pceslam/pipeline/relocalise.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace pceslam::pipeline {
namespace {

/// Which candidate explains the scan better: more points paired with the map, then a smaller residual.
bool better(const IcpResult& a, const IcpResult& b) {
  if (a.correspondences != b.correspondences) return a.correspondences > b.correspondences;
  return a.mean_error < b.mean_error;
}

constexpr double kGroundRadius_m = 15.0;

}  // namespace

std::optional<double> ground_height(const std::vector<Eigen::Vector3f>& points, double x_m, double y_m, double radius_m) {
  std::vector<float> z;
  for (const auto& p : points) {
    if (std::hypot(static_cast<double>(p.x()) - x_m, static_cast<double>(p.y()) - y_m) <= radius_m && std::isfinite(p.z())) z.push_back(p.z());
  }
  if (z.size() < 20) return std::nullopt;
  const auto k = z.begin() + static_cast<std::ptrdiff_t>(z.size() / 20);
  std::nth_element(z.begin(), k, z.end());
  return *k;
}

PoseSearchResult search_pose(const std::vector<Eigen::Vector3f>& points, const MapSnapshot& map, const Pose& guess,
                             const PoseSearch& search, const MappingConfig& config) {
  Pose centre = guess;
  if (search.height_from_ground) {
    // The scan levelled by the guess's rotation; the map's points, base and recent, around the guess.
    std::vector<Eigen::Vector3f> scan, near;
    scan.reserve(points.size());
    for (const auto& p : points) scan.push_back((guess.linear() * p.cast<double>()).cast<float>());
    for (std::size_t i = 0; i < map.size(); ++i) near.push_back(map.point(i));
    const auto below = ground_height(scan, 0.0, 0.0, kGroundRadius_m);
    const auto ground = ground_height(near, guess.translation().x(), guess.translation().y(), kGroundRadius_m);
    if (below && ground) centre.translation().z() = *ground - *below;
  }
  // The candidates: a square grid of positions within the radius, each with every heading.
  std::vector<Pose> candidates;
  const double step = std::max(0.1, search.step_m);
  const int n = static_cast<int>(std::floor(search.radius_m / step));
  const double yaw_step = std::max(1.0, search.yaw_step_deg);
  const int m = static_cast<int>(std::floor(std::min(180.0, search.yaw_range_deg) / yaw_step));
  for (int i = -n; i <= n; ++i) {
    for (int j = -n; j <= n; ++j) {
      if (std::hypot(i * step, j * step) > search.radius_m + 1e-9) continue;
      for (int k = -m; k <= m; ++k) {
        if (k == m && m > 0 && 2 * m * yaw_step >= 360.0 - 1e-9) continue;  // +180 is -180
        Pose c = centre;
        c.translation() += Eigen::Vector3d(i * step, j * step, 0.0);
        c.linear() = Eigen::AngleAxisd(k * yaw_step * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix() * centre.linear();
        candidates.push_back(c);
      }
    }
  }
  // A few iterations from each, with pairs searched as far as the grid's spacing.
  MappingConfig quick = config;
  quick.max_iterations = std::min<std::size_t>(config.max_iterations, 8);
  std::vector<IcpResult> coarse(candidates.size());
  auto run = [&](std::size_t c) { coarse[c] = register_to_map(points, map, candidates[c], quick, nullptr, step); };
  tbb::parallel_for(std::size_t{0}, candidates.size(), run);
  std::vector<std::size_t> order(candidates.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return better(coarse[a], coarse[b]); });
  // The best few refined with the full ICP from where the short runs ended.
  PoseSearchResult out;
  out.candidates = candidates.size();
  bool have = false;
  for (std::size_t r = 0; r < std::min(search.refine, order.size()); ++r) {
    const IcpResult full = register_to_map(points, map, coarse[order[r]].pose, config, nullptr, 0.5);
    if (!have || better(full, out.best)) {
      out.best = full;
      have = true;
    }
  }
  if (!have) out.best.pose = centre;
  out.inlier_fraction = points.empty() ? 0.0 : static_cast<double>(out.best.correspondences) / static_cast<double>(points.size());
  return out;
}

}  // namespace pceslam::pipeline
