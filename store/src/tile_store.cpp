#include "pceslam/store/tile_store.hpp"

#include "pceslam/drivers/files.hpp"

#include <openssl/evp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <unordered_set>

namespace pceslam::store {
namespace fs = std::filesystem;
using pipeline::GeoFrame;
using pipeline::Tile;
using pipeline::TileKey;
using pipeline::tile_distance;
namespace {

constexpr const char* kMagic = "pceslam-map 1";
constexpr const char* kTileDir = "tiles";

std::string hex(const unsigned char* d, std::size_t n) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (std::size_t i = 0; i < n; ++i) {
    out += kHex[d[i] >> 4];
    out += kHex[d[i] & 15];
  }
  return out;
}

std::string sha256_bytes(const std::string& bytes) {
  std::array<unsigned char, EVP_MAX_MD_SIZE> md{};
  unsigned int len = 0;
  EVP_Digest(bytes.data(), bytes.size(), md.data(), &len, EVP_sha256(), nullptr);
  return hex(md.data(), len);
}

std::string tile_file_name(const TileKey& k, std::uint64_t version) {
  return std::string(kTileDir) + "/" + std::to_string(k.x) + "_" + std::to_string(k.y) + "_v" + std::to_string(version) + ".pcd";
}

[[noreturn]] void index_error(const fs::path& file, std::size_t line, const std::string& why) {
  throw std::runtime_error(file.string() + ":" + std::to_string(line) + ": " + why);
}

/// A finite number, the whole word; else an index error naming it.
double parse_number(const fs::path& file, std::size_t line, const std::string& word) {
  std::size_t used = 0;
  double v = 0.0;
  try {
    v = std::stod(word, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != word.size() || !std::isfinite(v)) index_error(file, line, "not a number: \"" + word + "\"");
  return v;
}

}  // namespace

std::string sha256_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path.string());
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr);
  std::vector<char> buf(1 << 16);
  while (in) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    EVP_DigestUpdate(ctx, buf.data(), static_cast<std::size_t>(in.gcount()));
  }
  std::array<unsigned char, EVP_MAX_MD_SIZE> md{};
  unsigned int len = 0;
  EVP_DigestFinal_ex(ctx, md.data(), &len);
  EVP_MD_CTX_free(ctx);
  return hex(md.data(), len);
}

