#include "sweep_files.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace pceslam::bench::kiss {

namespace fs = std::filesystem;

std::vector<fs::path> list_sweep_files(const fs::path& dir, const std::string& ext) {
  const fs::path folder = ext == ".bin" && fs::is_directory(dir / "velodyne") ? dir / "velodyne" : dir;
  if (!fs::is_directory(folder)) throw std::runtime_error(folder.string() + ": not a folder");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(folder)) {
    if (e.is_regular_file() && e.path().extension() == ext) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw std::runtime_error(folder.string() + ": no *" + ext + " files");
  return files;
}

Frame read_kitti_bin(const fs::path& path, double raise_deg) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path.string() + ": cannot be read");
  const auto bytes = static_cast<std::size_t>(fs::file_size(path));
  if (bytes % (4 * sizeof(float)) != 0)
    throw std::runtime_error(path.string() + ": size is not a multiple of 16 bytes");
  std::vector<float> raw(bytes / sizeof(float));
  in.read(reinterpret_cast<char*>(raw.data()), static_cast<std::streamsize>(bytes));  // NOLINT: a float array
  if (!in) throw std::runtime_error(path.string() + ": short read");
  const double raise_rad = raise_deg * M_PI / 180.0;
  Frame f;
  f.points_m.reserve(raw.size() / 4);
  for (std::size_t i = 0; i + 3 < raw.size(); i += 4) {
    Eigen::Vector3d p(static_cast<double>(raw[i]), static_cast<double>(raw[i + 1]), static_cast<double>(raw[i + 2]));
    const double horizontal_m = std::hypot(p.x(), p.y());
    if (raise_rad != 0.0 && horizontal_m > 0.0) {
      // Elevation up by raise_rad, range and azimuth kept.
      const double range_m = p.norm();
      const double elevation_rad = std::atan2(p.z(), horizontal_m) + raise_rad;
      const double scale = range_m * std::cos(elevation_rad) / horizontal_m;
      p = Eigen::Vector3d(p.x() * scale, p.y() * scale, range_m * std::sin(elevation_rad));
    }
    f.points_m.push_back(p);
  }
  return f;
}

