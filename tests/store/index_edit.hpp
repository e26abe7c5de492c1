#pragma once
// The store's tests: a map index edited and sealed again as the store seals it (the seal guards
// against damage, not against a writer: what the reader must refuse is what a sealed index says).
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "pceslam/store/tile_store.hpp"

namespace pceslam::test {

/// Replaces the first `old` in the index of the map in `dir` by `now` and seals it again.
inline void edit_index(const std::filesystem::path& dir, const std::string& old, const std::string& now) {
  std::ifstream in(dir / store::TileStore::kIndexName);
  std::stringstream text;
  text << in.rdbuf();
  const std::string all = text.str();
  std::string body = all.substr(0, all.rfind("end "));
  const auto at = body.find(old);
  REQUIRE(at != std::string::npos);
  body.replace(at, old.size(), now);
  const std::filesystem::path tmp = dir / "body.tmp";
  std::ofstream(tmp, std::ios::binary) << body;
  const std::string seal = store::sha256_file(tmp);
  std::filesystem::remove(tmp);
  std::ofstream(dir / store::TileStore::kIndexName, std::ios::binary | std::ios::trunc) << body << "end " << seal << "\n";
}

}  // namespace pceslam::test
