#pragma once
/// The map on disk: one binary PCD file per tile (x y z intensity float32, sweep uint32) and an index naming
/// each tile's file, version, point count and SHA-256, the grid and the map's frame and geodetic
/// origin. Every write is atomic (temporary file, fsync, rename, fsync of the directory) and a
/// tile's new version goes to a new file that the index names only once it is complete, so a
/// crash at any moment leaves the previous consistent map.
#include <cstdint>
#include <algorithm>
#include <exception>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "pceslam/drivers/files.hpp"
#include "pceslam/drivers/result.hpp"
#include "pceslam/pipeline/geo.hpp"
#include "pceslam/pipeline/geometry.hpp"
#include "pceslam/pipeline/loop_closure.hpp"
#include "pceslam/pipeline/tiles.hpp"

namespace pceslam::store {

/// A tile as a binary PCD file's bytes (fields x y z intensity, float32, and when the tile has
/// them sweep, uint32: the map's number of the sweep that added the point, Tile::sweep).
[[nodiscard]] std::string tile_pcd_bytes(const pipeline::Tile& tile);
/// Writes them atomically (drivers::write_file_atomic). Throws std::system_error naming the path;
/// a full disk is ENOSPC, never a signal.
void write_tile_pcd(const std::filesystem::path& path, const pipeline::Tile& tile);
/// Reads a PCD with at least x, y, z (intensity and sweep optional) into `tile.points`,
/// `intensity` and `sweep` (pipeline::kNoSweep for a file without it).
/// Throws std::runtime_error naming the path and what is wrong.
[[nodiscard]] pipeline::Tile read_tile_pcd(const std::filesystem::path& path);

/// What the map is: its grid and where its frame is on the Earth when known.
struct MapInfo {
  double tile_m = 50.0;
  double voxel_m = 0.5;
  std::string frame = "map";
  std::optional<pipeline::GeoFrame> origin;  ///< the map frame on the Earth, when GPS placed it
  /// How often the origin was stored (each refit while mapping is one more), and from what:
  /// "fixes" (the raw GPS fixes fitted to the odometry) or "pose_graph" (the back end's graph).
  std::uint64_t origin_revision = 0;
  std::string origin_source;
  /// The sweeps the map's points were numbered with so far (Tile::sweep): a session that
  /// continues the map numbers its sweeps from here.
  std::uint32_t sweeps = 0;
  /// How often the map was moved to the back end's estimate (TileStore::correct).
  std::uint64_t correction_revision = 0;
};

/// Where the back end puts the sweeps of a map: for each sweep number from `first` on, the
/// correction T_corrected_odometry that takes the odometry's pose of that sweep (and the points
/// it added to the map) to the back end's estimate.
struct SweepCorrections {
  std::uint32_t first = 0;
  std::vector<pipeline::Pose> T_corrected_odometry;
  [[nodiscard]] std::size_t size() const noexcept { return T_corrected_odometry.size(); }
};

/// The back end's estimate kept with the map while a run goes on (TileStore::keep_pending), so
/// that a run killed before its stop has its map moved to it at the next start (apply_pending).
struct PendingCorrection {
  SweepCorrections target;
  std::optional<pipeline::GeoFrame> origin;  ///< where that estimate puts the map frame on the Earth
};

/// How far going from corrections `from` to `to` moves the sensor of each sweep `to` covers
/// (`sensors`: where the odometry had it, by sweep number from to.first), a sweep beyond
/// `from`'s last taking its last (as TileStore::apply_pending extends it) and one before its
/// first the identity: the largest distance, in m.
[[nodiscard]] double largest_shift(const SweepCorrections& from, const SweepCorrections& to, const std::vector<Eigen::Vector3f>& sensors);

/// What TileStore::correct did.
struct CorrectionReport {
  std::size_t sweeps_moved = 0;    ///< sweeps whose correction changed (points a correction moves less than 1 mm stay)
  std::size_t points_moved = 0;
  /// Points whose voxel another point (the earlier sweep's) held after the move, or that moved
  /// into a damaged tile.
  std::size_t points_dropped = 0;
  std::size_t tiles_read = 0;
  std::size_t tiles_written = 0;
  std::size_t tiles_removed = 0;   ///< left empty: every point moved out
  double max_shift_m = 0.0;        ///< the farthest a point moved
  /// Stored tiles that could not be read (why): their points not moved, the file set aside as
  /// FILE.damaged and the tile taken out of the index.
  std::vector<std::pair<pipeline::TileKey, std::string>> damaged;
};

/// The index's record of one tile.
struct TileEntry {
  pipeline::TileKey key;
  std::uint64_t version = 0;
  std::uint64_t points = 0;
  std::uint64_t bytes = 0;  ///< the file's size (not in the index: read from the file system)
  std::string file;    ///< relative to the store's directory
  std::string sha256;  ///< of the file's bytes, lowercase hex
};

/// A map directory. Opening it reads and checks the index (a missing directory or index is an
/// empty map); tiles are read on demand. Not thread-safe: one owner.
class TileStore {
 public:
  /// Opens (creating the directory when `create`, and then holding its lock: a second writer of
  /// the same map is refused with std::runtime_error naming the lock and its holder's pid) the
  /// map in `dir`. `expected` is the grid the
  /// caller uses: a map with another tile size or voxel is refused (tile_m <= 0: any grid, the
  /// map's own; for tools that read maps). Throws std::runtime_error
  /// naming the file, the line and the reason when the index is damaged or foreign.
  TileStore(std::filesystem::path dir, const MapInfo& expected, bool create);

