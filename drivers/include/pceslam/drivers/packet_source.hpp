#pragma once
/// One interface for every packet input: live UDP and pcap replay run the same code after it.
#include <array>
#include <cstdint>
#include <span>
#include <string>

#include "pceslam/drivers/bytes.hpp"
#include "pceslam/drivers/counters.hpp"

namespace pceslam::drivers {

inline constexpr std::size_t kMaxDatagram = 2048;  ///< larger datagrams are counted as bad_size

/// Which stream a datagram belongs to.
enum class Stream : std::uint8_t { data, position, other };

/// One UDP payload as received. Fixed-size so that queues and batches preallocate.
struct Datagram {
  std::array<std::uint8_t, kMaxDatagram> bytes{};
  std::uint32_t size = 0;          ///< payload bytes held (at most kMaxDatagram)
  std::uint32_t wire_size = 0;     ///< payload bytes on the wire (larger when truncated)
  std::uint16_t dst_port = 0;
  Stream stream = Stream::other;
  std::int64_t receive_ns = 0;     ///< kernel receive time (live) or capture time (pcap), ns since epoch
  [[nodiscard]] Bytes payload() const noexcept { return {bytes.data(), size}; }
};

/// Ports that tell the two streams apart.
struct PortConfig {
  std::uint16_t data_port = 2368;
  std::uint16_t position_port = 8308;
  [[nodiscard]] Stream classify(std::uint16_t port) const noexcept {
    if (port == data_port) return Stream::data;
    if (port == position_port) return Stream::position;
    return Stream::other;
  }
};

/// Counters every source keeps.
struct SourceStats {
  std::uint64_t datagrams = 0;   ///< handed out
  DropCounters drops;            ///< dropped inside the source, by reason
  std::string warning;           ///< the last non-fatal problem (a truncated last record, ...)
  /// Why the source ended before its end (a damaged record in the middle of a capture: the rest
  /// of the file is not read); empty when it read all there was. A program that reads the source
  /// through reports it as an error.
  std::string error;
};

/// A stream of datagrams. Construction opens the source or throws std::runtime_error
/// naming what failed; it is never left half-open.
class PacketSource {
 public:
  virtual ~PacketSource() = default;
  PacketSource() = default;
  PacketSource(const PacketSource&) = delete;
  PacketSource& operator=(const PacketSource&) = delete;

  /// Fills up to out.size() datagrams and returns how many. Live sources wait at most
  /// about 100 ms for the first one; 0 then means "nothing yet" unless at_end().
  virtual std::size_t read(std::span<Datagram> out) = 0;
  /// No more datagrams will come (end of file, or stopped).
  [[nodiscard]] virtual bool at_end() const = 0;
  /// Asks a blocking read() to return; safe from any thread.
  virtual void stop() {}
  [[nodiscard]] virtual SourceStats stats() const = 0;
};

}  // namespace pceslam::drivers
