#pragma once
/// Place recognition for loop closure: Scan Context (Kim and Kim, IROS 2018), the descriptor
/// SC-LeGO-LOAM and LIO-SAM use on 16-beam sensors. A sweep's points become a polar grid around
/// the sensor (rings by range, sectors by azimuth), each cell the highest point in it; a revisit
/// from another heading is the same grid turned by whole sectors. Candidates come from a KD-tree
/// over the rings' mean heights (the ring key, independent of the heading), then the grids are
/// compared at every turn. The math alone: what is a keyframe, and what verifies a candidate, is
/// the back end's.

#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

namespace pceslam::pipeline {

struct ScanContextConfig {
  std::size_t rings = 20;        ///< range bins over max_range_m
  std::size_t sectors = 60;      ///< azimuth bins (6 degrees each)
  double max_range_m = 80.0;     ///< points farther (horizontally) are left out
  /// Added to every point's height, so that the ground around a sensor mounted this high is
  /// about 0 and a cell of ground differs from an empty one (0) only a little.
  double sensor_height_m = 2.0;
};

/// One sweep's grid: cell (ring, sector) the height of its highest point above the ground, at
/// least 0.01 m (0: no point).
class ScanContext {
 public:
  ScanContext() = default;
  /// `points` in the sensor frame, z up.
  ScanContext(const std::vector<Eigen::Vector3f>& points, const ScanContextConfig& config);

  [[nodiscard]] const Eigen::MatrixXf& grid() const noexcept { return grid_; }
  /// Per ring, its mean height over the sectors: the same from any heading. (The share of cells
  /// with a point tells places apart less: the ground fills the near rings of every place.)
  [[nodiscard]] const Eigen::VectorXf& ring_key() const noexcept { return ring_key_; }
  /// Per sector, its mean over the rings: turns with the heading (a first guess of the turn).
  [[nodiscard]] const Eigen::VectorXf& sector_key() const noexcept { return sector_key_; }
  /// The RAM its grid and keys take.
  [[nodiscard]] std::size_t bytes() const noexcept {
    return static_cast<std::size_t>(grid_.size() + ring_key_.size() + sector_key_.size()) * sizeof(float);
  }

 private:
  Eigen::MatrixXf grid_;  ///< rings x sectors
  Eigen::VectorXf ring_key_, sector_key_;
};

/// How far two grids are, at the turn that brings them closest.
struct ScanContextMatch {
  double distance = 1.0;  ///< mean over the sectors both see of 1 - cos(columns): 0 the same, 1 nothing alike
  /// `b` turned by this many sectors (its sector j + shift against `a`'s sector j) matches `a`:
  /// the sensor of `b` is turned by -shift x 360 / sectors degrees about z against `a`'s.
  int shift = 0;
};

/// The distance at every turn (a sector's column against the other's, cosine over the rings,
/// columns empty in either left out); the least.
[[nodiscard]] ScanContextMatch compare(const ScanContext& a, const ScanContext& b);

/// The yaw (rad, about z) that takes `b`'s sensor frame to `a`'s for a match's shift: the
/// initial guess of the turn between the two keyframes for their registration.
[[nodiscard]] double match_yaw_rad(const ScanContextMatch& m, std::size_t sectors);

/// The keyframes' descriptors, searched by ring key in a KD-tree (rebuilt every `rebuild_every`
/// additions; those since are compared one by one), so that a query costs a tree search and a
/// few grid comparisons, not one per past keyframe.
class PlaceIndex {
 public:
  explicit PlaceIndex(std::size_t rebuild_every = 50);
  ~PlaceIndex();
  PlaceIndex(const PlaceIndex&) = delete;
  PlaceIndex& operator=(const PlaceIndex&) = delete;

  /// Adds keyframe `id`'s descriptor; ids are the caller's.
  void add(std::size_t id, ScanContext descriptor);
  /// Drops the `n` oldest descriptors (the tree is built again over the others).
  void forget_oldest(std::size_t n);
  [[nodiscard]] std::size_t size() const noexcept { return entries_.size(); }

  struct Candidate {
    std::size_t id = 0;
    ScanContextMatch match;
  };
  /// The `k` nearest ring keys among the keyframes except the last `exclude_last` added (the
  /// ones just driven past), compared at every turn; the best under `max_distance`, if any.
  [[nodiscard]] std::optional<Candidate> query(const ScanContext& descriptor, std::size_t exclude_last, std::size_t k,
                                               double max_distance) const;

 private:
  struct Entry {
    std::size_t id;
    ScanContext descriptor;
  };
  struct Tree;
  void build();  ///< the tree over every entry
  std::vector<Entry> entries_;
  std::unique_ptr<Tree> tree_;  ///< over entries_[0, tree_size_)
  std::size_t tree_size_ = 0;
  std::size_t rebuild_every_;
};

}  // namespace pceslam::pipeline
