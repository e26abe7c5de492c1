#pragma once
/// VLP-16 / HDL-32E data packets (UDP 2368, 1206-byte payload; VLP-16 manual section 9.3).
#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "pceslam/drivers/bytes.hpp"
#include "pceslam/drivers/counters.hpp"
#include "pceslam/drivers/point.hpp"
#include "pceslam/drivers/result.hpp"
#include "pceslam/drivers/sensor_model.hpp"

namespace pceslam::drivers {

inline constexpr std::size_t kDataPacketSize = 1206;
inline constexpr std::size_t kBlocksPerPacket = 12;
inline constexpr std::size_t kChannelsPerBlock = 32;
inline constexpr std::size_t kBlockSize = 100;            ///< 2 flag + 2 azimuth + 32 x 3
inline constexpr std::size_t kStampOffset = 1200;         ///< u32 us past the hour
inline constexpr std::size_t kReturnModeOffset = 1204;
inline constexpr std::size_t kProductOffset = 1205;
inline constexpr std::uint16_t kBlockFlag = 0xEEFF;       ///< bytes FF EE read little-endian
inline constexpr std::uint16_t kAzimuthLimit = 36000;     ///< 0.01 degree units, exclusive
inline constexpr std::uint32_t kMicrosPerHour = 3'600'000'000U;
inline constexpr double kDistanceUnitM = 0.002;            ///< 2 mm per LSB

/// The fixed fields of a data packet, checked.
struct DataPacketHeader {
  std::array<std::uint16_t, kBlocksPerPacket> azimuth_cdeg{};  ///< per block, at its first firing
  std::uint32_t stamp_us = 0;        ///< microseconds past the top of the hour (first firing of block 0)
  std::uint8_t return_mode_byte = 0; ///< raw byte 1204
  std::uint8_t product_byte = 0;     ///< raw byte 1205
  /// The return mode from byte 1204, or inferred from paired azimuths when the byte is unknown
  /// (firmware before 3.0.29.0 leaves the factory bytes 0).
  ReturnMode return_mode = ReturnMode::strongest;
};

/// Checks size, flags, azimuths and stamp; never reads past `payload`.
[[nodiscard]] Result<DataPacketHeader> parse_data_packet(Bytes payload) noexcept;

/// How a channel's azimuth is taken between two block azimuths.
enum class AzimuthInterpolation : std::uint8_t {
  per_laser,     ///< by each laser's firing time (VLP-16 manual 9.5; ROS velodyne, nebula): the default
  per_sequence,  ///< one azimuth per firing sequence (VeloView 2014; HDL-32E: the block azimuth)
};

/// Decoder settings (units in the names).
struct DecoderConfig {
  AzimuthInterpolation interpolation = AzimuthInterpolation::per_laser;
  double min_range_m = 0.4;     ///< returns closer than this are dropped (the housing is ~0.1 m)
  double max_range_m = 130.0;   ///< returns farther than this are dropped (VLP-16 rated 100 m)
  bool vertical_offsets = true; ///< add the per-laser vertical offset (VLP-16 manual Table 9-1)
};

/// Turns checked packets into points; tables precomputed for one model. Not thread-safe
/// per instance (it is cheap to have one per thread).
class DataPacketDecoder {
 public:
  DataPacketDecoder(SensorModel model, const DecoderConfig& config);

  [[nodiscard]] SensorModel model() const noexcept { return table_.model; }
  [[nodiscard]] const LaserTable& table() const noexcept { return table_; }

  /// Appends the points of blocks [block_begin, block_end) to `out`, in time order.
  /// `stamp_ns` is the absolute time of the packet stamp. In dual mode the range must
  /// start and end on a block pair. Dropped points are counted in `drops`.
  void decode(const DataPacketHeader& header, Bytes payload, std::int64_t stamp_ns,
              std::size_t block_begin, std::size_t block_end, std::vector<Point>& out,
              DropCounters& drops) const;

  /// Time of block `b`'s first firing relative to the packet stamp, in ns.
  [[nodiscard]] std::int64_t block_offset_ns(ReturnMode mode, std::size_t b) const noexcept;

 private:
  struct Channel {
    float cos_elev, sin_elev, z_offset_m, azimuth_fraction;
    std::uint16_t ring;
    std::int32_t time_offset_ns;  ///< within the block
  };
  void decode_single(const DataPacketHeader& h, Bytes p, std::int64_t stamp_ns, std::size_t b0,
                     std::size_t b1, std::vector<Point>& out, DropCounters& drops) const;
  void decode_dual(const DataPacketHeader& h, Bytes p, std::int64_t stamp_ns, std::size_t b0,
                   std::size_t b1, std::vector<Point>& out, DropCounters& drops) const;
  [[nodiscard]] float block_gap_cdeg(const DataPacketHeader& h, std::size_t b, std::size_t step) const noexcept;

  LaserTable table_;
  DecoderConfig config_;
  std::uint32_t min_raw_ = 0, max_raw_ = 0;  ///< range limits in 2 mm units
  std::array<Channel, kChannelsPerBlock> channels_{};
  double block_duration_ns_ = 0.0;
};

}  // namespace pceslam::drivers
