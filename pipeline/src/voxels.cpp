#include "pceslam/pipeline/voxels.hpp"

#include <algorithm>
#include <bit>
#include <cmath>

namespace pceslam::pipeline {

std::uint64_t voxel_key(const Eigen::Vector3f& p, double voxel_m) noexcept {
  auto q = [&](float v) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(static_cast<double>(v) / voxel_m)) + (1 << 20)) & 0x1FFFFFU;
  };
  return (q(p.x()) << 42) | (q(p.y()) << 21) | q(p.z());
}

bool VoxelKeySet::insert(std::uint64_t key) {
  // At most half full: short probe sequences.
  if (2 * (size_ + 1) > slots_.size()) rehash(std::max<std::size_t>(64, 2 * slots_.size()));
  const std::size_t mask = slots_.size() - 1;
  for (std::size_t i = slot(key);; i = (i + 1) & mask) {
    if (slots_[i] == key) return false;
    if (slots_[i] == kEmpty) {
      slots_[i] = key;
      ++size_;
      return true;
    }
  }
}

bool VoxelKeySet::contains(std::uint64_t key) const {
  if (slots_.empty()) return false;
  const std::size_t mask = slots_.size() - 1;
  for (std::size_t i = slot(key);; i = (i + 1) & mask) {
    if (slots_[i] == key) return true;
    if (slots_[i] == kEmpty) return false;
  }
}

bool VoxelKeySet::erase(std::uint64_t key) {
  if (slots_.empty()) return false;
  const std::size_t mask = slots_.size() - 1;
  std::size_t hole = slot(key);
  for (;; hole = (hole + 1) & mask) {
    if (slots_[hole] == kEmpty) return false;
    if (slots_[hole] == key) break;
  }
  // Backward shift: a later key of the same run moves into the hole when its home slot is not
  // in the (cyclic) stretch after the hole up to it, so that every key stays reachable from home.
  for (std::size_t j = (hole + 1) & mask; slots_[j] != kEmpty; j = (j + 1) & mask) {
    const std::size_t home = slot(slots_[j]);
    const bool stays = hole < j ? (home > hole && home <= j) : (home > hole || home <= j);
    if (stays) continue;
    slots_[hole] = slots_[j];
    hole = j;
  }
  slots_[hole] = kEmpty;
  --size_;
  return true;
}

void VoxelKeySet::reserve(std::size_t n) {
  std::size_t want = 64;
  while (want < 2 * n) want *= 2;
  if (want > slots_.size()) rehash(want);
}

void VoxelKeySet::clear() {
  std::fill(slots_.begin(), slots_.end(), kEmpty);
  size_ = 0;
}

void VoxelKeySet::rehash(std::size_t slots) {
  std::vector<std::uint64_t> old(slots, kEmpty);
  old.swap(slots_);
  shift_ = 64 - std::countr_zero(slots);
  size_ = 0;
  for (const std::uint64_t k : old) {
    if (k != kEmpty) insert(k);
  }
}

}  // namespace pceslam::pipeline
