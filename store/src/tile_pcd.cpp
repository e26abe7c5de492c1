// Tiles as PCD files through PCL's reader and writer.
#include <pcl/PCLPointCloud2.h>
#include <pcl/io/pcd_io.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "pceslam/drivers/files.hpp"
#include "pceslam/drivers/pcd.hpp"
#include "pceslam/store/tile_store.hpp"

namespace pceslam::store {
namespace fs = std::filesystem;
using drivers::find_pcd_field;
using pipeline::Tile;

std::string tile_pcd_bytes(const Tile& tile) {
  pcl::PCLPointCloud2 cloud;
  // The sweep field when the tile has its points' sweeps (a tile from the pipeline; not one
  // rebuilt from a DDS sample, which carries none).
  const bool sweeps = !tile.sweep.empty();
  const char* names[] = {"x", "y", "z", "intensity", "sweep"};
  for (std::uint32_t i = 0; i < (sweeps ? 5U : 4U); ++i) {
    pcl::PCLPointField f;
    f.name = names[i];
    f.offset = 4 * i;
    f.datatype = i < 4 ? pcl::PCLPointField::FLOAT32 : pcl::PCLPointField::UINT32;
    f.count = 1;
    cloud.fields.push_back(f);
  }
  cloud.point_step = sweeps ? 20 : 16;
  cloud.height = 1;
  cloud.width = static_cast<std::uint32_t>(tile.size());
  cloud.row_step = cloud.point_step * cloud.width;
  cloud.is_dense = true;
  cloud.data.resize(static_cast<std::size_t>(cloud.row_step));
  std::uint8_t* dst = cloud.data.data();
  for (std::size_t i = 0; i < tile.size(); ++i) {
    const float v[4] = {tile.points[i].x(), tile.points[i].y(), tile.points[i].z(),
                        i < tile.intensity.size() ? static_cast<float>(tile.intensity[i]) : 0.0F};
    const std::uint32_t sweep = i < tile.sweep.size() ? tile.sweep[i] : pipeline::kNoSweep;
    std::memcpy(dst, v, sizeof v);
    if (sweeps) std::memcpy(dst + 16, &sweep, 4);
    dst += cloud.point_step;
  }
  return drivers::pcd_binary_bytes(cloud);
}

void write_tile_pcd(const fs::path& path, const Tile& tile) { drivers::write_file_atomic(path, tile_pcd_bytes(tile)); }

Tile read_tile_pcd(const fs::path& path) {
  if (!fs::is_regular_file(path)) throw std::runtime_error(path.string() + ": no such file");
  const pcl::PCLPointCloud2 cloud = drivers::read_pcd(path);
  const pcl::PCLPointField* f[4] = {find_pcd_field(cloud, "x"), find_pcd_field(cloud, "y"), find_pcd_field(cloud, "z"), find_pcd_field(cloud, "intensity")};
  for (int i = 0; i < 3; ++i) {
    if (f[i] == nullptr || f[i]->datatype != pcl::PCLPointField::FLOAT32) {
      throw std::runtime_error(path.string() + ": needs float32 fields x, y and z");
    }
  }
  if (f[3] != nullptr && f[3]->datatype != pcl::PCLPointField::FLOAT32) f[3] = nullptr;
  // The sweep that added each point: since 2026-12-25 (a tile from before has none).
  const pcl::PCLPointField* sweep = find_pcd_field(cloud, "sweep");
  if (sweep != nullptr && sweep->datatype != pcl::PCLPointField::UINT32) sweep = nullptr;
  const std::size_t n = static_cast<std::size_t>(cloud.width) * cloud.height;
  Tile t;
  t.points.reserve(n);
  t.intensity.reserve(n);
  t.sweep.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t* p = cloud.data.data() + i * cloud.point_step;
    float v[4] = {0, 0, 0, 0};
    for (int k = 0; k < 4; ++k) {
      if (f[k] != nullptr) std::memcpy(&v[k], p + f[k]->offset, 4);
    }
    if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2])) {
      throw std::runtime_error(path.string() + ": point " + std::to_string(i) + " is not finite");
    }
    t.points.emplace_back(v[0], v[1], v[2]);
    t.intensity.push_back(static_cast<std::uint8_t>(std::lround(std::clamp(std::isfinite(v[3]) ? v[3] : 0.0F, 0.0F, 255.0F))));
    std::uint32_t s = pipeline::kNoSweep;
    if (sweep != nullptr) std::memcpy(&s, p + sweep->offset, 4);
    t.sweep.push_back(s);
  }
  return t;
}

}  // namespace pceslam::store
