// pceslam-run: the SLAM pipeline over a recording, as fast as it goes (or paced as recorded).
#include <CLI/CLI.hpp>

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <thread>

#include "pceslam/drivers/pcap_source.hpp"
#include "pceslam/drivers/sweep_assembler.hpp"
#include "pceslam/drivers/sweep_source.hpp"
#include "pceslam/eval/trajectory.hpp"
#include "pceslam/pipeline/odometry.hpp"

namespace drv = pceslam::drivers;
namespace pl = pceslam::pipeline;
using Clock = std::chrono::steady_clock;

namespace {

/// Sweeps from a pcap (through our assembler), a KITTI folder or a PCD folder.
class Feed {
 public:
  virtual ~Feed() = default;
  /// The next sweep and the milliseconds spent decoding it; false at the end.
  virtual bool next(drv::Sweep& s, double& decode_ms) = 0;
  virtual std::size_t rings(const drv::Sweep& s) const = 0;
  virtual std::size_t expected() const { return 0; }
};

class PcapFeed final : public Feed {
 public:
  explicit PcapFeed(const std::string& path) {
    drv::PcapConfig pc;
    pc.path = path;
    src_ = std::make_unique<drv::PcapSource>(pc);
    assembler_ = std::make_unique<drv::SweepAssembler>(drv::AssemblerConfig{}, [this](drv::Sweep&& s) { ready_.push_back(std::move(s)); });
    batch_.resize(64);
  }
  bool next(drv::Sweep& s, double& decode_ms) override {
    decode_ms = 0.0;
    while (ready_.empty()) {
      if (src_->at_end()) {
        if (!finished_) {
          assembler_->finish();
          finished_ = true;
          continue;
        }
        return false;
      }
      const std::size_t n = src_->read(batch_);
      const auto t0 = Clock::now();
      for (std::size_t i = 0; i < n; ++i) {
        const auto& d = batch_[i];
        if (d.stream == drv::Stream::data) assembler_->push_data(d.payload(), d.receive_ns);
        else if (d.stream == drv::Stream::position) assembler_->push_position(d.payload(), d.receive_ns);
      }
      decode_ms += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    }
    s = std::move(ready_.front());
    ready_.erase(ready_.begin());
    return true;
  }
  std::size_t rings(const drv::Sweep& s) const override { return drv::laser_table(s.model).lasers; }
  const drv::DriverStats& stats() const { return assembler_->stats(); }

 private:
  std::unique_ptr<drv::PcapSource> src_;
  std::unique_ptr<drv::SweepAssembler> assembler_;
  std::vector<drv::Datagram> batch_;
  std::vector<drv::Sweep> ready_;
  bool finished_ = false;
};

class FileFeed final : public Feed {
 public:
  FileFeed(std::unique_ptr<drv::SweepSource> src, std::size_t rings) : src_(std::move(src)), rings_(rings) {}
  bool next(drv::Sweep& s, double& decode_ms) override {
    const auto t0 = Clock::now();
    const bool ok = src_->next(s);
    decode_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    return ok;
  }
  std::size_t rings(const drv::Sweep& s) const override {
    if (rings_ > 0) return rings_;
    std::size_t r = 0;
    for (const auto& p : s.points) r = std::max<std::size_t>(r, p.ring + 1U);
    return r;
  }
  std::size_t expected() const override { return src_->size(); }

 private:
  std::unique_ptr<drv::SweepSource> src_;
  std::size_t rings_;
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::clamp(q * static_cast<double>(v.size() - 1) + 0.5, 0.0, static_cast<double>(v.size() - 1)));
  return v[i];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pceslam-run: LiDAR odometry and mapping over a recording (PCE-SLAM)."};
  std::string input, out_tum, out_kitti, out_map, out_stats, deskew;
  bool realtime = false, quiet = false, no_s2s = false, sync_map = false;
  std::size_t max_sweeps = 0;
  double voxel = 0.0;
  app.add_option("--input", input, "pcap:FILE, kitti:DIR (a sequence or velodyne/ folder) or pcd:DIR")->required();
  app.add_option("--out", out_tum, "trajectory, TUM format (T_world_sensor at each sweep's end)");
  app.add_option("--kitti-poses", out_kitti, "trajectory, KITTI format (3x4 per line)");
  app.add_option("--map", out_map, "the map's voxel centroids as an ASCII PCD");
  app.add_option("--stats", out_stats, "per-sweep CSV: stage milliseconds, features, ICP iterations");
  app.add_flag("--realtime", realtime, "pace the input as recorded and report sweeps that missed their deadline");
  app.add_option("--deskew", deskew, "none, batch or continuous (default: continuous; none for kitti:)");
  app.add_flag("--no-sweep-to-sweep", no_s2s, "constant-velocity prediction only");
  app.add_flag("--sync-map", sync_map, "search the local map on the pipeline thread (for comparison)");
  app.add_option("--voxel", voxel, "map voxel size in metres (default 0.4)");
  app.add_option("--max-sweeps", max_sweeps, "stop after this many sweeps");
  double degeneracy = -1.0, plane_rms = -1.0, source_voxel = -1.0;
  app.add_option("--source-voxel", source_voxel, "registered points: one per voxel of this size (0: all)");
  app.add_option("--plane-rms", plane_rms, "map neighbourhoods less planar than this (m) give no plane");
  app.add_option("--degeneracy", degeneracy, "ICP eigenvalue below which a direction keeps the prediction");
  app.add_flag("--quiet", quiet, "no progress line");
  CLI11_PARSE(app, argc, argv);

