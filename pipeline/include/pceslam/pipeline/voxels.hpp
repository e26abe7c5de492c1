#pragma once
/// The voxel grid's keys and a set of them: the map's voxel filter (one point per voxel), the
/// sweep's source filter, and the map on disk when it is moved (store::TileStore::correct).
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace pceslam::pipeline {

/// The key of the voxel of edge `voxel_m` holding `p`: 21 bits per axis, +-1M voxels around the origin.
[[nodiscard]] std::uint64_t voxel_key(const Eigen::Vector3f& p, double voxel_m) noexcept;

/// A set of voxel keys (voxel_key(): 63 bits, never all ones): open addressing with linear
/// probing in one array, erase by backward shift (no tombstones). Instead of std::unordered_set
/// (a node per key) in the map's voxel filter and the sweep's source filter, it took the map
/// thread's work per sweep from 1.3 to 0.8 ms (BENCHMARK.md, the daemon section).
class VoxelKeySet {
 public:
  /// True if `key` was not in the set (and is now).
  bool insert(std::uint64_t key);
  /// True if `key` was in the set (and is no longer).
  bool erase(std::uint64_t key);
  [[nodiscard]] bool contains(std::uint64_t key) const;
  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  /// Room for `n` keys without growing.
  void reserve(std::size_t n);
  void clear();

 private:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};
  [[nodiscard]] std::size_t slot(std::uint64_t key) const noexcept {
    return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ULL) >> shift_);
  }
  void rehash(std::size_t slots);
  std::vector<std::uint64_t> slots_;
  std::size_t size_ = 0;
  int shift_ = 64;
};

}  // namespace pceslam::pipeline
