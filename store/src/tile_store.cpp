#include "pceslam/store/tile_store.hpp"

#include "pceslam/drivers/files.hpp"
#include "pceslam/pipeline/voxels.hpp"
#include "pceslam/settings/table.hpp"

#include <openssl/evp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <set>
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
constexpr const char* kCorrectionsMagic = "pceslam-corrections 1";
constexpr const char* kKeyframesMagic = "pceslam-keyframes 1";
/// A keyframe holds at most this many points (a VLP-16 sweep voxel-filtered holds some 10^4).
constexpr std::uint64_t kMaxKeyframePoints = 1'000'000;
/// A point that a correction moves less than this stays where it is.
constexpr double kStill_m = 1e-3;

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

/// A whole number from 0 to `max` (settings::parse_integer, the configuration's own rule); else an
/// index error naming it.
std::uint64_t parse_count(const fs::path& file, std::size_t line, const std::string& word, std::uint64_t max) {
  try {
    return settings::parse_integer<std::uint64_t>(word, 0, max);
  } catch (const std::invalid_argument& e) {
    index_error(file, line, "\"" + word + "\": " + e.what());
  }
}

/// A pose as x y z qw qx qy qz (float64), the corrections file's record.
void append_pose(std::string& bytes, const pipeline::Pose& T) {
  const Eigen::Quaterniond q(T.linear());
  const double v[7] = {T.translation().x(), T.translation().y(), T.translation().z(), q.w(), q.x(), q.y(), q.z()};
  bytes.append(reinterpret_cast<const char*>(v), sizeof v);
}

/// The pose of a record append_pose() wrote, if it is finite and a rotation.
std::optional<pipeline::Pose> pose_of(const double (&v)[7]) {
  if (!std::all_of(std::begin(v), std::end(v), [](double x) { return std::isfinite(x); }) || std::abs(v[3]) + std::abs(v[4]) + std::abs(v[5]) + std::abs(v[6]) < 0.5) {
    return std::nullopt;
  }
  pipeline::Pose T = pipeline::Pose::Identity();
  T.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
  T.linear() = Eigen::Quaterniond(v[3], v[4], v[5], v[6]).normalized().toRotationMatrix();
  return T;
}

/// A corrections file's bytes: "pceslam-corrections 1 FIRST COUNT\n", then COUNT times x y z qw
/// qx qy qz (float64).
std::string corrections_bytes(const SweepCorrections& c) {
  std::ostringstream head;
  head << kCorrectionsMagic << " " << c.first << " " << c.size() << "\n";
  std::string bytes = head.str();
  for (const auto& T : c.T_corrected_odometry) append_pose(bytes, T);
  return bytes;
}

/// A corrections file that the index names with `sha256`; throws std::runtime_error naming it
/// and what is wrong.
SweepCorrections read_corrections(const fs::path& file, const std::string& sha256, std::uint64_t& bytes_read) {
  std::ifstream cin(file, std::ios::binary);
  std::ostringstream cbytes;
  cbytes << cin.rdbuf();
  const std::string c = cbytes.str();
  if (!cin || sha256_bytes(c) != sha256) throw std::runtime_error(file.string() + ": missing, or its checksum differs from the index");
  const auto eol = c.find('\n');
  std::istringstream head(c.substr(0, eol == std::string::npos ? 0 : eol));
  std::string magic1, magic2, first_word, count_word, extra;
  head >> magic1 >> magic2 >> first_word >> count_word;
  const auto bad = [&](const std::string& why) { throw std::runtime_error(file.string() + ": not a pceslam corrections file: " + why); };
  if (eol == std::string::npos || magic1 + " " + magic2 != kCorrectionsMagic || (head >> extra)) bad("no \"" + std::string(kCorrectionsMagic) + " FIRST COUNT\" line");
  constexpr std::size_t kRecord = 7 * sizeof(double);
  const std::size_t at = eol + 1;
  SweepCorrections out;
  out.first = static_cast<std::uint32_t>(parse_count(file, 1, first_word, pipeline::kNoSweep));
  const std::uint64_t count = parse_count(file, 1, count_word, pipeline::kNoSweep - out.first);
  if ((c.size() - at) % kRecord != 0 || (c.size() - at) / kRecord != count) {
    bad(std::to_string(c.size() - at) + " bytes for " + std::to_string(count) + " sweeps of " + std::to_string(kRecord));
  }
  out.T_corrected_odometry.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    double v[7];
    std::memcpy(v, c.data() + at + i * sizeof v, sizeof v);
    const auto T = pose_of(v);
    if (!T) bad("sweep " + std::to_string(out.first + i) + "'s correction is not finite or not a rotation");
    out.T_corrected_odometry[i] = *T;
  }
  bytes_read = c.size();
  return out;
}

