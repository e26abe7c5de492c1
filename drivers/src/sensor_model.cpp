#include "pceslam/drivers/sensor_model.hpp"

namespace pceslam::drivers {
namespace {

// Rings interleave: even IDs are the lower half of the fan in firing order.
constexpr std::array<std::uint16_t, kMaxLasers> kVlp16Rings{0, 8, 1, 9, 2, 10, 3, 11, 4, 12, 5, 13, 6, 14, 7, 15};

LaserTable make_vlp16() {
  LaserTable t;
  t.model = SensorModel::vlp16;
  t.lasers = 16;
  t.elevation_deg = {-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15};
  // VLP-16 manual Table 9-1 (mm); IDs 0-6 from rust-lidar-utils consts.rs (SENSORS.md section 2).
  constexpr std::array<double, 16> mm{11.2, -0.7, 9.7, -2.2, 8.1, -3.7, 6.6, -5.1,
                                      5.1,  -6.6, 3.7, -8.1, 2.2, -9.7, 0.7, -11.2};
  for (std::size_t i = 0; i < 16; ++i) t.vertical_offset_m[i] = mm[i] * 1e-3;
  t.ring = kVlp16Rings;
  // VLP-16 manual section 8.1: 2.304 us between lasers, 16 x 2.304 + 18.432 us recharge = 55.296 us.
  t.laser_spacing_us = 2.304;
  t.firing_period_us = 55.296;
  t.sequences_per_block = 2;
  return t;
}

LaserTable make_vlp16_hires() {
  LaserTable t = make_vlp16();
  t.model = SensorModel::vlp16_hires;
  // Puck Hi-Res: 16 beams over +-10 degrees, 1.333 degree spacing, same firing timing.
  t.elevation_deg = {-10, 0.667, -8.667, 2, -7.333, 3.333, -6, 4.667,
                     -4.667, 6, -3.333, 7.333, -2, 8.667, -0.667, 10};
  constexpr std::array<double, 16> mm{7.4, -0.9, 6.5, -1.8, 5.5, -2.7, 4.6, -3.7,
                                      3.7, -4.6, 2.7, -5.5, 1.8, -6.5, 0.9, -7.4};
  for (std::size_t i = 0; i < 16; ++i) t.vertical_offset_m[i] = mm[i] * 1e-3;
  return t;
}

LaserTable make_hdl32e() {
  LaserTable t;
  t.model = SensorModel::hdl32e;
  t.lasers = 32;
  t.elevation_deg = {-30.67, -9.33, -29.33, -8,    -28,   -6.67, -26.67, -5.33, -25.33, -4,    -24,
                     -2.67,  -22.67, -1.33, -21.33, 0,     -20,   1.33,   -18.67, 2.67,  -17.33, 4,
                     -16,    5.33,  -14.67, 6.67,  -13.33, 8,     -12,    9.33,   -10.67, 10.67};
  for (std::size_t i = 0; i < 32; ++i) {
    t.ring[i] = static_cast<std::uint16_t>(i % 2 == 0 ? i / 2 : 16 + i / 2);
  }
  // HDL-32E manual: 1.152 us between lasers, 32 x 1.152 + 9.216 us = 46.08 us per firing.
  t.laser_spacing_us = 1.152;
  t.firing_period_us = 46.08;
  t.sequences_per_block = 1;
  return t;
}

const LaserTable kVlp16 = make_vlp16();
const LaserTable kVlp16HiRes = make_vlp16_hires();
const LaserTable kHdl32e = make_hdl32e();

}  // namespace

double LaserTable::packet_period_us(ReturnMode mode) const noexcept {
  const double blocks = mode == ReturnMode::dual ? 6.0 : 12.0;
  return blocks * firing_period_us * static_cast<double>(sequences_per_block);
}

const LaserTable& laser_table(SensorModel model) noexcept {
  switch (model) {
    case SensorModel::vlp16: return kVlp16;
    case SensorModel::vlp16_hires: return kVlp16HiRes;
    case SensorModel::hdl32e: return kHdl32e;
  }
  return kVlp16;
}

std::string_view to_string(SensorModel m) noexcept {
  switch (m) {
    case SensorModel::vlp16: return "VLP-16";
    case SensorModel::vlp16_hires: return "VLP-16-HiRes";
    case SensorModel::hdl32e: return "HDL-32E";
  }
  return "unknown";
}

std::string_view to_string(ReturnMode m) noexcept {
  switch (m) {
    case ReturnMode::strongest: return "strongest";
    case ReturnMode::last: return "last";
    case ReturnMode::dual: return "dual";
  }
  return "unknown";
}

std::optional<SensorModel> parse_sensor_model(std::string_view s) noexcept {
  if (s == "vlp16" || s == "VLP-16" || s == "puck-lite") return SensorModel::vlp16;
  if (s == "vlp16-hires" || s == "puck-hires" || s == "VLP-16-HiRes") return SensorModel::vlp16_hires;
  if (s == "hdl32e" || s == "HDL-32E") return SensorModel::hdl32e;
  return std::nullopt;
}

std::optional<SensorModel> model_from_product(std::uint8_t product) noexcept {
  switch (static_cast<ProductId>(product)) {
    case ProductId::vlp16: return SensorModel::vlp16;
    case ProductId::puck_hires: return SensorModel::vlp16_hires;
    case ProductId::hdl32e: return SensorModel::hdl32e;
    default: return std::nullopt;
  }
}

}  // namespace pceslam::drivers
