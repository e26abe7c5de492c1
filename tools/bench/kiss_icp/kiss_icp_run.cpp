// kiss_icp_run: KISS-ICP's C++ odometry (kiss_icp::pipeline::KissICP) with its own defaults over
// a KITTI velodyne/ folder or a folder of PCD sweeps (pceslam-decode --write-pcd), for the
// same-run comparison in BENCHMARK.md (tools/bench/peer_compare.sh). Our code; KISS-ICP is built
// out of tree by build.sh beside it and CI never builds this.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "kiss_icp/pipeline/KissICP.hpp"
#include "sweep_files.hpp"

namespace fs = std::filesystem;
namespace kb = pceslam::bench::kiss;
using Clock = std::chrono::steady_clock;

namespace {

constexpr const char* kUsage =
    "kiss_icp_run (--kitti DIR | --pcd DIR) [--stamps FILE] [--out traj.tum] [--kitti-poses traj.txt]\n"
    "             [--times ms.txt] [--no-kitti-correction] [--no-deskew] [--sweep-period S] [--quiet]\n"
    "  --kitti DIR          a KITTI sequence folder (with velodyne/) or a velodyne/ folder of .bin scans\n"
    "  --pcd DIR            a folder of PCD sweeps (x y z [time: s from the sweep's start])\n"
    "  --stamps FILE        PCD: lines 'index start_ns end_ns' (sweep index as in the file names);\n"
    "                       each pose is stamped with its sweep's end. Without: (n + 1) * period, as\n"
    "                       pceslam-run stamps a pcd: folder. KITTI poses are stamped with the frame index.\n"
    "  --out FILE           TUM trajectory (t x y z qx qy qz qw), T_world_sensor at each sweep's end\n"
    "  --kitti-poses FILE   KITTI trajectory (3x4 per line, relative to the first pose)\n"
    "  --times FILE         each sweep's RegisterFrame milliseconds, one a line\n"
    "  --no-kitti-correction  KITTI: do not raise the points by 0.205 degrees (KISS-ICP's KITTI loader does)\n"
    "  --no-deskew          for checks only: KISS-ICP's default deskews when the points have times\n";

struct Options {
  std::string kitti_dir, pcd_dir, stamps, out_tum, out_kitti, out_times;
  bool kitti_correction = true;  ///< KISS-ICP's KITTI loader applies it (datasets/kitti.py)
  bool deskew = true;            ///< KISS-ICP's default; off only to check what deskew does
  double sweep_period_s = 0.1;
  bool quiet = false;
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
      return argv[++i];
    };
    if (a == "--kitti")
      o.kitti_dir = value();
    else if (a == "--pcd")
      o.pcd_dir = value();
    else if (a == "--stamps")
      o.stamps = value();
    else if (a == "--out")
      o.out_tum = value();
    else if (a == "--kitti-poses")
      o.out_kitti = value();
    else if (a == "--times")
      o.out_times = value();
    else if (a == "--sweep-period")
      o.sweep_period_s = std::stod(value());
    else if (a == "--no-kitti-correction")
      o.kitti_correction = false;
    else if (a == "--no-deskew")
      o.deskew = false;
    else if (a == "--quiet")
      o.quiet = true;
    else if (a == "--help" || a == "-h") {
      std::cout << kUsage;
      std::exit(0);
    } else
      throw std::invalid_argument("unknown argument " + a);
  }
  if (o.kitti_dir.empty() == o.pcd_dir.empty()) throw std::invalid_argument("give one of --kitti DIR or --pcd DIR");
  return o;
}

/// KISS-ICP's defaults as its Python front end sets them for KITTI and every other dataset
/// (python/kiss_icp/config/config.py, parser.py; config/basic.yaml says the same). Set here one
/// by one, not taken from KISSConfig's C++ initialisers, so that the values are visible.
kiss_icp::pipeline::KISSConfig kiss_defaults() {
  kiss_icp::pipeline::KISSConfig c;
  c.max_range = 100.0;                 // DataConfig.max_range
  c.min_range = 0.0;                   // DataConfig.min_range
  c.deskew = true;                     // DataConfig.deskew (no effect without per-point times: KITTI)
  c.voxel_size = c.max_range / 100.0;  // load_config: MappingConfig.voxel_size None -> max_range / 100
  c.max_points_per_voxel = 20;         // MappingConfig
  c.initial_threshold = 2.0;           // AdaptiveThresholdConfig
  c.min_motion_th = 0.1;
  c.max_num_iterations = 500;  // RegistrationConfig
  c.convergence_criterion = 0.0001;
  c.max_num_threads = 0;  // 0: all cores (TBB's default arena)
  return c;
}

void print_config(const kiss_icp::pipeline::KISSConfig& c, const Options& o) {
  std::fprintf(
      stderr,
      "kiss_icp_run: max_range=%g min_range=%g deskew=%d voxel_size=%g max_points_per_voxel=%d "
      "initial_threshold=%g min_motion_th=%g max_num_iterations=%d convergence_criterion=%g max_num_threads=%d%s\n",
      c.max_range, c.min_range, c.deskew ? 1 : 0, c.voxel_size, c.max_points_per_voxel, c.initial_threshold,
      c.min_motion_th, c.max_num_iterations, c.convergence_criterion, c.max_num_threads,
      o.kitti_dir.empty() ? "" : (o.kitti_correction ? " kitti_correction_deg=0.205" : " kitti_correction_deg=0"));
}