  pl::PipelineConfig cfg;
  std::unique_ptr<Feed> feed;
  PcapFeed* pcap_feed = nullptr;
  try {
    const auto colon = input.find(':');
    const std::string kind = input.substr(0, colon), path = colon == std::string::npos ? "" : input.substr(colon + 1);
    if (kind == "pcap" && !path.empty()) {
      auto f = std::make_unique<PcapFeed>(path);
      pcap_feed = f.get();
      feed = std::move(f);
    } else if (kind == "kitti" && !path.empty()) {
      drv::SweepFileConfig fc;
      feed = std::make_unique<FileFeed>(std::make_unique<drv::KittiSource>(path, fc), 64);
      cfg.deskew = pl::Deskew::none;
    } else if (kind == "pcd" && !path.empty()) {
      drv::SweepFileConfig fc;
      feed = std::make_unique<FileFeed>(std::make_unique<drv::PcdDirSource>(path, fc), 0);
    } else {
      std::cerr << "pceslam-run: --input must be pcap:FILE, kitti:DIR or pcd:DIR, not '" << input << "'\n";
      return 2;
    }
  } catch (const std::exception& e) {
    std::cerr << "pceslam-run: " << e.what() << "\n";
    return 1;
  }
  if (!deskew.empty()) {
    if (deskew == "none") cfg.deskew = pl::Deskew::none;
    else if (deskew == "batch") cfg.deskew = pl::Deskew::batch;
    else if (deskew == "continuous") cfg.deskew = pl::Deskew::continuous;
    else {
      std::cerr << "pceslam-run: --deskew must be none, batch or continuous\n";
      return 2;
    }
  }
  if (no_s2s) cfg.sweep_to_sweep.enabled = false;
  if (sync_map) cfg.mapping.async_search = false;
  if (voxel > 0) cfg.mapping.voxel_m = voxel;
  if (degeneracy >= 0) cfg.mapping.degeneracy_eigenvalue = degeneracy;
  if (plane_rms > 0) cfg.mapping.max_plane_rms_m = plane_rms;
  if (source_voxel >= 0) cfg.mapping.source_voxel_m = source_voxel;

