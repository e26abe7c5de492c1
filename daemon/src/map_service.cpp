#include "pceslam/daemon/map_service.hpp"

#include <chrono>
#include <system_error>

#include "pceslam/drivers/files.hpp"

namespace pceslam::daemon {
namespace pl = pceslam::pipeline;

MapService::MapService(MapServiceConfig config, spdlog::logger& log) : config_(std::move(config)), log_(log) {
  if (!config_.directory.empty()) {
    if (config_.read_only && !std::filesystem::exists(config_.directory / store::TileStore::kIndexName)) {
      throw std::runtime_error(config_.directory.string() + ": no map to localise in (no " + store::TileStore::kIndexName + ")");
    }
    store_ = std::make_unique<store::TileStore>(config_.directory, config_.info, !config_.read_only);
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
  if (store_ && !config_.read_only) {
    save_now();
    const std::lock_guard lock(mutex_);
    if (!pending_.empty()) {
      log_.error("map: {} changed tiles could not be saved to {} before stopping ({}): they are lost", pending_.size(),
                 config_.directory.string(), stats_.not_saving);
    }
    if (!keyframes_waiting_.empty()) {
      log_.error("map: {} keyframes could not be stored with the map in {} before stopping ({}): a continued run closes no loop against them",
                 keyframes_waiting_.size(), config_.directory.string(), stats_.not_saving);
    }
  }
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
    auto t = store_->load(key);
    if (!t) {
      mark_damaged(key, t.error().what);
      return std::nullopt;
    }
    tile = std::make_shared<const pl::Tile>(std::move(t).value());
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

namespace {

/// What the file system says of its free space, for the log: "12 kB free of 2048 kB".
std::string free_space(const std::filesystem::path& dir) {
  std::error_code ec;
  const auto sp = std::filesystem::space(dir, ec);
  if (ec) return "free space unknown: " + ec.message();
  return std::to_string(sp.available / 1024) + " kB free of " + std::to_string(sp.capacity / 1024) + " kB";
}

}  // namespace

void MapService::save_pending(bool last) {
  const std::lock_guard one(save_mutex_);
  std::vector<std::shared_ptr<const pl::Tile>> batch;
  std::function<std::vector<pl::KeptKeyframe>()> keyframes;
  {
    const std::lock_guard lock(mutex_);
    for (const auto& [k, t] : pending_) batch.push_back(t);
    keyframes = keyframe_source_;
  }
  if (keyframes) {
    auto more = keyframes();
    keyframes_waiting_.insert(keyframes_waiting_.end(), std::make_move_iterator(more.begin()), std::make_move_iterator(more.end()));
    // While the saves fail (a full disk), at most kKeyframesWaiting wait: the oldest go first.
    if (keyframes_waiting_.size() > kKeyframesWaiting) {
      const std::size_t drop = keyframes_waiting_.size() - kKeyframesWaiting;
      keyframes_waiting_.erase(keyframes_waiting_.begin(), keyframes_waiting_.begin() + static_cast<std::ptrdiff_t>(drop));
      const std::lock_guard lock(mutex_);
      stats_.keyframes_dropped += drop;
    }
  }
  // A commit that fails after its index was renamed has named the chunk all the same.
  const std::size_t chunks_before = store_->keyframe_chunks();
  std::size_t written = 0;
  try {
    // The files without the lock (the map thread may load meanwhile), the index with it. A
    // write that fails stops the writing; what was written before it is committed.
    std::exception_ptr failure;
    const auto files = store_->write_files(batch, &failure);
    // The back end's estimate, when it has a new one to keep: asked and its file written without
    // the lock (it copies the sweeps' times and looks each up), named with the tiles.
    std::function<std::optional<store::PendingCorrection>()> source;
    {
      const std::lock_guard lock(mutex_);
      source = keep_source_;
    }
    std::optional<store::TileStore::PendingFile> kept;
    if (source && !failure) {
      try {
        if (const auto estimate = source()) kept = store_->write_pending_file(estimate->target, estimate->origin);
      } catch (...) {
        failure = std::current_exception();  // the tiles written are committed all the same
      }
    }
    // The keyframes, a chunk of them at a time (the last save: all that are left); kept for the
    // next save when they cannot be written.
    std::optional<store::TileStore::KeyframesFile> chunk;
    if (!failure && !keyframes_waiting_.empty() && (last || keyframes_waiting_.size() >= kKeyframesPerChunk)) {
      try {
        chunk = store_->write_keyframes_file(keyframes_waiting_);
      } catch (...) {
        failure = std::current_exception();
      }
    }
    {
      const std::lock_guard lock(mutex_);
      store_->note_sweeps(sweeps_);
      store_->commit(files, {}, kept ? &*kept : nullptr, chunk ? &*chunk : nullptr);
      if (chunk) {
        stats_.keyframes_stored += chunk->count;
        keyframes_waiting_.clear();
      }
      for (const auto& f : files) {
        const auto it = pending_.find(f.key);
        if (it != pending_.end() && it->second->version <= f.version) pending_.erase(it);
      }
      stats_.tiles_written += files.size();
      written = files.size();
      if (kept) ++stats_.corrections_kept;
    }
    if (failure) std::rethrow_exception(failure);
  } catch (const std::exception& e) {
    const auto* sys = dynamic_cast<const std::system_error*>(&e);
    const bool full = sys != nullptr && drivers::is_disk_full(sys->code());
    const std::lock_guard lock(mutex_);
    if (store_->keyframe_chunks() > chunks_before) keyframes_waiting_.clear();
    ++stats_.save_errors;
    const std::string why = full ? "no space left on the disk" : e.what();
    const auto now = std::chrono::steady_clock::now();
    if (failed_in_row_++ == 0) failing_since_ = now;
    // Logged when the saves start failing or fail for another reason; while a nearly full disk
    // lets some saves through and stops others, at most once every kLogAgain.
    if (why != logged_failure_ || now - logged_at_ >= kLogAgain) {
      logged_failure_ = why;
      logged_at_ = now;
      told_failing_ = true;
      log_.error("map: not saved to {}: {}; {} of {} tiles saved, {} kept in RAM and tried again with back-off (now {})",
                 config_.directory.string(), e.what(), written, batch.size(), pending_.size(), free_space(config_.directory));
    }
    stats_.not_saving = why;
    next_save_ = std::chrono::steady_clock::now() + next_wait();
    return;
  }
  const std::lock_guard lock(mutex_);
  if (!batch.empty()) ++stats_.saves;
  if (failed_in_row_ > 0 && told_failing_) {
    told_failing_ = false;
    const double for_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - failing_since_).count();
    log_.info("map: saving to {} again ({} tiles written; {} tries had failed over {:.0f} s; {})", config_.directory.string(), written,
              failed_in_row_, for_s, free_space(config_.directory));
  }
  failed_in_row_ = 0;
  stats_.not_saving.clear();
  next_save_ = std::chrono::steady_clock::now() + next_wait();
}

std::chrono::milliseconds MapService::next_wait() const {
  const auto period = std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::duration<double>(config_.save_period_s));
  if (failed_in_row_ == 0) return period;
  const auto cap = std::max(period, std::min<std::chrono::milliseconds>(kMaxBackoff, period * 16));
  const auto shift = std::min<std::uint64_t>(failed_in_row_ - 1, 20);
  return std::min(cap, period * (std::int64_t{1} << shift));
}

void MapService::save_now() {
  if (store_ && !config_.read_only) save_pending(true);
}

void MapService::writer(std::stop_token stop) {
  {
    const std::lock_guard lock(mutex_);
    next_save_ = std::chrono::steady_clock::now() + next_wait();
  }
  while (!stop.stop_requested()) {
    {
      std::unique_lock lock(mutex_);
      const auto until = next_save_;
      cv_.wait_until(lock, stop, until, [] { return false; });
    }
    if (stop.stop_requested()) break;
    save_pending();
  }
}

void MapService::mark_damaged(pl::TileKey key, const std::string& why) {
  damaged_.insert(key);
  ++stats_.tiles_damaged;
  log_.error("map: tile ({}, {}) skipped: {}", key.x, key.y, why);
}

std::optional<pl::GeoFrame> MapService::origin() const {
  const std::lock_guard lock(mutex_);
  return store_ ? store_->info().origin : std::nullopt;
}

drivers::Result<std::uint64_t, drivers::Error> MapService::set_origin(const pl::GeoFrame& origin, std::string_view source) {
  if (!store_ || config_.read_only) return drivers::Error{store_ ? "the map is read-only" : "the map is in RAM only"};
  const std::lock_guard one(save_mutex_);
  const std::lock_guard lock(mutex_);
  try {
    store_->set_origin(origin, true, source);
    return store_->info().origin_revision;
  } catch (const std::exception& e) {
    ++stats_.save_errors;
    return drivers::Error{e.what()};
  }
}

void MapService::note_sweeps(std::uint32_t count) {
  const std::lock_guard lock(mutex_);
  sweeps_ = std::max(sweeps_, count);
}

drivers::Result<store::CorrectionReport, drivers::Error> MapService::correct(const store::SweepCorrections& target,
                                                                              const std::optional<pl::GeoFrame>& origin,
                                                                              const std::function<void(std::size_t, std::size_t)>& progress) {
  if (!store_ || config_.read_only) return drivers::Error{store_ ? "the map is read-only" : "the map is in RAM only"};
  const std::lock_guard one(save_mutex_);
  const std::lock_guard lock(mutex_);
  if (!pending_.empty()) return drivers::Error{std::to_string(pending_.size()) + " changed tiles are not saved yet"};
  try {
    store_->note_sweeps(sweeps_);
    auto report = store_->correct(target, origin, progress);
    config_.info = store_->info();
    return report;
  } catch (const std::exception& e) {
    ++stats_.save_errors;
    return drivers::Error{e.what()};
  }
}

void MapService::keep_corrections_from(std::function<std::optional<store::PendingCorrection>()> source) {
  const std::lock_guard lock(mutex_);
  keep_source_ = std::move(source);
}

void MapService::keep_keyframes_from(std::function<std::vector<pl::KeptKeyframe>()> source) {
  const std::lock_guard lock(mutex_);
  keyframe_source_ = std::move(source);
}

std::vector<pl::KeptKeyframe> MapService::stored_keyframes() const {
  const std::lock_guard lock(mutex_);
  if (!store_ || store_->keyframe_count() == 0) return {};
  std::vector<std::string> damaged;
  auto out = store_->keyframes(&damaged);
  for (const auto& why : damaged) log_.warn("map: keyframes stored with it cannot be read, so this run closes no loop against them: {}", why);
  return out;
}

std::optional<store::PendingCorrection> MapService::pending() const {
  const std::lock_guard lock(mutex_);
  return store_ ? store_->pending() : std::nullopt;
}

std::string MapService::pending_error() const {
  const std::lock_guard lock(mutex_);
  return store_ ? store_->pending_error() : std::string();
}

drivers::Result<std::optional<store::CorrectionReport>, drivers::Error> MapService::apply_pending(
    const std::function<void(std::size_t, std::size_t)>& progress) {
  if (!store_ || config_.read_only) return std::optional<store::CorrectionReport>{};
  const std::lock_guard one(save_mutex_);
  const std::lock_guard lock(mutex_);
  if (!store_->pending()) return std::optional<store::CorrectionReport>{};
  try {
    auto report = store_->apply_pending(progress);
    config_.info = store_->info();
    return report;
  } catch (const std::exception& e) {
    ++stats_.save_errors;
    std::string why = e.what();
    try {
      store_->drop_pending();
    } catch (const std::exception& d) {
      why += "; and it could not be dropped: " + std::string(d.what());
    }
    return drivers::Error{why};
  }
}

MapService::Stats MapService::stats() const {
  const std::lock_guard lock(mutex_);
  Stats s = stats_;
  s.tiles_pending = pending_.size();
  if (!s.not_saving.empty()) {
    s.retry_in_s = std::max(0.0, std::chrono::duration<double>(next_save_ - std::chrono::steady_clock::now()).count());
  }
  if (store_) {
    s.tiles_stored = store_->entries().size();
    s.disk_bytes = store_->disk_bytes();
  }
  return s;
}

}  // namespace pceslam::daemon
