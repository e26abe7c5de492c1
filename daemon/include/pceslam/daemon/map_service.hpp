#pragma once
/// The daemon's side of the tiled map: the pipeline's tile backend (tiles that leave RAM and
/// come back), the map directory on disk written by a thread of its own every save period, and
/// the tiles to publish over DDS.
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include <spdlog/logger.h>

#include "pceslam/pipeline/geo.hpp"
#include "pceslam/pipeline/tiled_map.hpp"
#include "pceslam/store/tile_store.hpp"

namespace pceslam::daemon {

struct MapServiceConfig {
  std::filesystem::path directory;  ///< the map directory; empty: the map lives in RAM only
  bool read_only = false;           ///< localise: the map is read, never written
  double save_period_s = 10.0;      ///< changed tiles are written this often
  bool publish = true;              ///< keep what take_for_publishing() returns
  store::MapInfo info;              ///< the grid (tile and voxel size) the pipeline uses
};

class MapService final : public pipeline::TileBackend {
 public:
  /// Opens the map directory (creating it unless read-only) and starts the writer. Throws
  /// std::runtime_error naming the file and the reason when the index is damaged or foreign.
  MapService(MapServiceConfig config, spdlog::logger& log);
  /// Saves what is pending, then stops the writer.
  ~MapService() override;
  MapService(const MapService&) = delete;
  MapService& operator=(const MapService&) = delete;

  // pipeline::TileBackend (called from the local map's thread)
  [[nodiscard]] bool has(pipeline::TileKey key) override;
  [[nodiscard]] std::optional<pipeline::Tile> fetch(pipeline::TileKey key) override;
  void changed(std::vector<std::shared_ptr<const pipeline::Tile>> tiles, std::vector<pipeline::TileKey> evicted) override;

  /// Writes every pending tile now and waits for it (shutdown).
  void save_now();
  /// What to do next on pceslam/map_tile. The writer keeps the tiles in RAM registered (its
  /// TRANSIENT_LOCAL history holds their last version for late subscribers) and no others, so
  /// its memory is bounded like the pipeline's.
  struct Publication {
    std::vector<std::shared_ptr<const pipeline::Tile>> write;  ///< in this order
    std::vector<pipeline::TileKey> unregister;                 ///< after the writes: tiles not in RAM
    std::size_t again_left = 0;                                ///< tiles still to write again
  };
  /// Since the last call: the tiles that changed or came into RAM (the latest version of each),
  /// and the tiles that left RAM, to unregister. Then, after republish(), tiles not in RAM (from
  /// the pending ones or disk, at most `max_again` per call) to write and unregister at once.
  [[nodiscard]] Publication take_for_publishing(std::size_t max_again);
  /// A subscriber joined: it has the registered tiles from the writer's history, and gets every
  /// other tile (stored, or left RAM and not yet written) written again by the next calls.
  /// Returns how many that is. Until the subscriber has surely answered the writer's first
  /// heartbeat (kJoinSettle), nothing is written again, and tiles leaving RAM are unregistered
  /// and written again afterwards: Cyclone serves a reader that has not answered yet only from
  /// the writer's history, so a tile unregistered meanwhile would never reach it.
  std::size_t republish();
  static constexpr std::chrono::milliseconds kJoinSettle{2000};
  /// The tiles in the pipeline's RAM as last seen (for the point cloud near the vehicle).
  [[nodiscard]] std::vector<std::shared_ptr<const pipeline::Tile>> in_ram() const;
  /// True when the directory held a map at start.
  [[nodiscard]] bool had_map() const noexcept { return had_map_; }
  /// Where the map is on the Earth, when GPS has placed it.
  [[nodiscard]] std::optional<pipeline::GeoFrame> origin() const;
  /// Places the map on the Earth; written to the index at once (kept for the next save when the
  /// write fails). The index's new origin revision, or why it was not written (read-only or in
  /// RAM only, or the write failed: counted as a save error).
  [[nodiscard]] drivers::Result<std::uint64_t, drivers::Error> set_origin(const pipeline::GeoFrame& origin, std::string_view source = "fixes");
  /// The pipeline numbered sweeps up to `count` - 1 (SweepResult::map_sweep): stored with the
  /// next save (MapInfo::sweeps), so that a run continuing the map numbers on from there.
  void note_sweeps(std::uint32_t count);
  /// Moves the stored map to `target` and, when given, its frame to `origin` on the Earth
  /// (store::TileStore::correct), after the pipeline has let go of it (every tile saved); a map in
  /// RAM only or read-only is an Error, as is a failed write (counted as a save error).
  [[nodiscard]] drivers::Result<store::CorrectionReport, drivers::Error> correct(
      const store::SweepCorrections& target, const std::optional<pipeline::GeoFrame>& origin,
      const std::function<void(std::size_t, std::size_t)>& progress = {});
  /// While a run goes on: at each save the writer asks `source` for the back end's estimate to
  /// keep with the map (store::TileStore::keep_pending; nothing when it returns none), so that a
  /// run killed before its stop leaves a map that apply_pending() moves at the next start. The
  /// source runs on the writer's thread. Empty: nothing is kept.
  void keep_corrections_from(std::function<std::optional<store::PendingCorrection>()> source);
  /// While a run goes on: at each save the writer asks `source` for the keyframes the back end
  /// kept for loops since (pipeline::Backend::take_kept_keyframes) and stores them with the map
  /// once kKeyframesPerChunk have come, and at the last save (save_now) all that are left, as a
  /// chunk the index names (store::TileStore::write_keyframes_file). Empty: none are stored.
  void keep_keyframes_from(std::function<std::vector<pipeline::KeptKeyframe>()> source);
  static constexpr std::size_t kKeyframesPerChunk = 50;
  static constexpr std::size_t kKeyframesWaiting = 20 * kKeyframesPerChunk;  ///< 5 km of them, some 35 MB
  /// The keyframes stored with the map, in its frame (store::TileStore::keyframes); none when
  /// there are none, the map is in RAM only, or they cannot be read (logged: the map is used
  /// all the same, and a continued run closes no loop against them).
  [[nodiscard]] std::vector<pipeline::KeptKeyframe> stored_keyframes() const;
  /// What a run that did not stop left pending in the map (store::TileStore::pending).
  [[nodiscard]] std::optional<store::PendingCorrection> pending() const;
  /// Why what a run left pending could not be read (store::TileStore::pending_error).
  [[nodiscard]] std::string pending_error() const;
  /// At start, before the pipeline: moves the map to what is pending (TileStore::apply_pending).
  /// None when nothing is pending; an Error when the move failed: what was pending is then dropped
  /// (the sweeps this run adds would otherwise be moved with it), and the map stays as it is.
  [[nodiscard]] drivers::Result<std::optional<store::CorrectionReport>, drivers::Error> apply_pending(
      const std::function<void(std::size_t, std::size_t)>& progress = {});
  [[nodiscard]] bool persistent() const noexcept { return store_ != nullptr; }
  [[nodiscard]] bool read_only() const noexcept { return config_.read_only; }
  [[nodiscard]] const store::MapInfo& info() const noexcept { return config_.info; }

