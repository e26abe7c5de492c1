#include "pceslam/pipeline/place_descriptor.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <nanoflann.hpp>

namespace pceslam::pipeline {

ScanContext::ScanContext(const std::vector<Eigen::Vector3f>& points, const ScanContextConfig& config) {
  const auto rings = static_cast<Eigen::Index>(std::max<std::size_t>(config.rings, 1));
  const auto sectors = static_cast<Eigen::Index>(std::max<std::size_t>(config.sectors, 1));
  grid_ = Eigen::MatrixXf::Zero(rings, sectors);
  const double ring_m = config.max_range_m / static_cast<double>(rings);
  const double sector_rad = 2.0 * M_PI / static_cast<double>(sectors);
  for (const Eigen::Vector3f& p : points) {
    if (!p.allFinite()) continue;
    const double r = std::hypot(static_cast<double>(p.x()), static_cast<double>(p.y()));
    if (r >= config.max_range_m || r < 1e-6) continue;
    double azimuth = std::atan2(static_cast<double>(p.y()), static_cast<double>(p.x()));
    if (azimuth < 0.0) azimuth += 2.0 * M_PI;
    const auto i = std::min<Eigen::Index>(static_cast<Eigen::Index>(r / ring_m), rings - 1);
    const auto j = std::min<Eigen::Index>(static_cast<Eigen::Index>(azimuth / sector_rad), sectors - 1);
    // At least 1 cm: a cell with a point (the ground included, whose height is about 0 either
    // side) is never taken for an empty one.
    const float h = std::max(0.01F, static_cast<float>(static_cast<double>(p.z()) + config.sensor_height_m));
    grid_(i, j) = std::max(grid_(i, j), h);
  }
  ring_key_ = grid_.rowwise().mean();
  sector_key_ = grid_.colwise().mean().transpose();
}

ScanContextMatch compare(const ScanContext& a, const ScanContext& b) {
  ScanContextMatch best;
  const Eigen::MatrixXf& A = a.grid();
  const Eigen::MatrixXf& B = b.grid();
  if (A.size() == 0 || A.rows() != B.rows() || A.cols() != B.cols()) return best;
  const Eigen::Index sectors = A.cols();
  const Eigen::VectorXf na = A.colwise().norm().transpose(), nb = B.colwise().norm().transpose();
  for (Eigen::Index s = 0; s < sectors; ++s) {
    double sum = 0.0;
    Eigen::Index used = 0;
    for (Eigen::Index j = 0; j < sectors; ++j) {
      const Eigen::Index k = (j + s) % sectors;
      if (na(j) <= 0.0F || nb(k) <= 0.0F) continue;
      sum += 1.0 - static_cast<double>(A.col(j).dot(B.col(k)) / (na(j) * nb(k)));
      ++used;
    }
    if (used == 0) continue;
    const double d = sum / static_cast<double>(used);
    if (d < best.distance) {
      best.distance = d;
      best.shift = static_cast<int>(s);
    }
  }
  return best;
}

double match_yaw_rad(const ScanContextMatch& m, std::size_t sectors) {
  const double yaw = -static_cast<double>(m.shift) * 2.0 * M_PI / static_cast<double>(std::max<std::size_t>(sectors, 1));
  return std::remainder(yaw, 2.0 * M_PI);
}

namespace {

/// nanoflann's view of the entries' ring keys.
struct RingKeys {
  std::vector<Eigen::VectorXf> keys;
  [[nodiscard]] std::size_t kdtree_get_point_count() const { return keys.size(); }
  [[nodiscard]] float kdtree_get_pt(std::size_t i, std::size_t d) const { return keys[i](static_cast<Eigen::Index>(d)); }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
};

using KeyTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, RingKeys>, RingKeys, -1, std::uint32_t>;

}  // namespace

struct PlaceIndex::Tree {
  RingKeys keys;
  std::unique_ptr<KeyTree> index;
};

PlaceIndex::PlaceIndex(std::size_t rebuild_every) : rebuild_every_(std::max<std::size_t>(rebuild_every, 1)) {}
PlaceIndex::~PlaceIndex() = default;

void PlaceIndex::add(std::size_t id, ScanContext descriptor) {
  entries_.push_back({id, std::move(descriptor)});
  if (entries_.size() - tree_size_ >= rebuild_every_) build();
}

void PlaceIndex::forget_oldest(std::size_t n) {
  n = std::min(n, entries_.size());
  if (n == 0) return;
  entries_.erase(entries_.begin(), entries_.begin() + static_cast<std::ptrdiff_t>(n));
  build();
}

void PlaceIndex::build() {
  tree_.reset();
  tree_size_ = 0;
  if (entries_.empty()) return;
  auto tree = std::make_unique<Tree>();
  tree->keys.keys.reserve(entries_.size());
  for (const Entry& e : entries_) tree->keys.keys.push_back(e.descriptor.ring_key());
  const auto dim = static_cast<int>(entries_.front().descriptor.ring_key().size());
  tree->index = std::make_unique<KeyTree>(dim, tree->keys, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  tree->index->buildIndex();
  tree_ = std::move(tree);
  tree_size_ = entries_.size();
}

std::optional<PlaceIndex::Candidate> PlaceIndex::query(const ScanContext& descriptor, std::size_t exclude_last, std::size_t k,
                                                       double max_distance) const {
  if (entries_.size() <= exclude_last || k == 0) return std::nullopt;
  const std::size_t searchable = entries_.size() - exclude_last;
  // The nearest ring keys: from the tree (its entries that are old enough), and those added
  // since it was built one by one.
  std::vector<std::pair<float, std::size_t>> near;
  const Eigen::VectorXf& key = descriptor.ring_key();
  if (tree_ && tree_size_ > 0) {
    const std::size_t want = std::min(tree_size_, k + exclude_last);
    std::vector<std::uint32_t> idx(want);
    std::vector<float> dist(want);
    nanoflann::KNNResultSet<float, std::uint32_t> result(want);
    result.init(idx.data(), dist.data());
    tree_->index->findNeighbors(result, key.data(), nanoflann::SearchParams(32, 0.0F, true));
    for (std::size_t i = 0; i < result.size(); ++i) {
      if (idx[i] < searchable) near.emplace_back(dist[i], idx[i]);
    }
  }
  for (std::size_t i = tree_size_; i < searchable; ++i) near.emplace_back((entries_[i].descriptor.ring_key() - key).squaredNorm(), i);
  std::sort(near.begin(), near.end());
  if (near.size() > k) near.resize(k);
  std::optional<Candidate> best;
  for (const auto& [d2, i] : near) {
    const ScanContextMatch m = compare(descriptor, entries_[i].descriptor);
    if (m.distance < max_distance && (!best || m.distance < best->match.distance)) best = Candidate{entries_[i].id, m};
  }
  return best;
}

}  // namespace pceslam::pipeline