/// A keyframes file's bytes: "pceslam-keyframes 1 COUNT\n", then per keyframe its sweep (uint32),
/// time (int64 ns), pose (append_pose), point count (uint32) and points (int16 x y z, 1 cm).
std::string keyframes_bytes(const std::vector<pipeline::KeptKeyframe>& keyframes) {
  std::string bytes = std::string(kKeyframesMagic) + " " + std::to_string(keyframes.size()) + "\n";
  for (const auto& k : keyframes) {
    if (k.points.size() > kMaxKeyframePoints) throw std::runtime_error("a keyframe of " + std::to_string(k.points.size()) + " points");
    const auto n = static_cast<std::uint32_t>(k.points.size());
    bytes.append(reinterpret_cast<const char*>(&k.sweep), sizeof k.sweep);
    bytes.append(reinterpret_cast<const char*>(&k.stamp_ns), sizeof k.stamp_ns);
    append_pose(bytes, k.pose);
    bytes.append(reinterpret_cast<const char*>(&n), sizeof n);
    for (const auto& p : k.points) bytes.append(reinterpret_cast<const char*>(p.data()), 3 * sizeof(std::int16_t));
  }
  return bytes;
}

/// A keyframes file that the index names with `sha256` and `count`; throws std::runtime_error
/// naming it and what is wrong.
std::vector<pipeline::KeptKeyframe> read_keyframes(const fs::path& file, const std::string& sha256, std::uint64_t count) {
  std::ifstream in(file, std::ios::binary);
  std::ostringstream buf;
  buf << in.rdbuf();
  const std::string c = buf.str();
  if (!in || sha256_bytes(c) != sha256) throw std::runtime_error(file.string() + ": missing, or its checksum differs from the index");
  const auto bad = [&](const std::string& why) { throw std::runtime_error(file.string() + ": not a pceslam keyframes file: " + why); };
  const auto eol = c.find('\n');
  if (eol == std::string::npos || c.substr(0, eol) != std::string(kKeyframesMagic) + " " + std::to_string(count)) {
    bad("no \"" + std::string(kKeyframesMagic) + " " + std::to_string(count) + "\" line");
  }
  std::size_t at = eol + 1;
  const auto take = [&](void* out, std::size_t n, std::size_t keyframe) {
    if (c.size() - at < n) bad("keyframe " + std::to_string(keyframe) + " is cut short at byte " + std::to_string(c.size()));
    std::memcpy(out, c.data() + at, n);
    at += n;
  };
  // Allocated only as far as the bytes are there: a count or a size the file cannot hold is
  // refused before any of it is.
  constexpr std::size_t kHead = sizeof(std::uint32_t) + sizeof(std::int64_t) + 7 * sizeof(double) + sizeof(std::uint32_t);
  constexpr std::size_t kPoint = 3 * sizeof(std::int16_t);
  if (count > (c.size() - at) / kHead) bad(std::to_string(count) + " keyframes cannot be in " + std::to_string(c.size() - at) + " bytes");
  std::vector<pipeline::KeptKeyframe> out(count);
  for (std::size_t i = 0; i < count; ++i) {
    pipeline::KeptKeyframe& k = out[i];
    double v[7];
    std::uint32_t n = 0;
    take(&k.sweep, sizeof k.sweep, i);
    take(&k.stamp_ns, sizeof k.stamp_ns, i);
    take(v, sizeof v, i);
    take(&n, sizeof n, i);
    const auto pose = pose_of(v);
    if (!pose) bad("keyframe " + std::to_string(i) + "'s pose is not finite or not a rotation");
    k.pose = *pose;
    if (n > kMaxKeyframePoints) bad("keyframe " + std::to_string(i) + " claims " + std::to_string(n) + " points");
    if (c.size() - at < n * kPoint) bad("keyframe " + std::to_string(i) + " is cut short at byte " + std::to_string(c.size()));
    k.points.resize(n);
    for (auto& p : k.points) take(p.data(), kPoint, i);
  }
  if (at != c.size()) bad(std::to_string(c.size() - at) + " bytes after the last keyframe");
  return out;
}

/// "LAT LON ALT HEADING SIGMA COURSE|none": the fields of an origin line after its word.
GeoFrame parse_geo(std::istringstream& f, const fs::path& file, std::size_t line, const std::string& lat) {
  GeoFrame g;
  std::string course;
  g.lat_deg = parse_number(file, line, lat);
  f >> g.lon_deg >> g.alt_m >> g.heading_deg >> g.sigma_m >> course;
  if (!f.fail() && course != "none") g.course_to_sensor_yaw_deg = parse_number(file, line, course);
  return g;
}