namespace {

/// One PCD field: where it sits in a point and how it is stored.
struct Field {
  std::size_t offset = 0;  ///< bytes from the point's start (binary) or token index (ascii)
  std::size_t size = 0;    ///< bytes
  char type = 'F';         ///< F float, I signed, U unsigned
};

struct PcdHeader {
  std::vector<std::string> names;
  std::vector<Field> fields;
  std::size_t points = 0;
  std::size_t point_bytes = 0;
  std::size_t tokens = 0;  ///< values per ascii line (COUNT summed)
  std::string data;        ///< ascii, binary or binary_compressed
};

std::vector<std::string> words(const std::string& line) {
  std::istringstream ss(line);
  std::vector<std::string> w;
  for (std::string s; ss >> s;) w.push_back(s);
  return w;
}

PcdHeader read_header(std::istream& in, const fs::path& path) {
  PcdHeader h;
  std::vector<std::string> sizes, types, counts;
  std::size_t width = 0, height = 1;
  for (std::string line; h.data.empty() && std::getline(in, line);) {
    const auto w = words(line);
    if (w.empty() || w[0][0] == '#') continue;
    const std::vector<std::string> rest(w.begin() + 1, w.end());
    if (w[0] == "FIELDS")
      h.names = rest;
    else if (w[0] == "SIZE")
      sizes = rest;
    else if (w[0] == "TYPE")
      types = rest;
    else if (w[0] == "COUNT")
      counts = rest;
    else if (w[0] == "WIDTH" && w.size() > 1)
      width = std::stoul(w[1]);
    else if (w[0] == "HEIGHT" && w.size() > 1)
      height = std::stoul(w[1]);
    else if (w[0] == "POINTS" && w.size() > 1)
      h.points = std::stoul(w[1]);
    else if (w[0] == "DATA" && w.size() > 1)
      h.data = w[1];
  }
  if (h.data.empty()) throw std::runtime_error(path.string() + ": no DATA line (not a PCD file)");
  if (sizes.size() != h.names.size() || types.size() != h.names.size()) {
    throw std::runtime_error(path.string() + ": FIELDS, SIZE and TYPE differ in length");
  }
  if (h.points == 0) h.points = width * height;
  for (std::size_t i = 0; i < h.names.size(); ++i) {
    const std::size_t count = i < counts.size() ? std::stoul(counts[i]) : 1;
    const Field f{h.data == "ascii" ? h.tokens : h.point_bytes, std::stoul(sizes[i]), types[i][0]};
    h.fields.push_back(f);
    h.point_bytes += f.size * count;
    h.tokens += count;
  }
  return h;
}

/// The value of field `f` in a binary point, whatever its PCD type.
double binary_value(const char* point, const Field& f) {
  const char* q = point + f.offset;
  const auto get = [q]<class T>(T v) {
    std::memcpy(&v, q, sizeof v);
    return static_cast<double>(v);
  };
  if (f.type == 'F') return f.size == 8 ? get(double{}) : get(float{});
  if (f.type == 'I')
    return f.size == 1   ? get(std::int8_t{})
           : f.size == 2 ? get(std::int16_t{})
           : f.size == 4 ? get(std::int32_t{})
                         : get(std::int64_t{});
  return f.size == 1   ? get(std::uint8_t{})
         : f.size == 2 ? get(std::uint16_t{})
         : f.size == 4 ? get(std::uint32_t{})
                       : get(std::uint64_t{});
}

/// Index of field `name` in the header, if present.
std::optional<std::size_t> field_index(const PcdHeader& h, const char* name) {
  const auto it = std::find(h.names.begin(), h.names.end(), name);
  if (it == h.names.end()) return std::nullopt;
  return static_cast<std::size_t>(it - h.names.begin());
}

constexpr double kNoValue = std::numeric_limits<double>::quiet_NaN();

/// Calls add(values) with each point's x, y, z and time (NaN without a time field).
template <class Add>
void each_point(std::istream& in, const PcdHeader& h, const std::array<std::optional<std::size_t>, 4>& idx, Add add,
                const fs::path& path) {
  std::array<double, 4> v{};
  if (h.data == "ascii") {
    std::vector<double> tok(h.tokens);
    for (std::size_t n = 0; n < h.points; ++n) {
      for (auto& t : tok) {
        if (!(in >> t)) throw std::runtime_error(path.string() + ": ascii data ends at point " + std::to_string(n));
      }
      for (std::size_t k = 0; k < 4; ++k) v[k] = idx[k] ? tok[h.fields[*idx[k]].offset] : kNoValue;
      add(v);
    }
    return;
  }
  if (h.data != "binary")
    throw std::runtime_error(path.string() + ": DATA " + h.data + " is not read (ascii or binary only)");
  std::vector<char> buf(h.points * h.point_bytes);
  in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
  if (!in) throw std::runtime_error(path.string() + ": binary data shorter than the header says");
  for (std::size_t n = 0; n < h.points; ++n) {
    const char* p = buf.data() + n * h.point_bytes;
    for (std::size_t k = 0; k < 4; ++k) v[k] = idx[k] ? binary_value(p, h.fields[*idx[k]]) : kNoValue;
    add(v);
  }
}

}  // namespace

Frame read_pcd(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path.string() + ": cannot be read");
  const PcdHeader h = read_header(in, path);
  const std::array<std::optional<std::size_t>, 4> idx{field_index(h, "x"), field_index(h, "y"), field_index(h, "z"),
                                                      field_index(h, "time")};
  if (!idx[0] || !idx[1] || !idx[2]) throw std::runtime_error(path.string() + ": no x, y, z fields");
  Frame f;
  f.points_m.reserve(h.points);
  if (idx[3]) f.times_s.reserve(h.points);
  each_point(
      in, h, idx,
      [&f, &idx](const std::array<double, 4>& v) {
        if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2])) return;
        f.points_m.emplace_back(v[0], v[1], v[2]);
        if (idx[3]) f.times_s.push_back(v[3]);
      },
      path);
  return f;
}

std::optional<std::uint64_t> index_in_name(const fs::path& path) {
  const std::string stem = path.stem().string();
  const auto last = std::find_if(stem.rbegin(), stem.rend(), [](unsigned char c) { return std::isdigit(c) != 0; });
  if (last == stem.rend()) return std::nullopt;
  const auto first = std::find_if(last, stem.rend(), [](unsigned char c) { return std::isdigit(c) == 0; });
  return std::stoull(std::string(first.base(), last.base()));
}

}  // namespace pceslam::bench::kiss