/// Sweep index -> end stamp (ns) from lines "index start_ns end_ns".
std::map<std::uint64_t, std::int64_t> read_stamps(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot be read");
  std::map<std::uint64_t, std::int64_t> end_ns;
  std::size_t n = 0;
  for (std::string line; std::getline(in, line);) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    std::uint64_t index = 0;
    std::int64_t start = 0, end = 0;
    if (!(ss >> index >> start >> end))
      throw std::runtime_error(path + ":" + std::to_string(n) + ": expected 'index start_ns end_ns'");
    end_ns[index] = end;
  }
  return end_ns;
}

struct Stamped {
  double t_s;
  Sophus::SE3d T_world_sensor;
};

void write_tum(const std::string& path, const std::vector<Stamped>& traj) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) throw std::runtime_error(path + ": cannot be created");
  for (const auto& s : traj) {
    const Eigen::Vector3d t = s.T_world_sensor.translation();
    const Eigen::Quaterniond q = s.T_world_sensor.unit_quaternion();
    std::fprintf(f, "%.9f %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n", s.t_s, t.x(), t.y(), t.z(), q.x(), q.y(), q.z(),
                 q.w());
  }
  if (std::fclose(f) != 0) throw std::runtime_error(path + ": write failed");
}

void write_kitti(const std::string& path, const std::vector<Stamped>& traj) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) throw std::runtime_error(path + ": cannot be created");
  const Sophus::SE3d T_first_world = traj.front().T_world_sensor.inverse();
  for (const auto& s : traj) {
    const Eigen::Matrix4d m = (T_first_world * s.T_world_sensor).matrix();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) std::fprintf(f, "%.9e%c", m(r, c), r == 2 && c == 3 ? '\n' : ' ');
    }
  }
  if (std::fclose(f) != 0) throw std::runtime_error(path + ": write failed");
}

void write_times(const std::string& path, const std::vector<double>& ms) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) throw std::runtime_error(path + ": cannot be created");
  for (const double m : ms) std::fprintf(f, "%.4f\n", m);
  if (std::fclose(f) != 0) throw std::runtime_error(path + ": write failed");
}

/// As pceslam-run's stage figures: the sorted value at round(q * (n - 1)).
double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double last = static_cast<double>(v.size() - 1);
  return v[static_cast<std::size_t>(std::clamp(q * last + 0.5, 0.0, last))];
}

/// The pose's time: KITTI frame index; PCD sweep end from the stamps file, else (n + 1) * period.
double stamp_of(const Options& o, const std::map<std::uint64_t, std::int64_t>& end_ns, const fs::path& file,
                std::size_t n) {
  if (!o.kitti_dir.empty()) return static_cast<double>(n);
  if (end_ns.empty()) return static_cast<double>(n + 1) * o.sweep_period_s;
  const auto index = kb::index_in_name(file);
  const auto it = index ? end_ns.find(*index) : end_ns.end();
  if (it == end_ns.end()) throw std::runtime_error(file.string() + ": its sweep index is not in the stamps file");
  return static_cast<double>(it->second) * 1e-9;
}

int run(const Options& o) {
  auto config = kiss_defaults();
  config.deskew = config.deskew && o.deskew;
  print_config(config, o);
  const bool kitti = !o.kitti_dir.empty();
  const auto files = kb::list_sweep_files(kitti ? o.kitti_dir : o.pcd_dir, kitti ? ".bin" : ".pcd");
  const auto end_ns = o.stamps.empty() ? std::map<std::uint64_t, std::int64_t>{} : read_stamps(o.stamps);
  kiss_icp::pipeline::KissICP odometry(config);
  std::vector<Stamped> traj;
  std::vector<double> ms;
  std::size_t points = 0;
  const bool tty = isatty(STDERR_FILENO) != 0;
  const auto wall0 = Clock::now();
  for (std::size_t n = 0; n < files.size(); ++n) {
    // Read (not timed), register (timed: the whole of RegisterFrame), record.
    const kb::Frame frame =
        kitti ? kb::read_kitti_bin(files[n], o.kitti_correction ? 0.205 : 0.0) : kb::read_pcd(files[n]);
    const auto t0 = Clock::now();
    odometry.RegisterFrame(frame.points_m, frame.times_s);
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    points += frame.points_m.size();
    traj.push_back({stamp_of(o, end_ns, files[n], n), odometry.pose()});
    if (!o.quiet && (tty || (n + 1) % 100 == 0 || n + 1 == files.size())) {
      const double wall = std::chrono::duration<double>(Clock::now() - wall0).count();
      std::fprintf(stderr, "%skiss_icp_run: sweep %6zu / %zu  %6.1f sweeps/s%s", tty ? "\r" : "", n + 1, files.size(),
                   static_cast<double>(n + 1) / std::max(wall, 1e-9), tty ? "   " : "\n");
    }
  }
  if (!o.quiet && tty) std::fputc('\n', stderr);
  if (!o.out_tum.empty()) write_tum(o.out_tum, traj);
  if (!o.out_kitti.empty()) write_kitti(o.out_kitti, traj);
  if (!o.out_times.empty()) write_times(o.out_times, ms);
  const double mean = std::accumulate(ms.begin(), ms.end(), 0.0) / static_cast<double>(ms.size());
  std::printf("frames=%zu\npoints=%zu\nmedian_ms=%.3f\np99_ms=%.3f\nmean_ms=%.3f\nmax_ms=%.3f\n", ms.size(), points,
              percentile(ms, 0.5), percentile(ms, 0.99), mean, *std::max_element(ms.begin(), ms.end()));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  try {
    o = parse(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << "kiss_icp_run: " << e.what() << "\n" << kUsage;
    return 2;
  }
  try {
    return run(o);
  } catch (const std::exception& e) {
    std::cerr << "kiss_icp_run: " << e.what() << "\n";
    return 1;
  }
}