TileStore::TileStore(fs::path dir, const MapInfo& expected, bool create) : dir_(std::move(dir)), info_(expected), writable_(create) {
  const fs::path index = dir_ / kIndexName;
  if (create) fs::create_directories(dir_ / kTileDir);
  std::ifstream in(index, std::ios::binary);
  if (in) {
    std::ostringstream bytes;
    bytes << in.rdbuf();
    const std::string all = bytes.str();
    // The last line seals the index: "end <SHA-256 of every byte before it>".
    const auto seal = all.rfind("end ");
    if (seal == std::string::npos || (seal > 0 && all[seal - 1] != '\n')) index_error(index, 1, "no end line: not a complete pceslam map index");
    std::string sum = all.substr(seal + 4);
    while (!sum.empty() && (sum.back() == '\n' || sum.back() == '\r')) sum.pop_back();
    const std::string body = all.substr(0, seal);
    const auto lines = static_cast<std::size_t>(std::count(body.begin(), body.end(), '\n')) + 1;
    if (sha256_bytes(body) != sum) index_error(index, lines, "checksum does not match the index: damaged");
    std::istringstream ls(body);
    std::string line;
    std::size_t n = 0;
    MapInfo found = info_;
    found.origin.reset();
    while (std::getline(ls, line)) {
      ++n;
      std::istringstream f(line);
      std::string word;
      f >> word;
      if (n == 1) {
        if (line != kMagic) index_error(index, n, "not a pceslam map index (expected \"" + std::string(kMagic) + "\")");
      } else if (word == "tile_m") {
        f >> found.tile_m;
      } else if (word == "voxel_m") {
        f >> found.voxel_m;
      } else if (word == "frame") {
        f >> found.frame;
      } else if (word == "origin") {
        // origin LAT LON ALT HEADING SIGMA COURSE|none [revision N SOURCE], or origin none
        std::string lat;
        f >> lat;
        if (lat != "none") {
          GeoFrame g;
          std::string course;
          g.lat_deg = parse_number(index, n, lat);
          f >> g.lon_deg >> g.alt_m >> g.heading_deg >> g.sigma_m >> course;
          if (!f.fail() && course != "none") g.course_to_sensor_yaw_deg = parse_number(index, n, course);
          found.origin = g;
          found.origin_revision = 1;
          found.origin_source = "fixes";
          std::string word2;
          if (f >> word2) {
            if (word2 != "revision" || !(f >> found.origin_revision >> found.origin_source)) index_error(index, n, "malformed origin line");
          }
        }
      } else if (word == "tile") {
        TileEntry e;
        f >> e.key.x >> e.key.y >> e.version >> e.points >> e.file >> e.sha256;
        if (!f || e.sha256.size() != 64) index_error(index, n, "malformed tile line");
        // The file is the one the key and version name, inside the map: an index that names
        // another path (../../etc/passwd) would have the store read it, and remove it when the
        // tile is replaced. The seal does not prevent that: anyone can seal an index.
        if (e.file != tile_file_name(e.key, e.version)) {
          index_error(index, n, "tile file \"" + e.file + "\" is not " + tile_file_name(e.key, e.version) + ", the name its key and version give");
        }
        entries_[e.key] = e;
      } else if (!word.empty()) {
        index_error(index, n, "unknown record \"" + word + "\"");
      }
      if (f.fail()) index_error(index, n, "malformed \"" + word + "\" line");
    }
    const bool any_grid = expected.tile_m <= 0.0;
    if (!any_grid && (std::abs(found.tile_m - expected.tile_m) > 1e-9 || std::abs(found.voxel_m - expected.voxel_m) > 1e-9)) {
      index_error(index, 2, "map has tile_m " + std::to_string(found.tile_m) + " and voxel_m " + std::to_string(found.voxel_m) +
                                ", configured " + std::to_string(expected.tile_m) + " and " + std::to_string(expected.voxel_m));
    }
    info_ = found;
    disk_bytes_ = all.size();
    for (auto& [k, e] : entries_) {
      std::error_code ec;
      const auto size = fs::file_size(dir_ / e.file, ec);
      e.bytes = ec ? 0 : size;
      disk_bytes_ += e.bytes;
    }
  } else if (fs::exists(index)) {
    throw std::runtime_error("cannot read " + index.string());
  }
  if (!writable_) return;
  // Tile files the index does not name: a crash after a tile's rename and before the index's.
  static const std::regex kOurs(R"(-?\d+_-?\d+_v\d+\.pcd(\.tmp)?)");
  std::unordered_set<std::string> named;
  for (const auto& kv : entries_) named.insert(kv.second.file);
  std::vector<fs::path> stale;
  for (const auto& de : fs::directory_iterator(dir_ / kTileDir)) {
    const std::string name = de.path().filename().string();
    if (!std::regex_match(name, kOurs)) continue;
    if (named.count(std::string(kTileDir) + "/" + name) == 0) stale.push_back(de.path());
  }
  for (const auto& p : stale) fs::remove(p);
  fs::remove(dir_ / (std::string(kIndexName) + ".tmp"));
  orphans_removed_ = stale.size();
}

drivers::Result<Tile, drivers::Error> TileStore::load(TileKey key) const {
  const auto it = entries_.find(key);
  if (it == entries_.end()) return drivers::Error{"not in the map"};
  return load(it->second);
}

drivers::Result<Tile, drivers::Error> TileStore::load(const TileEntry& e) const {
  const auto fail = [](std::string why) { return drivers::Error{std::move(why)}; };
  const TileKey key = e.key;
  const fs::path path = dir_ / e.file;
  try {
    if (sha256_file(path) != e.sha256) return fail(path.string() + ": checksum differs from the index (damaged or foreign)");
    Tile t = read_tile_pcd(path);
    if (t.size() != e.points) return fail(path.string() + ": " + std::to_string(t.size()) + " points, the index says " + std::to_string(e.points));
    const double slack = 1e-3;
    for (const auto& p : t.points) {
      if (tile_distance(key, info_.tile_m, p.x(), p.y()) > slack) return fail(path.string() + ": a point outside its tile (foreign file)");
    }
    t.key = key;
    t.version = e.version;
    return t;
  } catch (const std::exception& ex) {
    return fail(ex.what());
  }
}

