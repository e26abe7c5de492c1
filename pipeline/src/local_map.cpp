#include "pceslam/pipeline/local_map.hpp"

#include <chrono>
#include <cmath>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>

namespace pceslam::pipeline {

std::size_t MapSnapshot::knn(const Eigen::Vector3f& q, std::size_t k, std::size_t* indices, float* sq_dists, float max_sq_dist) const {
  k = std::min<std::size_t>(k, 16);
  if (!base || base->size() == 0) return recent.knn(q, k, indices, sq_dists, max_sq_dist);
  const std::size_t nb = base->size();
  if (recent.size() == 0) return base->knn(q, k, indices, sq_dists, max_sq_dist);
  std::size_t ia[16], ib[16];
  float da[16], db[16];
  const std::size_t na = base->knn(q, k, ia, da, max_sq_dist);
  // The recent points need only beat the base tree's k-th.
  const std::size_t nr = recent.knn(q, k, ib, db, na == k ? da[k - 1] : max_sq_dist);
  std::size_t a = 0, b = 0, n = 0;
  while (n < k && (a < na || b < nr)) {
    if (b >= nr || (a < na && da[a] <= db[b])) {
      indices[n] = ia[a];
      sq_dists[n++] = da[a++];
    } else {
      indices[n] = nb + ib[b];
      sq_dists[n++] = db[b++];
    }
  }
  return n;
}


namespace {
/// Updates between starting a base tree and using it: fixed, so that a run gives the same
/// trajectory whatever the threads' timing (the map thread waits for the build if it must).
constexpr std::uint64_t kBaseLag = 3;
/// The base tree covers the local radius plus what the vehicle can drive before the next one.
constexpr double kBaseMargin = 1.2;
double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

LocalMap::LocalMap(const MappingConfig& config, TileBackend* backend)
    : config_(config), backend_(backend), map_(config.voxel_m, config.tile_m) {
  if (config_.ram_radius_m < config_.local_radius_m * kBaseMargin) {
    throw std::invalid_argument("mapping.ram_radius_m (" + std::to_string(config_.ram_radius_m) + " m) must be at least " +
                                std::to_string(kBaseMargin) + " times mapping.local_radius_m (" +
                                std::to_string(config_.local_radius_m) + " m)");
  }
  if (config_.async_search) {
    worker_ = std::jthread([this](std::stop_token st) { run(st); });
    builder_ = std::jthread([this](std::stop_token st) { build_bases(st); });
  }
}

LocalMap::~LocalMap() {
  worker_.request_stop();
  builder_.request_stop();
  cv_.notify_all();
}

void LocalMap::update(std::vector<Eigen::Vector3f> world, const Eigen::Vector3d& next_centre, std::vector<std::uint8_t> intensity,
                      std::uint32_t sweep) {
  if (!config_.async_search) {
    process({std::move(world), next_centre, std::move(intensity), sweep});
    return;
  }
  {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return !busy_; });  // one update at a time (the previous is long done)
    job_ = Job{std::move(world), next_centre, std::move(intensity), sweep};
    busy_ = true;
    snapshot_ready_ = false;
  }
  cv_.notify_all();
}

std::shared_ptr<MapSnapshot> LocalMap::take(double* waited_ms) {
  const auto t0 = std::chrono::steady_clock::now();
  std::shared_ptr<MapSnapshot> out;
  {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return !busy_ || snapshot_ready_; });
    out = result_;
  }
  if (waited_ms) *waited_ms = ms_since(t0);
  return out;
}

std::vector<Eigen::Vector3f> LocalMap::points() {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return !busy_; });
  return map_.points();
}

std::optional<Tile> LocalMap::tile(TileKey key) {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return !busy_; });
  const Tile* t = map_.find(key);
  return t ? std::optional<Tile>(*t) : std::nullopt;
}

std::vector<TileKey> LocalMap::tile_keys() {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return !busy_; });
  return map_.keys();
}

