#include "pceslam/daemon/map_service.hpp"

#include <chrono>

namespace pceslam::daemon {
namespace pl = pceslam::pipeline;

MapService::MapService(MapServiceConfig config, spdlog::logger& log) : config_(std::move(config)), log_(log) {
  if (!config_.directory.empty()) {
    if (config_.read_only && !std::filesystem::exists(config_.directory / pl::TileStore::kIndexName)) {
      throw std::runtime_error(config_.directory.string() + ": no map to localise in (no " + pl::TileStore::kIndexName + ")");
    }
    store_ = std::make_unique<pl::TileStore>(config_.directory, config_.info, !config_.read_only);
    config_.info = store_->info();
    had_map_ = !store_->entries().empty();
    log_.info("map: {} ({} tiles, {:.1f} MB{}{})", config_.directory.string(), store_->entries().size(),
              static_cast<double>(store_->disk_bytes()) / 1e6, config_.read_only ? ", read-only" : "",
              store_->orphans_removed() > 0 ? ", " + std::to_string(store_->orphans_removed()) + " unfinished files removed" : "");
  } else {
    log_.info("map: in RAM only (map.directory empty and no systemd StateDirectory)");
  }
  if (store_ && !config_.read_only) writer_ = std::jthread([this](std::stop_token st) { writer(st); });
}

MapService::~MapService() {
  writer_.request_stop();
  cv_.notify_all();
  if (writer_.joinable()) writer_.join();
  if (store_ && !config_.read_only) save_now();
}

bool MapService::has(pl::TileKey key) {
  const std::lock_guard lock(mutex_);
  if (pending_.count(key) != 0) return true;
  return store_ && store_->contains(key) && damaged_.count(key) == 0;
}

std::optional<pl::Tile> MapService::fetch(pl::TileKey key) {
  const std::lock_guard lock(mutex_);
  std::shared_ptr<const pl::Tile> tile;
  if (const auto it = pending_.find(key); it != pending_.end()) {
    tile = it->second;  // left RAM and not written yet: the latest version is here
  } else if (store_ && damaged_.count(key) == 0) {
    std::string why;
    auto t = store_->load(key, &why);
    if (!t) {
      mark_damaged(key, why);
      return std::nullopt;
    }
    tile = std::make_shared<const pl::Tile>(std::move(*t));
  }
  if (!tile) return std::nullopt;
  ram_[key] = tile;
  if (config_.publish) publish_[key] = tile;  // in RAM again: registered again
  return *tile;
}

void MapService::changed(std::vector<std::shared_ptr<const pl::Tile>> tiles, std::vector<pl::TileKey> evicted) {
  {
    const std::lock_guard lock(mutex_);
    for (auto& t : tiles) {
      if (store_ && !config_.read_only) pending_[t->key] = t;
      if (config_.publish) publish_[t->key] = t;
      again_.erase(t->key);
      ram_[t->key] = t;
    }
    for (const auto& k : evicted) {
      ram_.erase(k);
      if (config_.publish) left_ram_.insert(k);
    }
  }
  cv_.notify_all();
}

bool MapService::save_pending() {
  const std::lock_guard one(save_mutex_);
  std::vector<std::shared_ptr<const pl::Tile>> batch;
  {
    const std::lock_guard lock(mutex_);
    for (const auto& [k, t] : pending_) batch.push_back(t);
  }
  if (batch.empty()) return true;
  try {
    // The files without the lock (the map thread may load meanwhile), the index with it.
    const auto written = store_->write_files(batch);
    const std::lock_guard lock(mutex_);
    store_->commit(written);
    for (const auto& t : batch) {
      const auto it = pending_.find(t->key);
      if (it != pending_.end() && it->second->version <= t->version) pending_.erase(it);
    }
    stats_.tiles_written += written.size();
    ++stats_.saves;
    return true;
  } catch (const std::exception& e) {
    const std::lock_guard lock(mutex_);
    ++stats_.save_errors;
    log_.error("map: saving {} tiles failed, kept for the next try: {}", batch.size(), e.what());
    return false;
  }
}

void MapService::save_now() {
  if (store_ && !config_.read_only) save_pending();
}

void MapService::writer(std::stop_token stop) {
  const auto period = std::chrono::duration<double>(config_.save_period_s);
  while (!stop.stop_requested()) {
    {
      std::unique_lock lock(mutex_);
      cv_.wait_for(lock, stop, std::chrono::duration_cast<std::chrono::milliseconds>(period), [] { return false; });
    }
    if (stop.stop_requested()) break;
    save_pending();
  }
}

MapService::Publication MapService::take_for_publishing(std::size_t max_again) {
  Publication out;
  std::set<pl::TileKey> unregister;
  std::vector<pl::TileEntry> to_load;  // stored tiles to write again, read without the lock
  {
    const std::lock_guard lock(mutex_);
    unregister.swap(left_ram_);
    for (auto& [k, t] : publish_) {
      // Changed, or back in RAM: written. One that left RAM since is unregistered right after.
      if (ram_.count(k) != 0) {
        unregister.erase(k);
      } else {
        unregister.insert(k);
      }
      out.write.push_back(std::move(t));
    }
    publish_.clear();
    if (std::chrono::steady_clock::now() < joined_at_ + kJoinSettle) {
      // A subscriber has just joined: what is unregistered now is written again for it later.
      again_.insert(unregister.begin(), unregister.end());
      out.unregister.assign(unregister.begin(), unregister.end());
      out.again_left = again_.size();
      return out;
    }
    for (auto it = again_.begin(); it != again_.end() && max_again > 0;) {
      const pl::TileKey k = *it;
      it = again_.erase(it);
      if (ram_.count(k) != 0 || damaged_.count(k) != 0) continue;  // registered, or unreadable
      --max_again;
      if (const auto p = pending_.find(k); p != pending_.end()) {
        out.write.push_back(p->second);
        unregister.insert(k);
      } else if (store_ && store_->contains(k)) {
        to_load.push_back(store_->entries().at(k));
      }
    }
    out.again_left = again_.size();
  }
  // The files are read without the lock: a hundred of them take long enough to hold up the
  // pipeline's map thread, which calls has(), fetch() and changed().
  std::vector<std::pair<pl::TileEntry, std::string>> failed;
  for (const auto& e : to_load) {
    std::string why;
    if (auto t = store_->load(e, &why)) {
      out.write.push_back(std::make_shared<const pl::Tile>(std::move(*t)));
      unregister.insert(e.key);
    } else {
      failed.emplace_back(e, why);
    }
  }
  if (!failed.empty()) {
    const std::lock_guard lock(mutex_);
    for (const auto& [e, why] : failed) {
      const auto now = store_->entries().find(e.key);
      if (now != store_->entries().end() && now->second.file != e.file) {
        again_.insert(e.key);  // a newer version replaced that file meanwhile: the next call reads it
      } else {
        mark_damaged(e.key, why);
      }
    }
    out.again_left = again_.size();
  }
  out.unregister.assign(unregister.begin(), unregister.end());
  return out;
}

void MapService::mark_damaged(pl::TileKey key, const std::string& why) {
  damaged_.insert(key);
  ++stats_.tiles_damaged;
  log_.error("map: tile ({}, {}) skipped: {}", key.x, key.y, why);
}

std::size_t MapService::republish() {
  const std::lock_guard lock(mutex_);
  again_.clear();
  for (const auto& [k, t] : pending_) again_.insert(k);
  if (store_) {
    for (const auto& [k, e] : store_->entries()) again_.insert(k);
  }
  for (const auto& [k, t] : ram_) again_.erase(k);
  joined_at_ = std::chrono::steady_clock::now();
  return again_.size();
}

std::vector<std::shared_ptr<const pl::Tile>> MapService::in_ram() const {
  const std::lock_guard lock(mutex_);
  std::vector<std::shared_ptr<const pl::Tile>> out;
  for (const auto& [k, t] : ram_) out.push_back(t);
  return out;
}

std::optional<pl::GeoFrame> MapService::origin() const {
  const std::lock_guard lock(mutex_);
  return store_ ? store_->info().origin : std::nullopt;
}

bool MapService::set_origin(const pl::GeoFrame& origin) {
  if (!store_ || config_.read_only) return false;
  const std::lock_guard one(save_mutex_);
  const std::lock_guard lock(mutex_);
  try {
    store_->set_origin(origin, true);
    return true;
  } catch (const std::exception& e) {
    ++stats_.save_errors;
    log_.error("map: placing the map on the Earth failed (kept for the next save): {}", e.what());
    return false;
  }
}

MapService::Stats MapService::stats() const {
  const std::lock_guard lock(mutex_);
  Stats s = stats_;
  s.tiles_pending = pending_.size();
  if (store_) {
    s.tiles_stored = store_->entries().size();
    s.disk_bytes = store_->disk_bytes();
  }
  return s;
}

}  // namespace pceslam::daemon
