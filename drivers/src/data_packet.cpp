#include "pceslam/drivers/data_packet.hpp"

#include <cmath>
#include <numbers>

namespace pceslam::drivers {
namespace {

constexpr double kCdegToRad = std::numbers::pi / 18000.0;

/// sin and cos at every 0.01 degree; values between use a first-order correction, whose
/// error (< 4e-9 for half a step) is far below the 2 mm range resolution at 130 m.
struct TrigTable {
  std::array<float, kAzimuthLimit + 1> sin_v{};
  std::array<float, kAzimuthLimit + 1> cos_v{};
  TrigTable() {
    for (std::size_t i = 0; i <= kAzimuthLimit; ++i) {
      const double a = static_cast<double>(i) * kCdegToRad;
      sin_v[i] = static_cast<float>(std::sin(a));
      cos_v[i] = static_cast<float>(std::cos(a));
    }
  }
};
const TrigTable kTrig;

/// sin and cos of an azimuth in 0.01 degree, any value in [0, 72000).
inline void sincos_cdeg(float az_cdeg, float& s, float& c) noexcept {
  if (az_cdeg >= static_cast<float>(kAzimuthLimit)) az_cdeg -= static_cast<float>(kAzimuthLimit);
  auto i = static_cast<std::size_t>(az_cdeg);
  if (i >= kAzimuthLimit) i = kAzimuthLimit - 1;
  const float d = (az_cdeg - static_cast<float>(i)) * static_cast<float>(kCdegToRad);
  const float si = kTrig.sin_v[i];
  const float ci = kTrig.cos_v[i];
  s = si + d * ci;
  c = ci - d * si;
}

}  // namespace

Result<DataPacketHeader> parse_data_packet(Bytes p) noexcept {
  if (p.size() != kDataPacketSize) return DropReason::bad_size;
  DataPacketHeader h;
  for (std::size_t b = 0; b < kBlocksPerPacket; ++b) {
    if (read_u16_le(p, b * kBlockSize) != kBlockFlag) return DropReason::bad_flag;
    const std::uint16_t az = read_u16_le(p, b * kBlockSize + 2);
    if (az >= kAzimuthLimit) return DropReason::bad_azimuth;
    h.azimuth_cdeg[b] = az;
  }
  h.stamp_us = read_u32_le(p, kStampOffset);
  if (h.stamp_us >= kMicrosPerHour) return DropReason::bad_timestamp;
  h.return_mode_byte = p[kReturnModeOffset];
  h.product_byte = p[kProductOffset];
  switch (h.return_mode_byte) {
    case static_cast<std::uint8_t>(ReturnMode::strongest): h.return_mode = ReturnMode::strongest; break;
    case static_cast<std::uint8_t>(ReturnMode::last): h.return_mode = ReturnMode::last; break;
    case static_cast<std::uint8_t>(ReturnMode::dual): h.return_mode = ReturnMode::dual; break;
    default: {
      // Old firmware: dual packets carry each azimuth twice in a row (blocks 2k and 2k+1).
      bool paired = true;
      for (std::size_t b = 0; b < kBlocksPerPacket; b += 2) paired = paired && h.azimuth_cdeg[b] == h.azimuth_cdeg[b + 1];
      h.return_mode = paired ? ReturnMode::dual : ReturnMode::strongest;
    }
  }
  return h;
}

DataPacketDecoder::DataPacketDecoder(SensorModel model, const DecoderConfig& config)
    : table_(laser_table(model)), config_(config) {
  min_raw_ = static_cast<std::uint32_t>(std::ceil(std::max(config.min_range_m, 0.0) / kDistanceUnitM));
  if (min_raw_ == 0) min_raw_ = 1;  // raw 0 is "no return", counted separately
  max_raw_ = static_cast<std::uint32_t>(std::floor(std::min(config.max_range_m, 131.07) / kDistanceUnitM));
  block_duration_ns_ = table_.firing_period_us * static_cast<double>(table_.sequences_per_block) * 1e3;
  for (std::size_t c = 0; c < kChannelsPerBlock; ++c) {
    const std::size_t laser = c % table_.lasers;
    const std::size_t sequence = c / table_.lasers;
    const double elev = table_.elevation_deg[laser] * std::numbers::pi / 180.0;
    // VLP-16 manual section 9.5: time of channel c = 55.296 us x sequence + 2.304 us x laser.
    const double t_us = table_.firing_period_us * static_cast<double>(sequence) +
                        table_.laser_spacing_us * static_cast<double>(laser);
    Channel& ch = channels_[c];
    ch.cos_elev = static_cast<float>(std::cos(elev));
    ch.sin_elev = static_cast<float>(std::sin(elev));
    ch.z_offset_m = config.vertical_offsets ? static_cast<float>(table_.vertical_offset_m[laser]) : 0.0F;
    ch.ring = table_.ring[laser];
    ch.time_offset_ns = static_cast<std::int32_t>(std::lround(t_us * 1e3));
    const double sequence_us = table_.firing_period_us * static_cast<double>(sequence);
    const double interp_us = config.interpolation == AzimuthInterpolation::per_laser ? t_us : sequence_us;
    ch.azimuth_fraction = static_cast<float>(interp_us * 1e3 / block_duration_ns_);
  }
}

std::int64_t DataPacketDecoder::block_offset_ns(ReturnMode mode, std::size_t b) const noexcept {
  const std::size_t firing = mode == ReturnMode::dual ? b / 2 : b;
  return std::llround(block_duration_ns_ * static_cast<double>(firing));
}

float DataPacketDecoder::block_gap_cdeg(const DataPacketHeader& h, std::size_t b, std::size_t step) const noexcept {
  // Azimuth advance from this firing to the next (RD/NB); the last firing reuses the one before.
  std::size_t from = b;
  if (b + step >= kBlocksPerPacket) from = b - step;
  const int gap = (static_cast<int>(h.azimuth_cdeg[from + step]) - static_cast<int>(h.azimuth_cdeg[from]) +
                   static_cast<int>(kAzimuthLimit)) % static_cast<int>(kAzimuthLimit);
  // A gap beyond 5 degrees per firing is no rotation the sensor makes (20 Hz gives 0.8):
  // a lost interior firing or a corrupt azimuth; do not smear points across it.
  return gap > 500 ? 0.0F : static_cast<float>(gap);
}

void DataPacketDecoder::decode(const DataPacketHeader& h, Bytes p, std::int64_t stamp_ns, std::size_t b0,
                               std::size_t b1, std::vector<Point>& out, DropCounters& drops) const {
  if (b1 > kBlocksPerPacket) b1 = kBlocksPerPacket;
  if (b0 >= b1) return;
  if (h.return_mode == ReturnMode::dual) {
    decode_dual(h, p, stamp_ns, b0, b1, out, drops);
  } else {
    decode_single(h, p, stamp_ns, b0, b1, out, drops);
  }
}

void DataPacketDecoder::decode_single(const DataPacketHeader& h, Bytes p, std::int64_t stamp_ns, std::size_t b0,
                                      std::size_t b1, std::vector<Point>& out, DropCounters& drops) const {
  const std::uint8_t flag = h.return_mode == ReturnMode::last ? static_cast<std::uint8_t>(ReturnFlag::last)
                                                              : static_cast<std::uint8_t>(ReturnFlag::strongest);
  std::uint64_t zero = 0, near = 0, far = 0;
  const std::size_t start = out.size();
  out.resize(start + (b1 - b0) * kChannelsPerBlock);
  Point* dst = out.data() + start;
  for (std::size_t b = b0; b < b1; ++b) {
    const float az0 = static_cast<float>(h.azimuth_cdeg[b]);
    const float gap = block_gap_cdeg(h, b, 1);
    const std::int64_t block_ns = stamp_ns + block_offset_ns(h.return_mode, b);
    const std::size_t base = b * kBlockSize + 4;
    for (std::size_t c = 0; c < kChannelsPerBlock; ++c) {
      const std::uint32_t raw = read_u16_le(p, base + 3 * c);
      if (raw < min_raw_ || raw > max_raw_) {
        zero += raw == 0;
        near += raw != 0 && raw < min_raw_;
        far += raw > max_raw_;
        continue;
      }
      const Channel& ch = channels_[c];
      float s = 0.0F, co = 0.0F;
      sincos_cdeg(az0 + gap * ch.azimuth_fraction, s, co);
      const float r = static_cast<float>(raw) * static_cast<float>(kDistanceUnitM);
      const float xy = r * ch.cos_elev;
      // Manual frame: x = xy sin(a) (right), y = xy cos(a) (forward); ours is x forward, y left.
      dst->x = xy * co;
      dst->y = -xy * s;
      dst->z = r * ch.sin_elev + ch.z_offset_m;
      dst->intensity = p[base + 3 * c + 2];
      dst->return_type = flag;
      dst->ring = ch.ring;
      dst->stamp_ns = block_ns + ch.time_offset_ns;
      ++dst;
    }
  }
  out.resize(static_cast<std::size_t>(dst - out.data()));
  drops.add(DropReason::zero_range, zero);
  drops.add(DropReason::below_min_range, near);
  drops.add(DropReason::above_max_range, far);
}

void DataPacketDecoder::decode_dual(const DataPacketHeader& h, Bytes p, std::int64_t stamp_ns, std::size_t b0,
                                    std::size_t b1, std::vector<Point>& out, DropCounters& drops) const {
  // VLP-16 manual section 9.3.2: blocks 2k (last return) and 2k+1 (strongest, or second
  // strongest when the strongest is also the last) share one firing.
  b0 -= b0 % 2;
  std::uint64_t zero = 0, near = 0, far = 0;
  const std::size_t start = out.size();
  out.resize(start + (b1 - b0 + 1) * kChannelsPerBlock);
  Point* dst = out.data() + start;
  const auto emit = [&](std::uint32_t raw, std::uint8_t refl, std::uint8_t flags, const Channel& ch, float s,
                        float co, std::int64_t t) {
    if (raw < min_raw_ || raw > max_raw_) {
      zero += raw == 0;
      near += raw != 0 && raw < min_raw_;
      far += raw > max_raw_;
      return;
    }
    const float r = static_cast<float>(raw) * static_cast<float>(kDistanceUnitM);
    const float xy = r * ch.cos_elev;
    dst->x = xy * co;
    dst->y = -xy * s;
    dst->z = r * ch.sin_elev + ch.z_offset_m;
    dst->intensity = refl;
    dst->return_type = flags;
    dst->ring = ch.ring;
    dst->stamp_ns = t;
    ++dst;
  };
  for (std::size_t b = b0; b < b1 && b + 1 < kBlocksPerPacket; b += 2) {
    const float az0 = static_cast<float>(h.azimuth_cdeg[b]);
    const float gap = block_gap_cdeg(h, b, 2);
    const std::int64_t block_ns = stamp_ns + block_offset_ns(ReturnMode::dual, b);
    const std::size_t last_base = b * kBlockSize + 4;
    const std::size_t other_base = (b + 1) * kBlockSize + 4;
    for (std::size_t c = 0; c < kChannelsPerBlock; ++c) {
      const Channel& ch = channels_[c];
      float s = 0.0F, co = 0.0F;
      sincos_cdeg(az0 + gap * ch.azimuth_fraction, s, co);
      const std::int64_t t = block_ns + ch.time_offset_ns;
      const std::uint32_t raw_last = read_u16_le(p, last_base + 3 * c);
      const std::uint8_t refl_last = p[last_base + 3 * c + 2];
      const std::uint32_t raw_other = read_u16_le(p, other_base + 3 * c);
      const std::uint8_t refl_other = p[other_base + 3 * c + 2];
      if (raw_last == raw_other || raw_last == 0 || raw_other == 0) {
        // One return: the sensor repeats it in both blocks, or one block is empty. It is both
        // the last and the strongest.
        const bool in_last = raw_last != 0;
        emit(in_last ? raw_last : raw_other, in_last ? refl_last : refl_other, ReturnFlag::last | ReturnFlag::strongest,
             ch, s, co, t);
        continue;
      }
      // Two returns. The odd block holds the strongest, unless the last return is the strongest;
      // then it holds the second strongest. On equal reflectivity the odd block keeps its
      // default role (strongest), as nebula decides too.
      const bool last_is_strongest = refl_last > refl_other;
      emit(raw_last, refl_last,
           last_is_strongest ? ReturnFlag::last | ReturnFlag::strongest : static_cast<std::uint8_t>(ReturnFlag::last),
           ch, s, co, t);
      emit(raw_other, refl_other,
           static_cast<std::uint8_t>(last_is_strongest ? ReturnFlag::second_strongest : ReturnFlag::strongest), ch, s,
           co, t);
    }
  }
  out.resize(static_cast<std::size_t>(dst - out.data()));
  drops.add(DropReason::zero_range, zero);
  drops.add(DropReason::below_min_range, near);
  drops.add(DropReason::above_max_range, far);
}

}  // namespace pceslam::drivers
