// The map service's publishing side: which tiles pceslam/map_tile writes and unregisters, and
// the stored ones written again for a subscriber that joined late.
#include "pceslam/daemon/map_service.hpp"

namespace pceslam::daemon {
namespace pl = pceslam::pipeline;

MapService::Publication MapService::take_for_publishing(std::size_t max_again) {
  Publication out;
  std::set<pl::TileKey> unregister;
  std::vector<store::TileEntry> to_load;  // stored tiles to write again, read without the lock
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
  std::vector<std::pair<store::TileEntry, std::string>> failed;
  for (const auto& e : to_load) {
    if (auto t = store_->load(e)) {
      out.write.push_back(std::make_shared<const pl::Tile>(std::move(t).value()));
      unregister.insert(e.key);
    } else {
      failed.emplace_back(e, t.error().what);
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

}  // namespace pceslam::daemon