  std::unique_ptr<pl::Odometry> odo;
  pceslam::eval::Trajectory traj;
  std::ofstream stats;
  if (!out_stats.empty()) {
    stats.open(out_stats);
    stats << "sweep,stamp_ns,points,edges,planes,map_points,decode_ms,features_ms,sweep_to_sweep_ms,batch_max_ms,batch_sum_ms,"
             "deskew_ms,map_wait_ms,map_build_ms,sweep_to_map_ms,map_update_ms,total_ms,icp_iterations,icp_pairs,icp_error_m,"
             "degenerate,min_eigenvalue\n";
  }
  std::vector<double> t_decode, t_feat, t_s2s, t_deskew, t_wait, t_s2m, t_update, t_total, t_build;
  std::uint64_t points = 0, missed = 0;
  const bool tty = isatty(STDERR_FILENO) != 0;
  const auto wall0 = Clock::now();
  std::optional<std::int64_t> first_stamp;
  drv::Sweep s;
  double decode_ms = 0.0;
  try {
    while (feed->next(s, decode_ms)) {
      if (!odo) odo = std::make_unique<pl::Odometry>(cfg, feed->rings(s));
      if (realtime) {
        // Pace: this sweep is due when its end has been recorded.
        if (!first_stamp) first_stamp = s.end_ns;
        const auto due = wall0 + std::chrono::nanoseconds(s.end_ns - *first_stamp);
        std::this_thread::sleep_until(due);
      }
      const auto t0 = Clock::now();
      const pl::SweepResult r = odo->process(s);
      const double took = std::chrono::duration<double, std::milli>(Clock::now() - t0).count() + decode_ms;
      if (realtime && took > static_cast<double>(s.end_ns - s.start_ns) * 1e-6) {
        ++missed;
        std::fprintf(stderr, "\npceslam-run: sweep %llu missed its deadline: %.1f ms for a %.1f ms sweep\n",
                     static_cast<unsigned long long>(r.index), took, static_cast<double>(s.end_ns - s.start_ns) * 1e-6);
      }
      points += s.points.size();
      traj.push_back({static_cast<double>(r.stamp_ns) * 1e-9, r.pose});
      t_decode.push_back(decode_ms);
      t_feat.push_back(r.ms.features);
      t_s2s.push_back(r.ms.sweep_to_sweep);
      t_deskew.push_back(r.ms.deskew);
      t_wait.push_back(r.ms.map_wait);
      t_s2m.push_back(r.ms.sweep_to_map);
      t_update.push_back(r.ms.map_update);
      t_total.push_back(r.ms.total + decode_ms);
      t_build.push_back(r.ms.map_build);
      if (stats) {
        stats << r.index << ',' << r.stamp_ns << ',' << s.points.size() << ',' << r.edges << ',' << r.planes << ','
              << r.map_points << ',' << decode_ms << ',' << r.ms.features << ',' << r.ms.sweep_to_sweep << ','
              << r.ms.batch_max << ',' << r.ms.batch_sum << ',' << r.ms.deskew << ',' << r.ms.map_wait << ','
              << r.ms.map_build << ',' << r.ms.sweep_to_map << ',' << r.ms.map_update << ',' << r.ms.total + decode_ms << ','
              << r.icp.iterations << ',' << r.icp.correspondences << ',' << r.icp.mean_error << ',' << r.icp.degenerate << ','
              << r.icp.eigenvalues(0) << '\n';
      }
      if (!quiet && (tty || traj.size() % 100 == 0)) {
        const double wall = std::chrono::duration<double>(Clock::now() - wall0).count();
        const double rate = static_cast<double>(traj.size()) / std::max(wall, 1e-9);
        const std::size_t total = feed->expected();
        std::fprintf(stderr, "%ssweep %6zu%s  %6.1f sweeps/s  %s%s", tty ? "\r" : "", traj.size(),
                     total ? (" / " + std::to_string(total)).c_str() : "", rate,
                     total ? ("ETA " + std::to_string(static_cast<int>(static_cast<double>(total - traj.size()) / rate)) + " s").c_str() : "",
                     tty ? "   " : "\n");
      }
      if (max_sweeps > 0 && traj.size() >= max_sweeps) break;
    }
  } catch (const std::exception& e) {
    std::cerr << "\npceslam-run: " << e.what() << "\n";
    return 1;
  }
  if (!quiet && tty) std::fputc('\n', stderr);
  if (traj.empty()) {
    std::cerr << "pceslam-run: no sweeps in " << input << "\n";
    return 1;
  }
  try {
    if (!out_tum.empty()) pceslam::eval::write_tum(out_tum, traj);
    if (!out_kitti.empty()) {
      // KITTI poses are relative to the first one.
      auto rel = traj;
      const auto inv = traj.front().pose.inverse();
      for (auto& p : rel) p.pose = inv * p.pose;
      pceslam::eval::write_kitti(out_kitti, rel);
    }
    if (!out_map.empty() && odo) {
      const auto& pts = odo->map().points();
      std::ofstream m(out_map);
      m << "# .PCD v0.7 - pceslam map voxel centroids\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH "
        << pts.size() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << pts.size() << "\nDATA ascii\n";
      for (const auto& p : pts) m << p.x() << ' ' << p.y() << ' ' << p.z() << '\n';
      if (!m) throw std::runtime_error(out_map + ": write failed");
    }
  } catch (const std::exception& e) {
    std::cerr << "pceslam-run: " << e.what() << "\n";
    return 1;
  }
  const double wall = std::chrono::duration<double>(Clock::now() - wall0).count();
  std::printf("sweeps=%zu\npoints=%llu\nwall_seconds=%.3f\nsweeps_per_s=%.1f\n", traj.size(),
              static_cast<unsigned long long>(points), wall, static_cast<double>(traj.size()) / wall);
  const std::pair<const char*, const std::vector<double>*> stages[] = {
      {"decode", &t_decode}, {"features", &t_feat}, {"sweep_to_sweep", &t_s2s}, {"deskew", &t_deskew},
      {"map_search_wait", &t_wait}, {"sweep_to_map", &t_s2m}, {"map_update", &t_update}, {"total", &t_total},
      {"map_search_async", &t_build}};
  for (const auto& [name, v] : stages) {
    std::printf("stage_%s_median_ms=%.3f\nstage_%s_p99_ms=%.3f\n", name, percentile(*v, 0.5), name, percentile(*v, 0.99));
  }
  if (realtime) std::printf("missed_deadlines=%llu\n", static_cast<unsigned long long>(missed));
  if (pcap_feed) {
    const auto& st = pcap_feed->stats();
    std::printf("data_packets=%llu\npackets_lost=%llu\n", static_cast<unsigned long long>(st.data_packets),
                static_cast<unsigned long long>(st.missing_packets + st.duplicates + st.late));
  }
  return 0;
}