  struct Stats {
    std::size_t tiles_stored = 0;    ///< named by the index
    std::size_t tiles_pending = 0;   ///< changed, not yet written
    std::uint64_t tiles_written = 0;
    std::uint64_t saves = 0;
    std::uint64_t save_errors = 0;
    /// Empty while the map is being saved; else why the last save failed (the map is not being
    /// saved: the changed tiles stay in RAM and the save is tried again after retry_in_s).
    std::string not_saving;
    double retry_in_s = 0;
    std::uint64_t tiles_damaged = 0; ///< stored tiles that could not be read (skipped)
    std::uint64_t corrections_kept = 0;  ///< the back end's estimates kept with the map (keep_corrections_from)
    std::uint64_t keyframes_stored = 0;  ///< keyframes this run stored with the map (keep_keyframes_from)
    std::uint64_t keyframes_dropped = 0;  ///< not stored: more than kKeyframesWaiting waited while the saves failed
    std::uint64_t disk_bytes = 0;
  };
  [[nodiscard]] Stats stats() const;

 private:
  void writer(std::stop_token stop);
  /// One save of every pending tile; a write that fails stops it and what was written before is
  /// committed (a disk with room for some tiles keeps those). A failure is logged once until a
  /// save succeeds again (or fails for another reason), and tried again after a back-off.
  void save_pending(bool last = false);
  /// How long the writer waits before the next save: the save period, doubled for each save that
  /// failed in a row up to kMaxBackoff or 16 periods.
  [[nodiscard]] std::chrono::milliseconds next_wait() const;
  static constexpr std::chrono::seconds kMaxBackoff{60};
  /// A stored tile that cannot be read: skipped from now on, counted and logged (under mutex_).
  void mark_damaged(pipeline::TileKey key, const std::string& why);

  MapServiceConfig config_;
  spdlog::logger& log_;
  std::unique_ptr<store::TileStore> store_;
  bool had_map_ = false;

  mutable std::mutex mutex_;  ///< everything below, and store_'s reads and commits
  std::condition_variable_any cv_;
  std::map<pipeline::TileKey, std::shared_ptr<const pipeline::Tile>> pending_;    ///< to write
  std::map<pipeline::TileKey, std::shared_ptr<const pipeline::Tile>> publish_;    ///< to publish
  std::set<pipeline::TileKey> left_ram_;                                          ///< to unregister
  std::set<pipeline::TileKey> again_;                                             ///< to write and unregister
  std::chrono::steady_clock::time_point joined_at_{};                             ///< the last republish()
  std::map<pipeline::TileKey, std::shared_ptr<const pipeline::Tile>> ram_;        ///< in the pipeline's RAM
  std::set<pipeline::TileKey> damaged_;
  std::uint32_t sweeps_ = 0;  ///< note_sweeps()
  std::function<std::optional<store::PendingCorrection>()> keep_source_;  ///< keep_corrections_from()
  std::function<std::vector<pipeline::KeptKeyframe>()> keyframe_source_;  ///< keep_keyframes_from()
  /// Keyframes taken from the source and not stored yet (save_mutex_: the saves' alone).
  std::vector<pipeline::KeptKeyframe> keyframes_waiting_;
  Stats stats_;
  std::uint64_t failed_in_row_ = 0;
  std::chrono::steady_clock::time_point failing_since_{};
  std::chrono::steady_clock::time_point next_save_{};
  std::string logged_failure_;  ///< the last save failure logged, and when
  std::chrono::steady_clock::time_point logged_at_{};
  bool told_failing_ = false;  ///< a failure was logged and the recovery not yet
  static constexpr std::chrono::seconds kLogAgain{60};
  std::mutex save_mutex_;  ///< one save at a time (writer thread or save_now)
  std::jthread writer_;
};

}  // namespace pceslam::daemon
