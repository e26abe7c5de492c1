#include "pceslam/pipeline/relocalise.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "pceslam/pipeline/parallel.hpp"

namespace pceslam::pipeline {
namespace {

/// How well a pose explains the points: how many lie within `near_m` of a map point (the map
/// holds one point per voxel, so a point on a mapped surface is within about a voxel of one).
/// ICP's own pair count is no measure here: from a wrong candidate its wide reach pairs as many.
struct Overlap {
  std::size_t near = 0;
  double mean_sq = 0.0;  ///< mean squared distance of those (m^2)
};
Overlap overlap(const std::vector<Eigen::Vector3f>& points, const MapSnapshot& map, const Pose& pose, double near_m) {
  Overlap o;
  const Eigen::Matrix3f r = pose.linear().cast<float>();
  const Eigen::Vector3f t = pose.translation().cast<float>();
  const auto max_sq = static_cast<float>(near_m * near_m);
  std::size_t index = 0;
  float sq = 0.0F;
  for (const auto& p : points) {
    if (map.knn(r * p + t, 1, &index, &sq, max_sq) == 0) continue;
    ++o.near;
    o.mean_sq += static_cast<double>(sq);
  }
  if (o.near > 0) o.mean_sq /= static_cast<double>(o.near);
  return o;
}

/// Which explains the scan better: more points near the map, then nearer.
bool better(const Overlap& a, const Overlap& b) {
  if (a.near != b.near) return a.near > b.near;
  return a.mean_sq < b.mean_sq;
}

constexpr double kGroundRadius_m = 15.0;
/// The short runs from the candidates use at most this many of the points, evenly spread: they
/// rank the candidates, the full ICP of the best few uses all.
constexpr std::size_t kRankingPoints = 512;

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
  // A few iterations from each on a subset of the points, with pairs searched as far as the grid's spacing.
  MappingConfig quick = config;
  quick.max_iterations = std::min<std::size_t>(config.max_iterations, 8);
  quick.coarse_stride = 1;
  std::vector<Eigen::Vector3f> few;
  const std::size_t stride = std::max<std::size_t>(1, (points.size() + kRankingPoints - 1) / kRankingPoints);
  for (std::size_t i = 0; i < points.size(); i += stride) few.push_back(points[i]);
  std::vector<IcpResult> coarse(candidates.size());
  std::vector<Overlap> score(candidates.size());
  auto run = [&](std::size_t c) {
    coarse[c] = register_to_map(few, map, candidates[c], quick, nullptr, step);
    if (coarse[c].pose.matrix().allFinite()) score[c] = overlap(few, map, coarse[c].pose, config.voxel_m);
  };
  tbb::parallel_for(std::size_t{0}, candidates.size(), run);
  std::vector<std::size_t> order(candidates.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return better(score[a], score[b]); });
  // The best few refined with the full ICP from where the short runs ended.
  PoseSearchResult out;
  out.candidates = candidates.size();
  bool have = false;
  Overlap best;
  for (std::size_t r = 0; r < std::min(search.refine, order.size()); ++r) {
    const IcpResult full = register_to_map(points, map, coarse[order[r]].pose, config, nullptr, 0.5);
    if (!full.pose.matrix().allFinite()) continue;
    const Overlap o = overlap(points, map, full.pose, config.voxel_m);
    if (!have || better(o, best)) {
      out.best = full;
      best = o;
      have = true;
    }
  }
  if (!have) out.best.pose = centre;
  out.inlier_fraction = paired_share(out.best, points.size());
  out.near_fraction = have && !points.empty() ? static_cast<double>(best.near) / static_cast<double>(points.size()) : 0.0;
  return out;
}

}  // namespace pceslam::pipeline
