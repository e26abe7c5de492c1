#include <algorithm>
#include <cmath>
#include <fstream>
#include <numbers>
#include <stdexcept>

#include "pceslam/drivers/sweep_source.hpp"

namespace pceslam::drivers {

namespace fs = std::filesystem;

void assign_rings_by_elevation(std::vector<Point>& points, std::size_t rings) {
  if (points.empty() || rings == 0) return;
  std::vector<float> elev(points.size());
  float lo = 1e9F, hi = -1e9F;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Point& p = points[i];
    elev[i] = std::atan2(p.z, std::hypot(p.x, p.y));
    lo = std::min(lo, elev[i]);
    hi = std::max(hi, elev[i]);
  }
  const float span = std::max(hi - lo, 1e-6F);
  const auto top = static_cast<float>(rings - 1);
  for (std::size_t i = 0; i < points.size(); ++i) {
    const float r = std::round((elev[i] - lo) / span * top);
    points[i].ring = static_cast<std::uint16_t>(std::clamp(r, 0.0F, top));
  }
}

void assign_times_by_azimuth(std::vector<Point>& points, std::int64_t start_ns, double period_s, double start_yaw_deg,
                             bool clockwise) {
  const double start = start_yaw_deg * std::numbers::pi / 180.0;
  const double two_pi = 2.0 * std::numbers::pi;
  for (Point& p : points) {
    const double yaw = std::atan2(static_cast<double>(p.y), static_cast<double>(p.x));
    double turned = clockwise ? start - yaw : yaw - start;
    turned = std::fmod(turned, two_pi);
    if (turned < 0) turned += two_pi;
    p.stamp_ns = start_ns + static_cast<std::int64_t>(turned / two_pi * period_s * 1e9);
  }
}

namespace {

std::vector<fs::path> list_files(const fs::path& dir, const std::string& ext) {
  if (!fs::is_directory(dir)) throw std::runtime_error("not a directory: " + dir.string());
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && e.path().extension() == ext) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw std::runtime_error("no " + ext + " files in " + dir.string());
  return files;
}

std::vector<double> read_times(const fs::path& seq_dir) {
  std::vector<double> t;
  for (const char* name : {"times.txt", "times_first10.txt"}) {
    std::ifstream in(seq_dir / name);
    if (!in) continue;
    double v = 0.0;
    while (in >> v) t.push_back(v);
    if (!t.empty()) break;
  }
  return t;
}

}  // namespace

KittiSource::KittiSource(const fs::path& dir, const SweepFileConfig& config) : config_(config) {
  fs::path velodyne = dir;
  if (fs::is_directory(dir / "velodyne")) velodyne = dir / "velodyne";
  files_ = list_files(velodyne, ".bin");
  times_s_ = read_times(velodyne.parent_path());
}

bool KittiSource::next(Sweep& out) {
  if (next_ >= files_.size()) return false;
  const fs::path& file = files_[next_];
  std::ifstream in(file, std::ios::binary | std::ios::ate);
  if (!in) throw std::runtime_error("cannot read " + file.string());
  const auto bytes = static_cast<std::size_t>(in.tellg());
  if (bytes % 16 != 0) throw std::runtime_error(file.string() + ": size " + std::to_string(bytes) + " is not N x 16 bytes");
  std::vector<float> raw(bytes / 4);
  in.seekg(0);
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast): float32 array file
  in.read(reinterpret_cast<char*>(raw.data()), static_cast<std::streamsize>(bytes));
  if (!in) throw std::runtime_error("short read of " + file.string());

  out = Sweep{};
  out.index = next_;
  const double t0 = next_ < times_s_.size() ? times_s_[next_] : static_cast<double>(next_) * config_.sweep_period_s;
  out.start_ns = config_.first_stamp_ns + static_cast<std::int64_t>(std::llround(t0 * 1e9));
  out.end_ns = out.start_ns + static_cast<std::int64_t>(config_.sweep_period_s * 1e9);
  out.rpm = 60.0 / config_.sweep_period_s;
  out.points.reserve(raw.size() / 4);
  std::uint64_t bad = 0;
  for (std::size_t i = 0; i + 3 < raw.size(); i += 4) {
    if (!std::isfinite(raw[i]) || !std::isfinite(raw[i + 1]) || !std::isfinite(raw[i + 2])) {
      ++bad;
      continue;
    }
    Point p;
    p.x = raw[i];
    p.y = raw[i + 1];
    p.z = raw[i + 2];
    p.intensity = static_cast<std::uint8_t>(std::clamp(raw[i + 3], 0.0F, 1.0F) * 255.0F + 0.5F);
    p.return_type = static_cast<std::uint8_t>(ReturnFlag::strongest);
    out.points.push_back(p);
  }
  if (config_.kitti_elevation_correction_deg != 0.0) {
    // Rotating p by angle a about (p x z) / |p x z| raises its elevation by a, keeping range and azimuth.
    const double a = config_.kitti_elevation_correction_deg * 3.14159265358979323846 / 180.0;
    for (auto& p : out.points) {
      const double x = p.x, y = p.y, z = p.z;
      const double h = std::hypot(x, y);
      if (h < 1e-6) continue;
      const double r = std::hypot(h, z);
      const double el = std::atan2(z, h) + a;
      const double hn = r * std::cos(el);
      p.x = static_cast<float>(x / h * hn);
      p.y = static_cast<float>(y / h * hn);
      p.z = static_cast<float>(r * std::sin(el));
    }
  }
  assign_rings_by_elevation(out.points, config_.rings);
  assign_times_by_azimuth(out.points, out.start_ns, config_.sweep_period_s, config_.start_yaw_deg, config_.clockwise);
  std::stable_sort(out.points.begin(), out.points.end(),
                   [](const Point& a, const Point& b) { return a.stamp_ns < b.stamp_ns; });
  out.stats.packets = 0;
  ++next_;
  return true;
}

PcdDirSource::PcdDirSource(const fs::path& dir, const SweepFileConfig& config)
    : files_(list_files(dir, ".pcd")), config_(config) {}

bool PcdDirSource::next(Sweep& out) {
  if (next_ >= files_.size()) return false;
  out = read_sweep_pcd(files_[next_], config_, next_);
  ++next_;
  return true;
}

}  // namespace pceslam::drivers
