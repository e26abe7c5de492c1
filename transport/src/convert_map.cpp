// Map tiles and ROS 2 point clouds to and from the idlc-generated C structs.
#include <bit>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include "convert.hpp"

namespace pceslam::transport::detail {
namespace {

// PointCloud2 data is copied float by float with memcpy: right only on a little-endian host,
// which is also what is_bigendian = false promises to the subscribers.
static_assert(std::endian::native == std::endian::little, "PointCloud2 conversion assumes a little-endian host");

// sensor_msgs/PointField datatype constants (SENSORS.md section 7).
constexpr std::uint8_t float32_type = 7;
constexpr std::uint32_t float_bytes = 4;
constexpr std::uint32_t cloud_point_step = 16;  // x y z intensity
constexpr std::array<const char*, 4> cloud_fields = {"x", "y", "z", "intensity"};

std::string cloud_error(const std::string& what) { return "pceslam transport: rt/pceslam/map: " + what; }

/// Fits `n` in a uint32 sequence length, or throws std::invalid_argument naming `what`.
std::uint32_t length32(std::size_t n, const char* what) {
  if (n > std::numeric_limits<std::uint32_t>::max())
    throw std::invalid_argument(std::string("pceslam transport: ") + what + " has more than 2^32 - 1 elements");
  return static_cast<std::uint32_t>(n);
}

/// The field named `name`, checked to be one float32 inside a point; throws std::runtime_error.
const sensor_msgs_msg_dds__PointField_& float_field(const sensor_msgs_msg_dds__PointCloud2_& m, const char* name) {
  std::string names;
  for (std::uint32_t i = 0; i < m.fields_._length; ++i) {
    const auto& f = m.fields_._buffer[i];
    const std::string field_name = f.name_ != nullptr ? f.name_ : "";
    if (field_name != name) {
      names += (names.empty() ? "" : ", ") + field_name;
      continue;
    }
    if (f.datatype_ != float32_type || f.count_ != 1)
      throw std::runtime_error(cloud_error("field '" + field_name + "' has datatype " + std::to_string(f.datatype_) +
                                           " and count " + std::to_string(f.count_) + ", not FLOAT32 (7) and 1"));
    if (std::uint64_t{f.offset_} + float_bytes > m.point_step_)
      throw std::runtime_error(cloud_error("field '" + field_name + "' at offset " + std::to_string(f.offset_) +
                                           " does not fit in point_step " + std::to_string(m.point_step_)));
    return f;
  }
  throw std::runtime_error(cloud_error(std::string("no field '") + name +
                                       "' (fields: " + (names.empty() ? "none" : names) +
                                       "); x, y, z and intensity as FLOAT32 are needed"));
}

/// Checks that width, height, point_step, row_step and the data's length agree; throws std::runtime_error.
void check_cloud_sizes(const sensor_msgs_msg_dds__PointCloud2_& m) {
  if (m.is_bigendian_) throw std::runtime_error(cloud_error("big-endian data is not supported"));
  const std::uint64_t row_bytes = std::uint64_t{m.width_} * m.point_step_;
  if (m.row_step_ < row_bytes)
    throw std::runtime_error(cloud_error("row_step " + std::to_string(m.row_step_) + " is less than width " +
                                         std::to_string(m.width_) + " x point_step " + std::to_string(m.point_step_)));
  // The last row needs only its points, not a whole row_step.
  const std::uint64_t needed = m.height_ == 0 ? 0 : std::uint64_t{m.row_step_} * (m.height_ - 1) + row_bytes;
  if (m.data_._length < needed)
    throw std::runtime_error(cloud_error("data has " + std::to_string(m.data_._length) + " bytes, height " +
                                         std::to_string(m.height_) + " x width " + std::to_string(m.width_) +
                                         " points need " + std::to_string(needed)));
}

float read_float(const std::uint8_t* point, const sensor_msgs_msg_dds__PointField_& f) {
  float v = 0;
  std::memcpy(&v, point + f.offset_, sizeof v);
  return v;
}

}  // namespace

pceslam_msg_MapTile to_tile_msg(const MapTileSample& tile) {
  if (tile.xyz.size() != 3 * tile.intensity.size())
    throw std::invalid_argument("pceslam transport: map tile (" + std::to_string(tile.x) + ", " +
                                std::to_string(tile.y) + ") has " + std::to_string(tile.xyz.size()) +
                                " xyz values for " + std::to_string(tile.intensity.size()) +
                                " intensities, not 3 per point");
  pceslam_msg_MapTile m{};
  m.x = tile.x;
  m.y = tile.y;
  m.version = tile.version;
  m.stamp_ns = tile.stamp_ns;
  m.tile_m = tile.tile_m;
  m.quantum_m = tile.quantum_m;
  m.z_base = tile.z_base;
  // dds_write only reads the buffers, so pointing at the const vectors is safe.
  m.xyz._maximum = m.xyz._length = length32(tile.xyz.size(), "a map tile's xyz");
  m.xyz._buffer = const_cast<std::uint16_t*>(tile.xyz.data());
  m.xyz._release = false;
  m.intensity._maximum = m.intensity._length = length32(tile.intensity.size(), "a map tile's intensity");
  m.intensity._buffer = const_cast<std::uint8_t*>(tile.intensity.data());
  m.intensity._release = false;
  return m;
}

MapTileSample from_tile_msg(const pceslam_msg_MapTile& m) {
  if (std::uint64_t{m.xyz._length} != 3 * std::uint64_t{m.intensity._length})
    throw std::runtime_error("pceslam transport: pceslam/map_tile: tile (" + std::to_string(m.x) + ", " +
                             std::to_string(m.y) + ") has " + std::to_string(m.xyz._length) + " xyz values for " +
                             std::to_string(m.intensity._length) + " intensities, not 3 per point");
  MapTileSample t;
  t.x = m.x;
  t.y = m.y;
  t.version = m.version;
  t.stamp_ns = m.stamp_ns;
  t.tile_m = m.tile_m;
  t.quantum_m = m.quantum_m;
  t.z_base = m.z_base;
  t.xyz.assign(m.xyz._buffer, m.xyz._buffer + m.xyz._length);
  t.intensity.assign(m.intensity._buffer, m.intensity._buffer + m.intensity._length);
  return t;
}

void to_cloud_msg(const MapCloudSample& cloud, CloudMsg& out) {
  if (cloud.intensity.size() != cloud.points.size())
    throw std::invalid_argument("pceslam transport: map cloud has " + std::to_string(cloud.points.size()) +
                                " points and " + std::to_string(cloud.intensity.size()) + " intensities");
  const std::uint32_t n = length32(cloud.points.size(), "a map cloud");
  if (n > std::numeric_limits<std::uint32_t>::max() / cloud_point_step)
    throw std::invalid_argument("pceslam transport: map cloud too big for one PointCloud2 (row_step is 32 bits)");
  for (std::uint32_t i = 0; i < cloud_fields.size(); ++i)
    out.fields[i] = {const_cast<char*>(cloud_fields[i]), i * float_bytes, float32_type, 1};
  out.data.resize(std::size_t{n} * cloud_point_step);
  std::uint8_t* dst = out.data.data();
  for (std::size_t i = 0; i < n; ++i, dst += cloud_point_step) {
    std::memcpy(dst, cloud.points[i].data(), 3 * float_bytes);
    std::memcpy(dst + 3 * float_bytes, &cloud.intensity[i], float_bytes);
  }
  auto& m = out.msg;
  m.header_.stamp_ = to_ros_time(cloud.stamp_ns);
  m.header_.frame_id_ = const_cast<char*>(cloud.frame_id.c_str());
  m.height_ = 1;
  m.width_ = n;
  m.fields_ = {static_cast<std::uint32_t>(out.fields.size()), static_cast<std::uint32_t>(out.fields.size()),
               out.fields.data(), false};
  m.is_bigendian_ = false;
  m.point_step_ = cloud_point_step;
  m.row_step_ = cloud_point_step * n;
  m.data_ = {static_cast<std::uint32_t>(out.data.size()), static_cast<std::uint32_t>(out.data.size()), out.data.data(),
             false};
  // The points come from the map, which holds no NaN.
  m.is_dense_ = true;
}

MapCloudSample from_cloud_msg(const sensor_msgs_msg_dds__PointCloud2_& m) {
  check_cloud_sizes(m);
  const auto& fx = float_field(m, "x");
  const auto& fy = float_field(m, "y");
  const auto& fz = float_field(m, "z");
  const auto& fi = float_field(m, "intensity");
  MapCloudSample c;
  c.stamp_ns = from_ros_time(m.header_.stamp_);
  c.frame_id = m.header_.frame_id_ != nullptr ? m.header_.frame_id_ : "";
  const std::size_t n = std::size_t{m.width_} * m.height_;
  c.points.reserve(n);
  c.intensity.reserve(n);
  for (std::uint32_t row = 0; row < m.height_; ++row) {
    const std::uint8_t* p = m.data_._buffer + std::size_t{row} * m.row_step_;
    for (std::uint32_t col = 0; col < m.width_; ++col, p += m.point_step_) {
      c.points.push_back({read_float(p, fx), read_float(p, fy), read_float(p, fz)});
      c.intensity.push_back(read_float(p, fi));
    }
  }
  return c;
}

}  // namespace pceslam::transport::detail

namespace pceslam::transport {

std::size_t serialized_size_bytes(const MapTileSample& tile) {
  // XCDR1 of pceslam::msg::MapTile, each member aligned to its own size: x y (8), version
  // stamp_ns tile_m quantum_m (8-aligned, 40), z_base (44), xyz's length (48), xyz (2 each),
  // intensity's length (4-aligned), intensity (1 each); the end padded to 4 (Cyclone 0.10
  // records that padding in the encapsulation options), after the 4-byte encapsulation header.
  const auto align4 = [](std::size_t n) { return (n + 3) / 4 * 4; };
  constexpr std::size_t encapsulation_bytes = 4;
  const std::size_t body = align4(48 + 2 * tile.xyz.size()) + 4 + tile.intensity.size();
  return encapsulation_bytes + align4(body);
}

}  // namespace pceslam::transport
