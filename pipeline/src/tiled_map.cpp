#include "pceslam/pipeline/tiled_map.hpp"

#include <algorithm>
#include <chrono>

#include "pceslam/pipeline/local_map.hpp"

namespace pceslam::pipeline {

TiledMap::TiledMap(double voxel_m, double tile_m) : voxel_(voxel_m), tile_m_(tile_m) {}

TiledMap::Cell& TiledMap::cell(TileKey key) {
  auto [it, fresh] = tiles_.try_emplace(key);
  if (fresh) it->second.tile.key = key;
  return it->second;
}

std::size_t TiledMap::insert(const std::vector<Eigen::Vector3f>& points, const std::vector<std::uint8_t>& intensity,
                             std::vector<Eigen::Vector3f>* added, std::uint32_t sweep) {
  std::size_t n = 0;
  Cell* last = nullptr;
  std::vector<Cell*> touched;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f& p = points[i];
    if (!p.allFinite()) continue;
    if (!occupied_.insert(voxel_key(p, voxel_))) continue;
    const TileKey k = tile_of(p.x(), p.y(), tile_m_);
    if (last == nullptr || last->tile.key != k) last = &cell(k);
    if (std::find(touched.begin(), touched.end(), last) == touched.end()) touched.push_back(last);
    last->tile.points.push_back(p);
    last->tile.intensity.push_back(i < intensity.size() ? intensity[i] : std::uint8_t{0});
    last->tile.sweep.push_back(sweep);
    if (added) added->push_back(p);
    ++n;
  }
  for (Cell* c : touched) ++c->tile.version;
  points_ += n;
  return n;
}

std::size_t TiledMap::merge(const Tile& stored, std::vector<Eigen::Vector3f>* added) {
  const bool existed = tiles_.count(stored.key) != 0;
  Cell& c = cell(stored.key);
  std::size_t n = 0;
  for (std::size_t i = 0; i < stored.points.size(); ++i) {
    const Eigen::Vector3f& p = stored.points[i];
    if (!p.allFinite() || tile_of(p.x(), p.y(), tile_m_) != stored.key) continue;
    if (!occupied_.insert(voxel_key(p, voxel_))) continue;
    c.tile.points.push_back(p);
    c.tile.intensity.push_back(i < stored.intensity.size() ? stored.intensity[i] : std::uint8_t{0});
    c.tile.sweep.push_back(i < stored.sweep.size() ? stored.sweep[i] : kNoSweep);
    if (added) added->push_back(p);
    ++n;
  }
  points_ += n;
  if (existed) {
    c.tile.version = std::max(c.tile.version, stored.version) + 1;
  } else {
    // As stored: nothing to hand over until it changes.
    c.tile.version = stored.version;
    c.handed = stored.version;
  }
  return n;
}

std::vector<TiledMap::Evicted> TiledMap::evict(const Eigen::Vector3d& centre, double radius) {
  std::vector<Evicted> out;
  for (auto it = tiles_.begin(); it != tiles_.end();) {
    if (tile_distance(it->first, tile_m_, centre.x(), centre.y()) <= radius) {
      ++it;
      continue;
    }
    Cell& c = it->second;
    for (const auto& p : c.tile.points) occupied_.erase(voxel_key(p, voxel_));
    points_ -= c.tile.size();
    const bool changed = c.tile.version != c.handed;
    out.push_back({std::make_shared<const Tile>(std::move(c.tile)), changed});
    it = tiles_.erase(it);
  }
  return out;
}

std::vector<std::shared_ptr<const Tile>> TiledMap::take_changed() {
  std::vector<std::shared_ptr<const Tile>> out;
  for (auto& [k, c] : tiles_) {
    if (c.tile.version == c.handed) continue;
    out.push_back(std::make_shared<const Tile>(c.tile));
    c.handed = c.tile.version;
  }
  return out;
}

const Tile* TiledMap::find(TileKey key) const {
  const auto it = tiles_.find(key);
  return it == tiles_.end() ? nullptr : &it->second.tile;
}

std::vector<TileKey> TiledMap::keys() const {
  std::vector<TileKey> out;
  out.reserve(tiles_.size());
  for (const auto& [k, c] : tiles_) out.push_back(k);
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<Eigen::Vector3f> TiledMap::within(const Eigen::Vector3d& centre, double radius) const {
  const Eigen::Vector3f c = centre.cast<float>();
  const auto r2 = static_cast<float>(radius * radius);
  std::vector<Eigen::Vector3f> pts;
  // In key order, so that the same map gives the same point order (and the same KD-tree).
  for (const TileKey& k : tiles_within(centre.x(), centre.y(), radius, tile_m_)) {
    const auto it = tiles_.find(k);
    if (it == tiles_.end()) continue;
    for (const auto& p : it->second.tile.points) {
      if ((p - c).squaredNorm() <= r2) pts.push_back(p);
    }
  }
  return pts;
}

std::shared_ptr<MapSnapshot> TiledMap::snapshot(const Eigen::Vector3d& centre, double radius) const {
  const auto t0 = std::chrono::steady_clock::now();
  auto snap = std::make_shared<MapSnapshot>();
  snap->centre = centre;
  snap->base = std::make_shared<const KdTree>(within(centre, radius));
  snap->base_id = 1;
  snap->build_ms = snap->base_build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return snap;
}

std::vector<Eigen::Vector3f> TiledMap::points() const {
  std::vector<Eigen::Vector3f> out;
  out.reserve(points_);
  for (const TileKey& k : keys()) {
    const auto& t = tiles_.at(k).tile;
    out.insert(out.end(), t.points.begin(), t.points.end());
  }
  return out;
}

}  // namespace pceslam::pipeline
