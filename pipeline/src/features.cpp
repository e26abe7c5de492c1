#include "pceslam/pipeline/features.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "pceslam/pipeline/parallel.hpp"

namespace pceslam::pipeline {

namespace {

struct RingPoint {
  Eigen::Vector3f p;
  float range;
  float time;
  std::int64_t stamp;
  std::uint8_t intensity;
};

}  // namespace

FeatureSet extract_features(const drivers::Sweep& sweep, std::size_t rings, const FeatureConfig& cfg) {
  FeatureSet out;
  out.rings = rings;
  if (rings == 0) return out;
  const double span = static_cast<double>(std::max<std::int64_t>(1, sweep.end_ns - sweep.start_ns));
  std::vector<std::vector<RingPoint>> by_ring(rings);
  {
    std::vector<std::size_t> count(rings, 0);
    for (const auto& pt : sweep.points) {
      if (pt.ring < rings) ++count[pt.ring];
    }
    for (std::size_t r = 0; r < rings; ++r) by_ring[r].reserve(count[r]);
  }
  for (const auto& pt : sweep.points) {
    if (pt.ring >= rings) continue;
    const Eigen::Vector3f p(pt.x, pt.y, pt.z);
    const float r = p.norm();
    if (!std::isfinite(r) || static_cast<double>(r) < cfg.min_range_m || static_cast<double>(r) > cfg.max_range_m) continue;
    const float t = static_cast<float>(std::clamp(static_cast<double>(pt.stamp_ns - sweep.start_ns) / span, 0.0, 1.0));
    by_ring[pt.ring].push_back({p, r, t, pt.stamp_ns, pt.intensity});
  }
  const auto k = static_cast<std::ptrdiff_t>(cfg.neighbours);
  const std::size_t map_edges = cfg.edges_per_region * cfg.map_factor;
  const std::size_t map_planes = cfg.planes_per_region * cfg.map_factor;
  // Rings are independent: one task each, gathered in ring order (the same output every time).
  std::vector<FeatureSet> per_ring(rings);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rings, 1), [&](const tbb::blocked_range<std::size_t>& range) {
  std::vector<float> curv;
  std::vector<std::uint8_t> blocked, picked;
  std::vector<std::size_t> order;
  for (std::size_t ring = range.begin(); ring < range.end(); ++ring) {
    auto& pts = by_ring[ring];
    FeatureSet& fs = per_ring[ring];
    // Sweeps come in time order, so a ring's points do too; sort only what does not.
    const auto by_time = [](const RingPoint& a, const RingPoint& b) { return a.stamp < b.stamp; };
    if (!std::is_sorted(pts.begin(), pts.end(), by_time)) std::stable_sort(pts.begin(), pts.end(), by_time);
    const auto n = static_cast<std::ptrdiff_t>(pts.size());
    fs.points += pts.size();
    if (n < 2 * k + 2) continue;
    curv.assign(pts.size(), 0.0F);
    blocked.assign(pts.size(), 0);
    for (std::ptrdiff_t i = k; i < n - k; ++i) {
      Eigen::Vector3f diff = Eigen::Vector3f::Zero();
      for (std::ptrdiff_t j = -k; j <= k; ++j) {
        if (j != 0) diff += pts[static_cast<std::size_t>(i + j)].p - pts[static_cast<std::size_t>(i)].p;
      }
      curv[static_cast<std::size_t>(i)] = diff.norm() / (static_cast<float>(2 * k) * pts[static_cast<std::size_t>(i)].range);
    }
    // Unreliable points (LOAM section V-A): the far side of a depth jump is occluded and may
    // vanish from the next sweep; a point far from both neighbours lies on a surface nearly
    // parallel to the beam.
    const auto ratio = static_cast<float>(cfg.occlusion_ratio);
    const auto par = static_cast<float>(cfg.parallel_ratio);
    for (std::ptrdiff_t i = 0; i + 1 < n; ++i) {
      const auto& a = pts[static_cast<std::size_t>(i)];
      const auto& b = pts[static_cast<std::size_t>(i + 1)];
      const float jump = a.range - b.range;
      const float gap = (a.p - b.p).norm();
      // Only between angular neighbours: a jump across a gap of missing returns is not an occlusion.
      if (gap > 0.0F && std::abs(jump) > ratio * std::min(a.range, b.range)) {
        if (jump > 0) {  // a is farther: a and the points before it are occluded
          for (std::ptrdiff_t j = std::max<std::ptrdiff_t>(0, i - k + 1); j <= i; ++j) blocked[static_cast<std::size_t>(j)] = 1;
        } else {
          for (std::ptrdiff_t j = i + 1; j <= std::min(n - 1, i + k); ++j) blocked[static_cast<std::size_t>(j)] = 1;
        }
      }
    }
    for (std::ptrdiff_t i = 1; i + 1 < n; ++i) {
      const auto& c = pts[static_cast<std::size_t>(i)];
      const float lim = par * c.range;
      if ((c.p - pts[static_cast<std::size_t>(i - 1)].p).norm() > lim &&
          (c.p - pts[static_cast<std::size_t>(i + 1)].p).norm() > lim) {
        blocked[static_cast<std::size_t>(i)] = 1;
      }
    }
    picked.assign(pts.size(), 0);
    auto take = [&](std::ptrdiff_t i) {
      // Neighbours of a sweep-to-sweep feature are not taken too (unless across a gap), so the
      // few features spread; the map sets are denser and not thinned.
      picked[static_cast<std::size_t>(i)] = 1;
      for (std::ptrdiff_t d = 1; d <= k; ++d) {
        for (const std::ptrdiff_t j : {i - d, i + d}) {
          if (j < 0 || j >= n) continue;
          const auto& a = pts[static_cast<std::size_t>(j)];
          const auto& b = pts[static_cast<std::size_t>(j + (j < i ? 1 : -1))];
          if ((a.p - b.p).squaredNorm() > 0.05F) break;
          picked[static_cast<std::size_t>(j)] = 1;
        }
      }
    };
    auto emit = [&](std::vector<FeaturePoint>& dst, std::ptrdiff_t i) {
      const auto& p = pts[static_cast<std::size_t>(i)];
      dst.push_back({p.p, p.time, static_cast<std::uint16_t>(ring), curv[static_cast<std::size_t>(i)], p.intensity});
    };
    const std::ptrdiff_t usable = n - 2 * k;
    for (std::size_t r = 0; r < cfg.sub_regions; ++r) {
      const std::ptrdiff_t b = k + usable * static_cast<std::ptrdiff_t>(r) / static_cast<std::ptrdiff_t>(cfg.sub_regions);
      const std::ptrdiff_t e = k + usable * static_cast<std::ptrdiff_t>(r + 1) / static_cast<std::ptrdiff_t>(cfg.sub_regions);
      if (e <= b) continue;
      // The sharpest usable points, most curved first, and the flattest, least curved first
      // (ties by position, so the choice never depends on the sort): the map's share is
      // selected in linear time and only it is sorted (a partial sort of the whole region took
      // 0.3 ms more per sweep, for the same order: the comparison is total).
      const auto sharper = [&](std::size_t x, std::size_t y) { return curv[x] > curv[y] || (curv[x] == curv[y] && x < y); };
      const auto flatter = [&](std::size_t x, std::size_t y) { return curv[x] < curv[y] || (curv[x] == curv[y] && x < y); };
      const auto best = [&](auto keep, auto before, std::size_t limit) {
        order.clear();
        for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
          if (!blocked[i] && keep(static_cast<double>(curv[i]))) order.push_back(i);
        }
        if (limit < order.size()) {
          std::nth_element(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(limit), order.end(), before);
          order.resize(limit);
        }
        std::sort(order.begin(), order.end(), before);
      };
      best([&](double c) { return c > cfg.edge_threshold; }, sharper, map_edges);
      std::size_t s2s_edges = 0;
      for (const std::size_t i : order) {
        if (s2s_edges < cfg.edges_per_region && !picked[i]) {
          emit(fs.edges, static_cast<std::ptrdiff_t>(i));
          take(static_cast<std::ptrdiff_t>(i));
          ++s2s_edges;
        }
        emit(fs.map_edges, static_cast<std::ptrdiff_t>(i));
      }
      best([&](double c) { return c < cfg.plane_threshold; }, flatter, map_planes);
      std::size_t s2s_planes = 0;
      for (const std::size_t i : order) {
        if (s2s_planes < cfg.planes_per_region && !picked[i]) {
          emit(fs.planes, static_cast<std::ptrdiff_t>(i));
          take(static_cast<std::ptrdiff_t>(i));
          ++s2s_planes;
        }
        emit(fs.map_planes, static_cast<std::ptrdiff_t>(i));
      }
    }
  }
  });
  for (auto& r : per_ring) {
    out.points += r.points;
    for (auto [dst, src] : {std::pair{&out.edges, &r.edges}, {&out.planes, &r.planes}, {&out.map_edges, &r.map_edges},
                            {&out.map_planes, &r.map_planes}}) {
      dst->insert(dst->end(), src->begin(), src->end());
    }
  }
  return out;
}

}  // namespace pceslam::pipeline
