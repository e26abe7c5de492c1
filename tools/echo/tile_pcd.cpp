#include "tile_pcd.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "pceslam/pipeline/tiles.hpp"
#include "pceslam/store/tile_store.hpp"

namespace pceslam::echo {
namespace fs = std::filesystem;

fs::path tile_pcd_path(const fs::path& dir, const transport::MapTileSample& tile) {
  return dir / ("tile_" + std::to_string(tile.x) + "_" + std::to_string(tile.y) + ".pcd");
}

fs::path write_tile_pcd(const fs::path& dir, const transport::MapTileSample& tile) {
  if (std::abs(tile.quantum_m - pipeline::kTileQuantum_m) > 1e-12) {
    throw std::runtime_error("tile (" + std::to_string(tile.x) + ", " + std::to_string(tile.y) + "): quantum " +
                             std::to_string(tile.quantum_m) + " m, this build reads " + std::to_string(pipeline::kTileQuantum_m) + " m");
  }
  // The pipeline's own reading of its quantised tiles, and the store's PCD writer (temporary file, rename).
  pipeline::QuantisedTile q;
  q.key = {tile.x, tile.y};
  q.version = tile.version;
  q.tile_m = tile.tile_m;
  q.z_base = tile.z_base;
  q.xyz = tile.xyz;
  q.intensity = tile.intensity;
  const fs::path path = tile_pcd_path(dir, tile);
  store::write_tile_pcd(path, pipeline::dequantise(q));
  return path;
}

}  // namespace pceslam::echo