  [[nodiscard]] const std::filesystem::path& directory() const noexcept { return dir_; }
  [[nodiscard]] const MapInfo& info() const noexcept { return info_; }
  [[nodiscard]] const std::map<pipeline::TileKey, TileEntry>& entries() const noexcept { return entries_; }
  [[nodiscard]] bool contains(pipeline::TileKey key) const { return entries_.count(key) != 0; }

  /// The tile as stored, or an Error saying why not: its file is missing, damaged
  /// (checksum), foreign (not a tile of this map) or holds points outside the tile.
  [[nodiscard]] drivers::Result<pipeline::Tile, drivers::Error> load(pipeline::TileKey key) const;
  /// The same for an entry copied from entries() earlier: it reads only that file, so it may run
  /// while another thread commits (the entry's file may be gone by then: a newer version replaced it).
  [[nodiscard]] drivers::Result<pipeline::Tile, drivers::Error> load(const TileEntry& entry) const;

  /// Writes the tiles newer than those stored and then the index, once; removes the files of the
  /// versions replaced. Returns how many tiles were written. Throws std::runtime_error.
  std::size_t save(const std::vector<std::shared_ptr<const pipeline::Tile>>& tiles);
  /// save() in two steps, so that loads can go on while the files are written: write_files()
  /// writes (and syncs) the files of the tiles newer than those stored and changes nothing the
  /// store reads; commit() then names them in the index and removes the versions they replace.
  /// A write that fails (std::system_error; ENOSPC on a full disk) removes the files this call
  /// wrote and is thrown; or, when `failure` is given, stops the writing there, is kept in
  /// `*failure`, and the files written before it are returned for commit() (a disk with room for
  /// some tiles keeps those, and the versions they replace make room for the next try).
  [[nodiscard]] std::vector<TileEntry> write_files(const std::vector<std::shared_ptr<const pipeline::Tile>>& tiles,
                                                   std::exception_ptr* failure = nullptr) const;
  /// A pending estimate's file written and synced, not yet named (write_pending_file): commit()
  /// names it, so that the writing can go on without the lock the index is written under.
  struct PendingFile {
    std::uint64_t revision = 0;
    std::string sha256;
    std::uint64_t bytes = 0;
    PendingCorrection value;
  };
  [[nodiscard]] PendingFile write_pending_file(const SweepCorrections& target, const std::optional<pipeline::GeoFrame>& origin) const;
  /// A chunk of keyframes written and synced, not yet named (write_keyframes_file): commit()
  /// names it with the chunks before it.
  struct KeyframesFile {
    std::uint64_t chunk = 0;
    std::string sha256;
    std::uint64_t bytes = 0;
    std::uint64_t count = 0;
  };
  /// Writes `keyframes` (KeptKeyframe with the odometry's pose of a sweep of this map: the
  /// corrections applied to that sweep, now or later, move it as they move its points) as the
  /// next chunk. Throws std::system_error (ENOSPC on a full disk) or std::runtime_error.
  [[nodiscard]] KeyframesFile write_keyframes_file(const std::vector<pipeline::KeptKeyframe>& keyframes) const;
  /// All or nothing: when the index cannot be written, the store is as before, the new files
  /// are removed, and the error is thrown. With `pending`, the index names it (keep_pending) in
  /// place of the one before.
  void commit(const std::vector<TileEntry>& written, const std::vector<pipeline::TileKey>& removed = {}, PendingFile* pending = nullptr,
              const KeyframesFile* keyframes = nullptr);
  /// The keyframes stored with the map (every chunk the index names), each in the map frame as
  /// the map now stands: its odometry pose with the correction applied to its sweep. A chunk
  /// that cannot be read throws std::runtime_error naming the file and what is wrong, or, with
  /// `damaged`, is left out and that said there.
  [[nodiscard]] std::vector<pipeline::KeptKeyframe> keyframes(std::vector<std::string>* damaged = nullptr) const;
  /// How many keyframes the index names, in how many chunks.
  [[nodiscard]] std::uint64_t keyframe_count() const noexcept;
  [[nodiscard]] std::size_t keyframe_chunks() const noexcept { return chunks_.size(); }
  /// Moves every stored point of a sweep that `target` covers from where its last correction put
  /// it (none at first: where the odometry put it) to where `target` puts it, into the tile it
  /// then falls in, one point per voxel (where two passes of a street now lie on one another,
  /// the first stored keeps its voxel). A stored tile that cannot be read is set aside (FILE.damaged,
  /// out of the index) and the points that would move into it are dropped (CorrectionReport::damaged). What was
  /// pending (keep_pending) is cleared with it. The
  /// tiles that change are written as new versions, then
  /// the corrections applied (a file the index names) and the index, once: a crash at any moment
  /// leaves the map as it was before or as it is after. `origin`, when given, is where the
  /// corrected map's frame is on the Earth (source "pose_graph"), written in that same index.
  /// `progress` (may be empty) is called with the tiles done and the tiles to do. Throws
  /// std::runtime_error (std::system_error for a write: the files this call wrote are then
  /// removed, and the store is as before, unless only the directory's fsync after the index's
  /// rename failed: the new map then stands).
  CorrectionReport correct(const SweepCorrections& target, const std::optional<pipeline::GeoFrame>& origin = std::nullopt,
                           const std::function<void(std::size_t done, std::size_t total)>& progress = {});
  /// Keeps `target` (and `origin`) with the map, to apply later: a file the index names, written
  /// atomically with the index; it replaces what was kept before. The tiles are not touched.
  /// Throws std::runtime_error (std::system_error for a write; ENOSPC on a full disk), the store
  /// as before.
  void keep_pending(const SweepCorrections& target, const std::optional<pipeline::GeoFrame>& origin);
  /// What keep_pending() kept and no correct() has applied since.
  [[nodiscard]] const std::optional<PendingCorrection>& pending() const noexcept { return pending_; }
  /// Why the pending estimate the index names could not be read (empty: it could, or there is
  /// none): the map opens all the same, as if none were pending.
  [[nodiscard]] const std::string& pending_error() const noexcept { return pending_error_; }
  /// correct() to what is pending (none: nothing), the sweeps stored after it was kept moved with
  /// its last correction; correct() clears it in the same index. Throws as correct().
  std::optional<CorrectionReport> apply_pending(const std::function<void(std::size_t done, std::size_t total)>& progress = {});
  /// Forgets what is pending (the map stays as it is), at once in this store: when the index
  /// cannot be written now (thrown as keep_pending()), the next index written leaves it out.
  void drop_pending();
  /// The corrections applied so far, by sweep number (the identity for a sweep never corrected).
  [[nodiscard]] const SweepCorrections& applied() const noexcept { return applied_; }
  /// The correction applied to sweep `sweep` (the identity for one never corrected, or kNoSweep).
  [[nodiscard]] pipeline::Pose applied_at(std::uint32_t sweep) const;
  /// Sets MapInfo::sweeps to at least `count` (written with the next index).
  void note_sweeps(std::uint32_t count) noexcept { info_.sweeps = std::max(info_.sweeps, count); }
  /// Bytes of the index and the files it names (tiles, corrections, keyframes).
  [[nodiscard]] std::uint64_t disk_bytes() const noexcept { return disk_bytes_; }
  /// Sets where the map is on the Earth (written with the next save, or now when `write_now`):
  /// the origin's revision counts up, `source` says what placed it (MapInfo::origin_source).
  void set_origin(const pipeline::GeoFrame& origin, bool write_now = false, std::string_view source = "fixes");