std::vector<TileEntry> TileStore::write_files(const std::vector<std::shared_ptr<const Tile>>& tiles, std::exception_ptr* failure) const {
  if (!writable_) throw std::runtime_error(dir_.string() + ": the map is open read-only");
  std::vector<TileEntry> out;
  for (const auto& t : tiles) {
    if (!t) continue;
    const auto it = entries_.find(t->key);
    if (it != entries_.end() && it->second.version >= t->version) continue;
    TileEntry e;
    e.key = t->key;
    e.version = t->version;
    e.points = t->size();
    e.file = tile_file_name(t->key, t->version);
    const std::string bytes = tile_pcd_bytes(*t);
    try {
      drivers::write_file_atomic(dir_ / e.file, bytes, false);
    } catch (...) {
      if (failure != nullptr) {
        *failure = std::current_exception();
        break;
      }
      // No index names these files yet: removed, they leave the disk as it was.
      for (const auto& w : out) fs::remove(dir_ / w.file);
      throw;
    }
    e.sha256 = sha256_bytes(bytes);
    e.bytes = bytes.size();
    out.push_back(std::move(e));
  }
  // The new names durable before the index names them.
  if (!out.empty()) drivers::sync_directory(dir_ / kTileDir);
  return out;
}

void TileStore::commit(const std::vector<TileEntry>& written) {
  if (written.empty()) return;
  const auto entries_before = entries_;
  const auto bytes_before = disk_bytes_;
  std::vector<std::string> replaced;
  for (const auto& e : written) {
    auto& slot = entries_[e.key];
    if (!slot.file.empty() && slot.file != e.file) {
      replaced.push_back(slot.file);
      disk_bytes_ -= std::min(disk_bytes_, slot.bytes);
    }
    slot = e;
    disk_bytes_ += e.bytes;
  }
  try {
    write_index();
  } catch (...) {
    entries_ = entries_before;
    disk_bytes_ = bytes_before;
    for (const auto& e : written) fs::remove(dir_ / e.file);
    throw;
  }
  // Only now, with the index naming the new files, the old versions may go.
  for (const auto& f : replaced) fs::remove(dir_ / f);
  if (!replaced.empty()) drivers::sync_directory(dir_ / kTileDir);
}

std::size_t TileStore::save(const std::vector<std::shared_ptr<const Tile>>& tiles) {
  const auto written = write_files(tiles);
  commit(written);
  return written.size();
}

void TileStore::set_origin(const GeoFrame& origin, bool write_now, std::string_view source) {
  info_.origin = origin;
  ++info_.origin_revision;
  info_.origin_source = source;
  if (write_now && writable_) write_index();
}

void TileStore::write_index() {
  std::ostringstream o;
  o.precision(17);
  o << kMagic << "\n";
  o << "tile_m " << info_.tile_m << "\n";
  o << "voxel_m " << info_.voxel_m << "\n";
  o << "frame " << info_.frame << "\n";
  if (const auto& g = info_.origin) {
    o << "origin " << g->lat_deg << " " << g->lon_deg << " " << g->alt_m << " " << g->heading_deg << " " << g->sigma_m << " ";
    if (g->course_to_sensor_yaw_deg) {
      o << *g->course_to_sensor_yaw_deg;
    } else {
      o << "none";
    }
    // Since 2026-12-22; an index without it reads as revision 1 from the fixes.
    o << " revision " << info_.origin_revision << " " << (info_.origin_source.empty() ? "fixes" : info_.origin_source) << "\n";
  } else {
    o << "origin none\n";
  }
  for (const auto& [k, e] : entries_) {
    o << "tile " << k.x << " " << k.y << " " << e.version << " " << e.points << " " << e.file << " " << e.sha256 << "\n";
  }
  const std::string body = o.str();
  const std::string bytes = body + "end " + sha256_bytes(body) + "\n";
  const auto before = fs::exists(dir_ / kIndexName) ? fs::file_size(dir_ / kIndexName) : 0;
  drivers::write_file_atomic(dir_ / kIndexName, bytes);
  disk_bytes_ = disk_bytes_ - std::min<std::uint64_t>(disk_bytes_, before) + bytes.size();
}

}  // namespace pceslam::store
