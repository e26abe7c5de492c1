#pragma once
// pceslam-echo --pcd: each received map tile as a binary PCD file of its own, in world metres.
#include <filesystem>

#include "pceslam/transport/dds.hpp"

namespace pceslam::echo {

/// dir/tile_<x>_<y>.pcd: one file per tile key, so a tile's newer version replaces the older.
std::filesystem::path tile_pcd_path(const std::filesystem::path& dir, const transport::MapTileSample& tile);

/// Writes the tile to tile_pcd_path(dir, tile) as a binary PCD with fields x y z intensity
/// (float32), its points de-quantised to world metres in the map frame as pipeline::dequantise()
/// does. Written to a temporary name and renamed, so that a reader never sees half a file.
/// Returns the path; throws std::runtime_error naming it (or a quantum this build cannot read).
std::filesystem::path write_tile_pcd(const std::filesystem::path& dir, const transport::MapTileSample& tile);

}  // namespace pceslam::echo