void write_geo(std::ostream& o, const GeoFrame& g) {
  o << g.lat_deg << " " << g.lon_deg << " " << g.alt_m << " " << g.heading_deg << " " << g.sigma_m << " ";
  if (g.course_to_sensor_yaw_deg) {
    o << *g.course_to_sensor_yaw_deg;
  } else {
    o << "none";
  }
}

}  // namespace

double largest_shift(const SweepCorrections& from, const SweepCorrections& to, const std::vector<Eigen::Vector3f>& sensors) {
  double largest = 0.0;
  for (std::size_t i = 0; i < to.size() && i < sensors.size(); ++i) {
    const std::size_t s = to.first + i;
    pipeline::Pose before = pipeline::Pose::Identity();
    if (from.size() > 0 && s >= from.first) before = from.T_corrected_odometry[std::min(s - from.first, from.size() - 1)];
    const Eigen::Vector3d p = sensors[i].cast<double>();
    largest = std::max(largest, (to.T_corrected_odometry[i] * p - before * p).norm());
  }
  return largest;
}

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
  if (create) {
    fs::create_directories(dir_ / kTileDir);
    lock_.emplace(dir_ / kLockName);
  }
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
    found.sweeps = 0;
    found.correction_revision = 0;
    std::optional<GeoFrame> pending_origin;
    std::size_t pending_origin_line = 0;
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
          found.origin = parse_geo(f, index, n, lat);
          found.origin_revision = 1;
          found.origin_source = "fixes";
          std::string word2;
          if (f >> word2) {
            if (word2 != "revision" || !(f >> found.origin_revision >> found.origin_source)) index_error(index, n, "malformed origin line");
          }
        }
      } else if (word == "sweeps") {
        std::string count;
        f >> count;
        found.sweeps = static_cast<std::uint32_t>(parse_count(index, n, count, pipeline::kNoSweep));
      } else if (word == "correction") {
        // correction REVISION FILE SHA-256: the corrections applied so far (TileStore::correct)
        std::string revision, file;
        f >> revision >> file >> applied_sha256_;
        if (!f || applied_sha256_.size() != 64) index_error(index, n, "malformed correction line");
        found.correction_revision = parse_count(index, n, revision, std::uint64_t{1} << 53);
        if (found.correction_revision == 0) index_error(index, n, "correction revision 0: a map never corrected has no correction line");
        if (file != corrections_file(found.correction_revision)) {
          index_error(index, n, "corrections file \"" + file + "\" is not " + corrections_file(found.correction_revision));
        }
      } else if (word == "pending") {
        // pending REVISION FILE SHA-256: the back end's corrections kept while a run went on
        // (TileStore::keep_pending), not applied yet
        std::string revision, file;
        f >> revision >> file >> pending_sha256_;
        if (!f || pending_sha256_.size() != 64) index_error(index, n, "malformed pending line");
        pending_revision_ = parse_count(index, n, revision, std::uint64_t{1} << 53);
        if (pending_revision_ == 0) index_error(index, n, "pending revision 0");
        if (file != pending_file(pending_revision_)) index_error(index, n, "pending file \"" + file + "\" is not " + pending_file(pending_revision_));
      } else if (word == "pending_origin") {
        // pending_origin LAT LON ALT HEADING SIGMA COURSE|none: where that estimate puts the map on the Earth
        std::string lat;
        f >> lat;
        pending_origin = parse_geo(f, index, n, lat);
        pending_origin_line = n;
      } else if (word == "keyframes") {
        // keyframes CHUNK FILE SHA-256 COUNT: keyframes kept for loops (TileStore::write_keyframes_file)
        std::string chunk, file, count;
        Chunk k;
        f >> chunk >> file >> k.sha256 >> count;
        if (!f || k.sha256.size() != 64) index_error(index, n, "malformed keyframes line");
        k.n = parse_count(index, n, chunk, std::uint64_t{1} << 53);
        k.count = parse_count(index, n, count, std::uint64_t{1} << 32);
        if (k.n == 0 || (!chunks_.empty() && k.n <= chunks_.back().n)) index_error(index, n, "keyframes chunk " + chunk + " is not after the one before");
        if (file != keyframes_file(k.n)) index_error(index, n, "keyframes file \"" + file + "\" is not " + keyframes_file(k.n));
        chunks_.push_back(k);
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
    if (pending_origin && pending_revision_ == 0) index_error(index, pending_origin_line, "a pending_origin line without a pending line");
    if (info_.correction_revision > 0) {
      std::uint64_t read = 0;
      applied_ = read_corrections(dir_ / corrections_file(info_.correction_revision), applied_sha256_, read);
      disk_bytes_ += read;
    }
    if (pending_revision_ > 0) {
      // Expendable: a pending estimate that cannot be read leaves the map as it is, and the next
      // index written leaves it out.
      try {
        std::uint64_t read = 0;
        pending_ = PendingCorrection{read_corrections(dir_ / pending_file(pending_revision_), pending_sha256_, read), pending_origin};
        disk_bytes_ += read;
      } catch (const std::runtime_error& e) {
        pending_error_ = e.what();
      }
    }
    for (const Chunk& k : chunks_) {
      std::error_code ec;
      const auto size = fs::file_size(dir_ / keyframes_file(k.n), ec);
      disk_bytes_ += ec ? 0 : size;
    }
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
  // Corrections files the index does not name: a crash during a correction.
  static const std::regex kCorrections(R"(corrections_v\d+\.bin(\.tmp)?)"), kPending(R"(pending_v\d+\.bin(\.tmp)?)"),
      kKeyframes(R"(keyframes_\d+\.bin(\.tmp)?)");
  std::unordered_set<std::string> chunk_files;
  for (const Chunk& k : chunks_) chunk_files.insert(keyframes_file(k.n));
  for (const auto& de : fs::directory_iterator(dir_)) {
    const std::string name = de.path().filename().string();
    if (std::regex_match(name, kCorrections) && (info_.correction_revision == 0 || name != corrections_file(info_.correction_revision))) {
      stale.push_back(de.path());
    }
    if (std::regex_match(name, kPending) && (pending_revision_ == 0 || name != pending_file(pending_revision_))) stale.push_back(de.path());
    if (std::regex_match(name, kKeyframes) && chunk_files.count(name) == 0) stale.push_back(de.path());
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

void TileStore::commit(const std::vector<TileEntry>& written, const std::vector<TileKey>& removed, PendingFile* pending,
                       const KeyframesFile* keyframes) {
  if (written.empty() && removed.empty() && pending == nullptr && keyframes == nullptr) return;
  bool replaced_index = false;
  commit(written, removed, replaced_index, pending, keyframes);
}

void TileStore::commit(const std::vector<TileEntry>& written, const std::vector<TileKey>& removed, bool& index_replaced, PendingFile* pending,
                       const KeyframesFile* keyframes) {
  const auto entries_before = entries_;
  const auto bytes_before = disk_bytes_;
  if (keyframes != nullptr) {
    chunks_.push_back({keyframes->chunk, keyframes->sha256, keyframes->count});
    disk_bytes_ += keyframes->bytes;
  }
  // A pending estimate written (write_pending_file) is named by this index, in place of the one before.
  std::optional<PendingCorrection> pending_before;
  const std::uint64_t pending_revision_before = pending_revision_;
  const std::string pending_sha_before = pending_sha256_;
  if (pending != nullptr) {
    pending_before = std::move(pending_);
    pending_ = std::move(pending->value);
    pending_revision_ = pending->revision;
    pending_sha256_ = pending->sha256;
    disk_bytes_ += pending->bytes;
  }
  std::vector<std::string> replaced;
  for (const TileKey& k : removed) {
    const auto it = entries_.find(k);
    if (it == entries_.end()) continue;
    replaced.push_back(it->second.file);
    disk_bytes_ -= std::min(disk_bytes_, it->second.bytes);
    entries_.erase(it);
  }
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
    write_index(&index_replaced);
  } catch (...) {
    // Before the rename the map on disk is as it was: so is the store. After it (the directory's
    // fsync failed) the new index is the map: the store stays with it, and the replaced files are
    // kept, so that an index the file system may bring back still finds its tiles (the next
    // open removes what the index then does not name).
    if (!index_replaced) {
      entries_ = entries_before;
      disk_bytes_ = bytes_before;
      std::error_code ec;
      for (const auto& e : written) fs::remove(dir_ / e.file, ec);
      if (keyframes != nullptr) {
        chunks_.pop_back();
        fs::remove(dir_ / keyframes_file(keyframes->chunk), ec);
      }
      if (pending != nullptr) {
        fs::remove(dir_ / pending_file(pending_revision_), ec);
        pending_ = std::move(pending_before);
        pending_revision_ = pending_revision_before;
        pending_sha256_ = pending_sha_before;
      }
    }
    throw;
  }
  // The file before it (read or not) is named no more.
  if (pending != nullptr && pending_revision_before > 0) forget_file(pending_file(pending_revision_before));
  // Only now, with the index naming the new files, the old versions may go (one that cannot is
  // left for the next open to remove).
  std::error_code ec;
  for (const auto& f : replaced) fs::remove(dir_ / f, ec);
  if (!replaced.empty()) {
    try {
      drivers::sync_directory(dir_ / kTileDir);
    } catch (const std::system_error&) {
      // The removals may come undone by a crash: the files are then orphans, removed at the next open.
    }
  }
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

std::string TileStore::corrections_file(std::uint64_t r) { return "corrections_v" + std::to_string(r) + ".bin"; }

CorrectionReport TileStore::correct(const SweepCorrections& target, const std::optional<GeoFrame>& origin,
                                    const std::function<void(std::size_t, std::size_t)>& progress) {
  if (!writable_) throw std::runtime_error(dir_.string() + ": the map is open read-only");
  if (target.size() > std::size_t{pipeline::kNoSweep} - target.first) throw std::runtime_error("corrections beyond the last sweep number");
  CorrectionReport rep;
  // Each sweep's move: from where its last correction put its points to where the target does.
  std::vector<std::optional<pipeline::Pose>> move(target.size());
  for (std::size_t i = 0; i < target.size(); ++i) {
    const auto s = static_cast<std::uint32_t>(target.first + i);
    const pipeline::Pose D = target.T_corrected_odometry[i] * applied_at(s).inverse();
    if (!D.matrix().allFinite()) throw std::runtime_error("correction of sweep " + std::to_string(s) + " is not finite");
    if ((D.matrix() - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff() > 1e-12) {
      move[i] = D;
      ++rep.sweeps_moved;
    }
  }
  const auto move_of = [&](std::uint32_t s) -> const std::optional<pipeline::Pose>* {
    if (s == pipeline::kNoSweep || s < target.first || s - target.first >= target.size()) return nullptr;
    const auto& m = move[s - target.first];
    return m ? &m : nullptr;
  };
  // A stored tile with every point where the target puts it.
  const auto moved = [&](Tile tile, bool* any_moved) {
    for (std::size_t i = 0; i < tile.size(); ++i) {
      const auto* m = move_of(i < tile.sweep.size() ? tile.sweep[i] : pipeline::kNoSweep);
      if (m == nullptr) continue;
      const Eigen::Vector3f q = (**m * tile.points[i].cast<double>()).cast<float>();
      const double shift = (q - tile.points[i]).cast<double>().norm();
      if (shift < kStill_m) continue;
      tile.points[i] = q;
      if (any_moved != nullptr) {  // the first pass counts
        *any_moved = true;
        ++rep.points_moved;
        rep.max_shift_m = std::max(rep.max_shift_m, shift);
      }
    }
    return tile;
  };
  // First pass: which tiles each stored tile's points go to. A tile that cannot be read is left
  // as it is (its points are unknown, the map service skips it already), and the points that
  // move into it are dropped.
  std::map<TileKey, std::set<TileKey>> outputs_of, inputs_of;
  std::map<TileKey, std::size_t> arriving;  // points of moved tiles, by the tile they go to
  const std::size_t total = 2 * entries_.size();
  std::size_t done = 0;
  for (const auto& [key, e] : entries_) {
    auto loaded = load(e);
    if (progress) progress(++done, total);
    if (!loaded) {
      rep.damaged.emplace_back(key, loaded.error().what);
      continue;
    }
    bool any = false;
    const Tile t = moved(std::move(loaded).value(), &any);
    ++rep.tiles_read;
    if (!any) continue;
    std::set<TileKey>& out = outputs_of[key];
    out.insert(key);  // what stays, or left empty
    for (const auto& p : t.points) {
      const TileKey k = pipeline::tile_of(p.x(), p.y(), info_.tile_m);
      out.insert(k);
      ++arriving[k];
    }
  }
  std::set<TileKey> damaged;
  for (const auto& [k, why] : rep.damaged) {
    damaged.insert(k);
    rep.points_dropped += arriving[k];
  }
  // A stored tile that points move into keeps its own (it is an input of itself); a damaged one
  // is no output.
  std::set<TileKey> outputs, spread;  // spread: inputs with points going to other tiles
  for (auto& [in, outs] : outputs_of) {
    if (outs.size() > 1) spread.insert(in);
    for (const TileKey& k : damaged) outs.erase(k);
    outputs.insert(outs.begin(), outs.end());
  }
  for (const TileKey& o : outputs) {
    if (entries_.count(o) != 0) outputs_of[o].insert(o);
  }
  for (const auto& [in, outs] : outputs_of) {
    for (const TileKey& o : outs) inputs_of[o].insert(in);
  }
  // Second pass: each changed tile from its inputs, moved (an input is read once and kept until
  // its last output is written: the outputs are near it, so that is a few rows of tiles).
  struct Cached {
    Tile tile;
    std::size_t outputs_left = 0;
  };
  std::map<TileKey, Cached> cache;
  std::vector<TileEntry> written;
  std::vector<TileKey> removed;
  std::size_t kept_total = 0, offered_total = 0;
  try {
    for (const auto& [o, ins] : inputs_of) {
      struct Candidate {
        Eigen::Vector3f p;
        std::uint8_t intensity;
        std::uint32_t sweep;
      };
      std::vector<Candidate> points;
      for (const TileKey& in : ins) {
        auto it = cache.find(in);
        if (it == cache.end()) {
          auto t = load(entries_.at(in));
          if (!t) throw std::runtime_error("cannot correct the map: " + t.error().what);
          it = cache.emplace(in, Cached{moved(std::move(t).value(), nullptr), outputs_of.at(in).size()}).first;
        }
        const Tile& t = it->second.tile;
        // A tile none of whose points leave it keeps them all (load() takes a point on its edge).
        const bool unmoved = in == o && spread.count(in) == 0;
        for (std::size_t i = 0; i < t.size(); ++i) {
          if (!unmoved && pipeline::tile_of(t.points[i].x(), t.points[i].y(), info_.tile_m) != o) continue;
          points.push_back({t.points[i], i < t.intensity.size() ? t.intensity[i] : std::uint8_t{0},
                            i < t.sweep.size() ? t.sweep[i] : pipeline::kNoSweep});
        }
        if (--it->second.outputs_left == 0) cache.erase(it);
      }
      // One point per voxel, the earliest sweep's (as the map grew: the first to see it).
      std::stable_sort(points.begin(), points.end(), [](const Candidate& a, const Candidate& b) { return a.sweep < b.sweep; });
      Tile out;
      out.key = o;
      const auto stored = entries_.find(o);
      out.version = stored == entries_.end() ? 1 : stored->second.version + 1;
      pipeline::VoxelKeySet seen;
      for (const auto& c : points) {
        if (!seen.insert(pipeline::voxel_key(c.p, info_.voxel_m))) continue;
        out.points.push_back(c.p);
        out.intensity.push_back(c.intensity);
        out.sweep.push_back(c.sweep);
      }
      offered_total += points.size();
      kept_total += out.size();
      if (progress) progress(done = std::min(total, done + 1), total);
      if (out.points.empty()) {
        if (stored != entries_.end()) removed.push_back(o);
        continue;
      }
      TileEntry e;
      e.key = o;
      e.version = out.version;
      e.points = out.size();
      e.file = tile_file_name(o, out.version);
      const std::string bytes = tile_pcd_bytes(out);
      drivers::write_file_atomic(dir_ / e.file, bytes, false);
      e.sha256 = sha256_bytes(bytes);
      e.bytes = bytes.size();
      written.push_back(std::move(e));
    }
  } catch (...) {
    std::error_code ec;
    for (const auto& w : written) fs::remove(dir_ / w.file, ec);
    throw;
  }
  rep.points_dropped += offered_total - kept_total;
  rep.tiles_written = written.size();
  rep.tiles_removed = removed.size();
  // A damaged tile is set aside under FILE.damaged (never removed: what can be recovered from it
  // is someone's to decide) and taken out of the index: its points could not be moved, and one
  // read again later would lie where no correction put it. Its area is mapped anew.
  for (const auto& [k, why] : rep.damaged) {
    const std::string file = entries_.at(k).file;
    std::error_code ec;
    fs::rename(dir_ / file, dir_ / (file + ".damaged"), ec);
    removed.push_back(k);
  }
  // The corrections now applied: the target over its sweeps, the earlier ones elsewhere.
  SweepCorrections next;
  if (applied_.size() == 0) {
    next = target;
  } else {
    next.first = std::min(applied_.first, target.first);
    const std::size_t end = std::max<std::size_t>(applied_.first + applied_.size(), target.first + target.size());
    next.T_corrected_odometry.assign(end - next.first, pipeline::Pose::Identity());
    for (std::size_t i = 0; i < next.size(); ++i) next.T_corrected_odometry[i] = applied_at(static_cast<std::uint32_t>(next.first + i));
    for (std::size_t i = 0; i < target.size(); ++i) next.T_corrected_odometry[target.first - next.first + i] = target.T_corrected_odometry[i];
  }
  const std::string bytes = corrections_bytes(next);
  const std::uint64_t revision = info_.correction_revision + 1;
  const std::string file = corrections_file(revision);
  const auto remove_written = [&] {
    std::error_code ec;
    for (const auto& w : written) fs::remove(dir_ / w.file, ec);
  };
  try {
    drivers::write_file_atomic(dir_ / file, bytes);
    if (!written.empty()) drivers::sync_directory(dir_ / kTileDir);
  } catch (...) {
    remove_written();
    std::error_code ec;
    fs::remove(dir_ / file, ec);
    throw;
  }
  const std::string previous = info_.correction_revision > 0 ? corrections_file(info_.correction_revision) : std::string();
  std::error_code size_ec;
  const auto previous_bytes = previous.empty() ? 0 : fs::file_size(dir_ / previous, size_ec);
  const auto info_before = info_;
  auto applied_before = std::move(applied_);
  const std::string sha_before = applied_sha256_;
  const auto bytes_before = disk_bytes_;
  info_.correction_revision = revision;
  if (origin) {
    info_.origin = *origin;
    ++info_.origin_revision;
    info_.origin_source = "pose_graph";
  }
  applied_ = std::move(next);
  applied_sha256_ = sha256_bytes(bytes);
  disk_bytes_ = disk_bytes_ + bytes.size() - (size_ec ? 0 : std::min<std::uint64_t>(disk_bytes_, previous_bytes));
  // What was kept to apply later is superseded: the map now is where this correction puts it.
  auto pending_before = std::move(pending_);
  pending_.reset();
  const std::string pending_was = pending_before ? pending_file(pending_revision_) : std::string();
  bool replaced = false;
  try {
    // Names the new tile files, the corrections and the origin at once (or, failing before the
    // index is replaced, restores the entries and removes the new tile files).
    if (written.empty() && removed.empty()) {
      write_index(&replaced);
    } else {
      commit(written, removed, replaced, nullptr, nullptr);
    }
  } catch (...) {
    if (!replaced) {
      info_ = info_before;
      pending_ = std::move(pending_before);
      applied_ = std::move(applied_before);
      applied_sha256_ = sha_before;
      disk_bytes_ = bytes_before;
      std::error_code ec;
      fs::remove(dir_ / file, ec);
      remove_written();  // commit() removed them already; the list is the same
    }
    throw;
  }
  std::error_code ec;  // a file left behind is removed at the next open
  if (!previous.empty()) fs::remove(dir_ / previous, ec);
  if (!pending_was.empty()) forget_file(pending_was);
  return rep;
}

std::string TileStore::pending_file(std::uint64_t r) { return "pending_v" + std::to_string(r) + ".bin"; }

std::string TileStore::keyframes_file(std::uint64_t n) { return "keyframes_" + std::to_string(n) + ".bin"; }

TileStore::KeyframesFile TileStore::write_keyframes_file(const std::vector<pipeline::KeptKeyframe>& keyframes) const {
  if (!writable_) throw std::runtime_error(dir_.string() + ": the map is open read-only");
  KeyframesFile f;
  const std::string bytes = keyframes_bytes(keyframes);
  f.chunk = chunks_.empty() ? 1 : chunks_.back().n + 1;
  drivers::write_file_atomic(dir_ / keyframes_file(f.chunk), bytes);
  f.sha256 = sha256_bytes(bytes);
  f.bytes = bytes.size();
  f.count = keyframes.size();
  return f;
}

std::vector<pipeline::KeptKeyframe> TileStore::keyframes(std::vector<std::string>* damaged) const {
  std::vector<pipeline::KeptKeyframe> out;
  for (const Chunk& c : chunks_) {
    std::vector<pipeline::KeptKeyframe> chunk;
    try {
      chunk = read_keyframes(dir_ / keyframes_file(c.n), c.sha256, c.count);
    } catch (const std::runtime_error& e) {
      if (damaged == nullptr) throw;
      damaged->push_back(e.what());
      continue;
    }
    for (auto& k : chunk) {
      k.pose = applied_at(k.sweep) * k.pose;  // where the map's corrections put that sweep
      out.push_back(std::move(k));
    }
  }
  return out;
}

std::uint64_t TileStore::keyframe_count() const noexcept {
  std::uint64_t n = 0;
  for (const Chunk& c : chunks_) n += c.count;
  return n;
}

pipeline::Pose TileStore::applied_at(std::uint32_t sweep) const {
  const std::size_t i = sweep - applied_.first;
  return sweep != pipeline::kNoSweep && sweep >= applied_.first && i < applied_.size() ? applied_.T_corrected_odometry[i] : pipeline::Pose::Identity();
}

void TileStore::forget_file(const std::string& name) {
  std::error_code ec;
  const auto size = fs::file_size(dir_ / name, ec);
  if (!ec) disk_bytes_ -= std::min<std::uint64_t>(disk_bytes_, size);
  fs::remove(dir_ / name, ec);
}

TileStore::PendingFile TileStore::write_pending_file(const SweepCorrections& target, const std::optional<GeoFrame>& origin) const {
  if (!writable_) throw std::runtime_error(dir_.string() + ": the map is open read-only");
  if (target.size() > std::size_t{pipeline::kNoSweep} - target.first) throw std::runtime_error("corrections beyond the last sweep number");
  PendingFile f;
  const std::string bytes = corrections_bytes(target);
  f.revision = pending_revision_ + 1;
  drivers::write_file_atomic(dir_ / pending_file(f.revision), bytes);
  f.sha256 = sha256_bytes(bytes);
  f.bytes = bytes.size();
  f.value = PendingCorrection{target, origin};
  return f;
}

void TileStore::keep_pending(const SweepCorrections& target, const std::optional<GeoFrame>& origin) {
  PendingFile f = write_pending_file(target, origin);
  commit({}, {}, &f);
}

std::optional<CorrectionReport> TileStore::apply_pending(const std::function<void(std::size_t, std::size_t)>& progress) {
  if (!pending_) return std::nullopt;
  // The sweeps stored after the estimate was kept (the run went on until it was killed) move
  // with its last correction: the back end's latest for them then.
  SweepCorrections target = pending_->target;
  // 10^8 sweeps are 116 days at 10 Hz: more is a damaged index, not a run that went on.
  constexpr std::uint64_t kStretchAtMost = 100'000'000;
  if (std::uint64_t{info_.sweeps} > std::uint64_t{target.first} + target.size() + kStretchAtMost) {
    throw std::runtime_error((dir_ / kIndexName).string() + ": sweeps " + std::to_string(info_.sweeps) + " is more than " +
                             std::to_string(kStretchAtMost) + " beyond the " + std::to_string(target.first + target.size()) +
                             " the pending estimate covers");
  }
  if (target.size() > 0 && info_.sweeps > target.first + target.size()) {
    target.T_corrected_odometry.resize(info_.sweeps - target.first, target.T_corrected_odometry.back());
  }
  const auto origin = pending_->origin;
  return correct(target, origin, progress);
}

void TileStore::drop_pending() {
  if (!pending_) return;
  if (!writable_) throw std::runtime_error(dir_.string() + ": the map is open read-only");
  // Forgotten whether or not this index gets written: the next one written leaves it out, before
  // any sweep it does not cover is added (apply_pending would move those with it).
  pending_.reset();
  write_index();
  forget_file(pending_file(pending_revision_));
}

void TileStore::write_index(bool* replaced) {
  std::ostringstream o;
  o.precision(17);
  o << kMagic << "\n";
  o << "tile_m " << info_.tile_m << "\n";
  o << "voxel_m " << info_.voxel_m << "\n";
  o << "frame " << info_.frame << "\n";
  if (const auto& g = info_.origin) {
    o << "origin ";
    write_geo(o, *g);
    // Since 2026-12-22; an index without it reads as revision 1 from the fixes.
    o << " revision " << info_.origin_revision << " " << (info_.origin_source.empty() ? "fixes" : info_.origin_source) << "\n";
  } else {
    o << "origin none\n";
  }
  // Since 2026-12-25: the sweeps numbered so far, and the corrections applied to them.
  if (info_.sweeps > 0) o << "sweeps " << info_.sweeps << "\n";
  if (info_.correction_revision > 0) {
    o << "correction " << info_.correction_revision << " " << corrections_file(info_.correction_revision) << " " << applied_sha256_ << "\n";
  }
  if (pending_) {
    o << "pending " << pending_revision_ << " " << pending_file(pending_revision_) << " " << pending_sha256_ << "\n";
    if (pending_->origin) {
      o << "pending_origin ";
      write_geo(o, *pending_->origin);
      o << "\n";
    }
  }
  for (const Chunk& k : chunks_) o << "keyframes " << k.n << " " << keyframes_file(k.n) << " " << k.sha256 << " " << k.count << "\n";
  for (const auto& [k, e] : entries_) {
    o << "tile " << k.x << " " << k.y << " " << e.version << " " << e.points << " " << e.file << " " << e.sha256 << "\n";
  }
  const std::string body = o.str();
  const std::string bytes = body + "end " + sha256_bytes(body) + "\n";
  const auto before = fs::exists(dir_ / kIndexName) ? fs::file_size(dir_ / kIndexName) : 0;
  drivers::write_file_atomic(dir_ / kIndexName, bytes, false);
  if (replaced != nullptr) *replaced = true;  // the new index is the map from here on
  disk_bytes_ = disk_bytes_ - std::min<std::uint64_t>(disk_bytes_, before) + bytes.size();
  drivers::sync_directory(dir_);
}

}  // namespace pceslam::store