void LocalMap::process(Job job) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t every = std::max<std::size_t>(1, config_.downsample_every);
  ++updates_;
  // A base tree started kBaseLag updates ago is taken now (waiting for it if need be).
  if (base_pending_ && updates_ >= base_started_ + kBaseLag) {
    Base done;
    if (config_.async_search) {
      std::unique_lock lock(mutex_);
      cv_.wait(lock, [&] { return base_done_.has_value(); });
      done = std::move(*base_done_);
      base_done_.reset();
    } else {
      done = std::move(base_inline_);
    }
    base_ = std::move(done);
    base_.build_ms += base_search_ms_;
    base_pending_ = false;
    // The recent points now in the base are dropped from the recent list.
    const auto drop = static_cast<std::size_t>(std::min<std::uint64_t>(base_.cutoff - recent_first_, recent_.size()));
    recent_.erase(recent_.begin(), recent_.begin() + static_cast<std::ptrdiff_t>(drop));
    recent_first_ += drop;
  }
  if (config_.update_map) {
    admit(job);
    map_.insert(job.world, job.intensity, &recent_, job.sweep);
  }
  auto snap = std::make_shared<MapSnapshot>();
  snap->centre = job.centre;
  snap->base = base_.tree;
  snap->base_id = base_.id;
  snap->base_build_ms = base_.build_ms;
  snap->recent = KdTree(recent_);
  snap->build_ms = ms_since(t0);
  if (config_.async_search) {
    {
      const std::lock_guard lock(mutex_);
      result_ = std::move(snap);
      snapshot_ready_ = true;
    }
    cv_.notify_all();
  } else {
    result_ = std::move(snap);
  }
  // After the snapshot is out (the next registration need not wait for these): the tiles'
  // exchange with the backend and the next base tree's points. The snapshot holds neither, so
  // it is the same either way.
  if (updates_ % every == 0) exchange_tiles(job.centre);
  // Every `every` updates (and at the start) a new base tree: the map points around the vehicle.
  if (!base_pending_ && (updates_ == 1 || updates_ % every == 0)) start_base(job.centre);
}

void LocalMap::exchange_tiles(const Eigen::Vector3d& centre) {
  std::vector<std::shared_ptr<const Tile>> handed;
  std::vector<TileKey> gone;
  for (auto& e : map_.evict(centre, config_.ram_radius_m)) {
    gone.push_back(e.tile->key);
    if (e.changed) handed.push_back(std::move(e.tile));
  }
  if (backend_ == nullptr) return;
  for (auto& t : map_.take_changed()) handed.push_back(std::move(t));
  if (!handed.empty() || !gone.empty()) backend_->changed(std::move(handed), std::move(gone));
  // Stored tiles entering the RAM radius come back while still beyond the base tree's reach
  // (1.2 local radii at most), so the next base tree holds them before they are needed.
  load_stored(centre);
}

void LocalMap::load_stored(const Eigen::Vector3d& centre) {
  if (backend_ == nullptr) return;
  for (const TileKey& k : tiles_within(centre.x(), centre.y(), config_.ram_radius_m, config_.tile_m)) {
    if (map_.find(k) != nullptr || !backend_->has(k)) continue;
    if (auto t = backend_->fetch(k)) map_.merge(*t);
  }
}

