#pragma once
/// Data and position packets in, sweeps and GPS fixes out.
#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <optional>
#include <vector>

#include "pceslam/drivers/counters.hpp"
#include "pceslam/drivers/data_packet.hpp"
#include "pceslam/drivers/sweep.hpp"
#include "pceslam/drivers/time_resolver.hpp"

namespace pceslam::drivers {

/// Settings of the sweep assembler (units in the names).
struct AssemblerConfig {
  /// The model to decode as; nullopt: from the product byte, and for the ambiguous 0x21 (early
  /// VLP-16 firmware reports it too) from the packet period: 1327 us VLP-16 (664 dual), 553 us HDL-32E.
  std::optional<SensorModel> model;
  DecoderConfig decoder;
  double cut_azimuth_deg = 0.0;      ///< a sweep starts where the block azimuth crosses this (sensor convention: clockwise from forward)
  /// Packets held back to put reordered ones in place; each costs 1.33 ms of latency on a
  /// VLP-16. 0: a sensor wired to the PC (or a capture of one) does not reorder its packets, and
  /// one that arrives late anyway is dropped and counted (drops "late"), the cut packet completes
  /// its sweep at once. Set 2 or more behind switches that reorder (8 = 10.6 ms at 754/s).
  std::size_t reorder_window = 0;
  bool emit_partial = false;         ///< also hand on the partial first and trailing sweeps (flagged partial)
  double max_time_jump_s = 1.0;      ///< a stamp this far from the stream is dropped ...
  std::size_t jump_confirmations = 8;///< ... unless this many consecutive packets agree with it (sensor restart)
};

/// Running totals of one assembler.
struct DriverStats {
  std::uint64_t data_packets = 0;      ///< accepted (parsed) data packets
  std::uint64_t position_packets = 0;  ///< accepted position packets
  std::uint64_t sweeps = 0;            ///< complete sweeps handed on
  std::uint64_t partial_sweeps = 0;    ///< partial sweeps (handed on only with emit_partial)
  std::uint64_t points = 0;            ///< points in the sweeps handed on
  std::uint64_t gaps = 0, missing_packets = 0, duplicates = 0, out_of_order = 0, late = 0;
  std::uint64_t time_jumps = 0;        ///< confirmed discontinuities of the sensor clock
  std::uint64_t time_rebases = 0;      ///< GPS anchored the clock to another hour than the host's
  std::uint64_t rmc_sentences = 0, gga_sentences = 0, valid_fixes = 0;
  std::optional<PpsStatus> pps;        ///< last PPS status seen
  std::optional<SensorModel> model;
  std::optional<ReturnMode> return_mode;
  std::uint8_t product_byte = 0;
  double rpm = 0.0;                    ///< last measured rotation rate
  bool gps_time = false;               ///< absolute time is anchored on GPS
  DropCounters drops;
};

/// The sweep cut rule: true when going from block azimuth `from_cdeg` to the next block's
/// `to_cdeg` (0.01 degree, forward rotation) passes `cut_cdeg`, i.e. from < cut <= to on the circle.
[[nodiscard]] bool crosses_azimuth(std::uint16_t from_cdeg, std::uint16_t to_cdeg, std::uint16_t cut_cdeg) noexcept;

/// Orders data packets by stamp (a small reorder window), drops duplicates and late ones,
/// counts gaps, decodes them and cuts sweeps at the configured azimuth. Single-threaded:
/// one owner pushes and receives the callbacks on its own thread.
class SweepAssembler {
 public:
  using SweepSink = std::function<void(Sweep&&)>;
  using FixSink = std::function<void(const GpsFix&)>;

  SweepAssembler(const AssemblerConfig& config, SweepSink on_sweep, FixSink on_fix = {});

  /// A UDP payload from the data port; `receive_ns` is the host (or capture) time.
  void push_data(Bytes payload, std::int64_t receive_ns);
  /// A UDP payload from the position port.
  void push_position(Bytes payload, std::int64_t receive_ns);
  /// Counts a datagram dropped before it got here (a source's reason).
  void count_drop(DropReason reason, std::uint64_t n = 1) noexcept { stats_.drops.add(reason, n); }
  /// End of input: empties the reorder window and closes the last sweep (partial).
  void finish();
  /// Hands on every packet held back for reordering, and the sweep they complete, keeping the
  /// open sweep open: for a live stream gone quiet, where nothing older can come any more.
  void flush_pending();

  [[nodiscard]] const DriverStats& stats() const noexcept { return stats_; }

 private:
  std::int64_t last_receive_ns_ = 0;  ///< receive time of the newest data packet pushed
  struct Pending {
    std::array<std::uint8_t, kDataPacketSize> bytes{};
    DataPacketHeader header;
    std::int64_t stamp_ns = 0;
  };

  bool resolve_model();
  void emit_oldest();
  void process(const Pending& p);
  void close_sweep(std::int64_t end_ns, bool partial);
  void start_sweep(std::int64_t start_ns, bool partial);
  [[nodiscard]] bool accept_stamp(std::int64_t t_ns);
  /// GPS told which hour (and day) the sensor's clock is in: move every time held so far by
  /// `shift_ns` (whole hours), so that the stream goes on as one.
  void rebase(std::int64_t shift_ns);
  void update_rpm_estimate(const DataPacketHeader& h);

  AssemblerConfig config_;
  SweepSink on_sweep_;
  FixSink on_fix_;
  DriverStats stats_;
  TimeResolver clock_;
  std::optional<DataPacketDecoder> decoder_;
  std::optional<ReturnMode> mode_;
  std::uint16_t cut_cdeg_ = 0;

  std::deque<Pending> pending_;              ///< sorted by stamp, oldest first
  std::optional<std::int64_t> newest_seen_ns_;
  std::array<std::int64_t, 64> recent_{};    ///< stamps of the last emitted packets, for duplicates
  std::size_t recent_count_ = 0;
  std::optional<std::int64_t> last_emitted_ns_;
  std::optional<std::uint16_t> last_azimuth_;
  std::optional<std::int64_t> jump_candidate_ns_;
  std::size_t jump_count_ = 0;
  double rpm_estimate_ = 0.0;

  Sweep current_;
  bool sweep_open_ = false;
  std::uint64_t next_index_ = 0;
};

}  // namespace pceslam::drivers