  /// Files in the tile directory that the index does not name (left by a crash between a
  /// tile's write and the index's); removed at open unless the map is opened read-only.
  [[nodiscard]] std::size_t orphans_removed() const noexcept { return orphans_removed_; }

  /// The index file's name inside the directory.
  static constexpr const char* kIndexName = "index.txt";
  /// The file a store open for writing locks (drivers::FileLock): one writer per map, any readers.
  static constexpr const char* kLockName = "lock";

 private:
  /// Writes the index: a temporary file, fsync, rename, fsync of the directory. `*replaced` is set
  /// once the rename is done (from then on the new index is the map, whatever is thrown after).
  void write_index(bool* replaced = nullptr);
  void commit(const std::vector<TileEntry>& written, const std::vector<pipeline::TileKey>& removed, bool& index_replaced, PendingFile* pending,
              const KeyframesFile* keyframes);
  /// The corrections file of revision `r`, relative to the directory.
  [[nodiscard]] static std::string corrections_file(std::uint64_t r);
  /// The pending corrections file of revision `r`, relative to the directory.
  [[nodiscard]] static std::string pending_file(std::uint64_t r);
  /// The keyframes file of chunk `n`, relative to the directory.
  [[nodiscard]] static std::string keyframes_file(std::uint64_t n);
  /// Removes a file the index no longer names, and its bytes from disk_bytes_.
  void forget_file(const std::string& name);
  std::filesystem::path dir_;
  std::optional<drivers::FileLock> lock_;  ///< kLockName, while open for writing
  MapInfo info_;
  SweepCorrections applied_;
  std::string applied_sha256_;
  std::optional<PendingCorrection> pending_;
  std::uint64_t pending_revision_ = 0;  ///< counts up with each keep_pending() (its file's name)
  std::string pending_sha256_;
  std::string pending_error_;
  /// The keyframe chunks the index names, in order.
  struct Chunk {
    std::uint64_t n = 0;
    std::string sha256;
    std::uint64_t count = 0;
  };
  std::vector<Chunk> chunks_;
  bool writable_ = false;
  std::map<pipeline::TileKey, TileEntry> entries_;
  std::size_t orphans_removed_ = 0;
  std::uint64_t disk_bytes_ = 0;
};

/// SHA-256 of a file's bytes as lowercase hex; throws std::runtime_error when unreadable.
[[nodiscard]] std::string sha256_file(const std::filesystem::path& path);

}  // namespace pceslam::store
