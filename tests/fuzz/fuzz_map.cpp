// libFuzzer entry: what pceslam reads from disk. The first byte picks the reader, the rest is the
// file: a map tile (PCD, through PCL's reader and our checks), a sweep PCD of a folder drive, or
// a map index, as written (its seal checked) or sealed here so that the lines behind the seal are
// explored too (the seeds have every record, a pending one too), or the corrections file an index
// sealed here names with its checksum (a pending file is read by the same function). Any file
// must give its data or an exception naming what is wrong, never a crash.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <string>

#include "pceslam/drivers/sweep_source.hpp"
#include "pceslam/store/tile_store.hpp"

namespace fs = std::filesystem;
using namespace pceslam;

namespace {
const fs::path& scratch() {
  static const fs::path p = [] {
    fs::path d = fs::temp_directory_path() / ("pceslam-fuzz-map-" + std::to_string(::getpid()));
    fs::create_directories(d / "tiles");
    std::atexit([] { fs::remove_all(scratch()); });
    return d;
  }();
  return p;
}

void write(const fs::path& path, const std::uint8_t* data, std::size_t size, const std::string& tail = "") {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return;
  std::fwrite(data, 1, size, f);
  std::fwrite(tail.data(), 1, tail.size(), f);
  std::fclose(f);
}

void open_map(bool any_grid) {
  store::MapInfo expected;
  if (any_grid) expected.tile_m = 0.0;
  const store::TileStore store(scratch(), expected, false);
  for (const auto& [key, entry] : store.entries()) {
    (void)store.load(key);
    (void)pipeline::tiles_within(0.0, 0.0, 100.0, store.info().tile_m);
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::uint8_t which = data[0] % 5;
  ++data;
  --size;
  try {
    switch (which) {
      case 0: {  // a tile file
        const fs::path p = scratch() / "tiles" / "0_0_v1.pcd";
        write(p, data, size);
        (void)store::read_tile_pcd(p);
        break;
      }
      case 1: {  // a sweep of a PCD folder
        const fs::path p = scratch() / "sweep.pcd";
        write(p, data, size);
        (void)drivers::read_sweep_pcd(p, drivers::SweepFileConfig{}, 3);
        break;
      }
      case 2: {  // an index as it is on disk
        write(scratch() / store::TileStore::kIndexName, data, size);
        open_map(size % 2 == 0);
        break;
      }
      case 3: {  // an index body, sealed here
        const fs::path p = scratch() / store::TileStore::kIndexName;
        write(p, data, size);
        const std::string seal = "end " + store::sha256_file(p) + "\n";
        write(p, data, size, seal);
        open_map(size % 2 == 0);
        break;
      }
      case 4: {  // the corrections applied to a map (TileStore::correct), named by a sound index
        const fs::path c = scratch() / "corrections_v1.bin";
        write(c, data, size);
        const std::string body = "pceslam-map 1\ntile_m 50\nvoxel_m 0.5\nframe map\norigin none\nsweeps 10\ncorrection 1 corrections_v1.bin " +
                                 store::sha256_file(c) + "\n";
        const fs::path p = scratch() / store::TileStore::kIndexName;
        write(p, reinterpret_cast<const std::uint8_t*>(body.data()), body.size());
        const std::string seal = "end " + store::sha256_file(p) + "\n";
        write(p, reinterpret_cast<const std::uint8_t*>(body.data()), body.size(), seal);
        open_map(false);
        fs::remove(c);
        break;
      }
      default: break;
    }
  } catch (const std::runtime_error&) {
    // A refused file: what a reader must do with a bad one.
  }
  return 0;
}