void LocalMap::admit(Job& job) {
  std::map<TileKey, bool> admitted;  // per tile the points fall into (a few dozen per sweep)
  std::optional<TileKey> last;       // consecutive points mostly fall into one tile
  bool last_admitted = false;
  const auto admits = [&](TileKey k) {
    if (last == k) return last_admitted;
    last = k;
    const auto [it, fresh] = admitted.try_emplace(k, true);
    if (!fresh) return last_admitted = it->second;
    last_admitted = true;
    if (map_.find(k) != nullptr) return true;
    if (tile_distance(k, config_.tile_m, job.centre.x(), job.centre.y()) > config_.ram_radius_m) return last_admitted = it->second = false;
    if (backend_ != nullptr && backend_->has(k)) {
      if (auto t = backend_->fetch(k)) map_.merge(*t);
    }
    return true;
  };
  const bool with_intensity = job.intensity.size() == job.world.size();
  std::size_t kept = 0;
  for (std::size_t i = 0; i < job.world.size(); ++i) {
    const Eigen::Vector3f p = job.world[i];
    if (!p.allFinite() || !admits(tile_of(p.x(), p.y(), config_.tile_m))) continue;
    job.world[kept] = p;
    if (with_intensity) job.intensity[kept] = job.intensity[i];
    ++kept;
  }
  job.world.resize(kept);
  if (with_intensity) job.intensity.resize(kept);
}

void LocalMap::start_base(const Eigen::Vector3d& centre) {
  const auto tb = std::chrono::steady_clock::now();
  std::vector<Eigen::Vector3f> pts = map_.within(centre, config_.local_radius_m * kBaseMargin);
  const std::uint64_t cutoff = recent_first_ + recent_.size();
  base_search_ms_ = ms_since(tb);
  base_pending_ = true;
  base_started_ = updates_;
  if (config_.async_search) {
    {
      const std::lock_guard lock(mutex_);
      base_job_.emplace(std::move(pts), cutoff);
    }
    cv_.notify_all();
  } else {
    const auto tt = std::chrono::steady_clock::now();
    base_inline_ = Base{std::make_shared<const KdTree>(std::move(pts)), next_base_id_++, cutoff, 0.0};
    base_inline_.build_ms = ms_since(tt);
  }
}

void LocalMap::seed(const Eigen::Vector3d& centre) {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return !busy_; });
  load_stored(centre);
  // The first registration's map: a base tree built here, at once.
  const auto t0 = std::chrono::steady_clock::now();
  Base b{std::make_shared<const KdTree>(map_.within(centre, config_.local_radius_m * kBaseMargin)), next_base_id_++,
         recent_first_ + recent_.size(), 0.0};
  b.build_ms = ms_since(t0);
  base_ = b;
  auto snap = std::make_shared<MapSnapshot>();
  snap->centre = centre;
  snap->base = base_.tree;
  snap->base_id = base_.id;
  snap->base_build_ms = snap->build_ms = b.build_ms;
  snap->recent = KdTree(recent_);
  result_ = std::move(snap);
}

void LocalMap::flush() {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return !busy_; });
  if (backend_ == nullptr) return;
  auto changed = map_.take_changed();
  if (!changed.empty()) backend_->changed(std::move(changed), {});
}

void LocalMap::run(std::stop_token stop) {
  while (!stop.stop_requested()) {
    Job job;
    {
      std::unique_lock lock(mutex_);
      cv_.wait(lock, stop, [&] { return job_.has_value(); });
      if (stop.stop_requested()) break;
      job = std::move(*job_);
      job_.reset();
    }
    process(std::move(job));
    {
      const std::lock_guard lock(mutex_);
      busy_ = false;
    }
    cv_.notify_all();
  }
}

void LocalMap::build_bases(std::stop_token stop) {
  for (;;) {
    std::pair<std::vector<Eigen::Vector3f>, std::uint64_t> job;
    {
      std::unique_lock lock(mutex_);
      cv_.wait(lock, stop, [&] { return base_job_.has_value(); });
      // A posted job is always built, even when stopping: the map thread may be waiting for it.
      if (!base_job_) break;
      job = std::move(*base_job_);
      base_job_.reset();
    }
    const auto t0 = std::chrono::steady_clock::now();
    Base b{std::make_shared<const KdTree>(std::move(job.first)), 0, job.second, 0.0};
    b.build_ms = ms_since(t0);
    {
      const std::lock_guard lock(mutex_);
      b.id = next_base_id_++;
      base_done_ = std::move(b);
    }
    cv_.notify_all();
  }
}

}  // namespace pceslam::pipeline
