// pceslam-run: the SLAM pipeline over a recording, as fast as it goes (or paced as recorded).
#include <CLI/CLI.hpp>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <array>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <thread>

#include "pceslam/drivers/pcap_source.hpp"
#include "pceslam/drivers/process.hpp"
#include "pceslam/drivers/sweep_assembler.hpp"
#include "pceslam/drivers/sweep_source.hpp"
#include "pceslam/eval/trajectory.hpp"
#include "pceslam/pipeline/backend.hpp"
#include "pceslam/pipeline/odometry.hpp"
#include "pceslam/run/feed.hpp"
#include "pceslam/run/geo_outputs.hpp"
#include "pceslam/run/stage_log.hpp"

namespace drv = pceslam::drivers;
namespace pl = pceslam::pipeline;
using Clock = std::chrono::steady_clock;

namespace {

/// --out-loops: one closure per line.
void write_loops(const std::string& path, const std::vector<pl::Backend::Closure>& closures) {
  std::ofstream out(path);
  out << "from_s,to_s,x,y,z,qx,qy,qz,qw,overlap,residual_m,offset_m\n" << std::fixed;
  for (const auto& c : closures) {
    const Eigen::Quaterniond q(c.T_from_to.linear());
    const Eigen::Vector3d t = c.T_from_to.translation();
    out << std::setprecision(6) << static_cast<double>(c.from_ns) * 1e-9 << ',' << static_cast<double>(c.to_ns) * 1e-9 << ',' << t.x() << ','
        << t.y() << ',' << t.z() << ',' << std::setprecision(9) << q.x() << ',' << q.y() << ',' << q.z() << ',' << q.w() << ','
        << std::setprecision(4) << c.overlap << ',' << c.residual_m << ',' << c.offset_m << '\n';
  }
  if (!out) throw std::runtime_error(path + ": write failed");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pceslam-run: LiDAR odometry and mapping over a recording (PCE-SLAM)."};
  std::string input, out_tum, out_kitti, out_map, out_stats, deskew;
  bool realtime = false, quiet = false, s2s = false, sync_map = false;
  std::size_t max_sweeps = 0;
  app.add_option("--input", input, "pcap:FILE, kitti:DIR (a sequence or velodyne/ folder) or pcd:DIR");
  app.add_option("--out", out_tum, "trajectory, TUM format (T_world_sensor at each sweep's end)");
  app.add_option("--kitti-poses", out_kitti, "trajectory, KITTI format (3x4 per line)");
  std::string out_final, enu_origin;
  pceslam::run::GeoOutputs geo;
  app.add_option("--out-final", out_final, "the back end's final estimate (GPS fused, loops closed) at every sweep, TUM, the map frame");
  std::string out_loops;
  app.add_option("--out-loops", out_loops,
                 "the loop closures, CSV: the two keyframes' times (s), the measured pose of the later in the earlier's frame, overlap, residual (m), "
                 "how far the graph had it (m)");
  app.add_option("--out-enu", geo.enu_tum, "the same in the east-north-up frame at --enu-origin, TUM");
  app.add_option("--enu-origin", enu_origin, "LAT,LON,HEIGHT (degrees, degrees, m above the ellipsoid) of --out-enu's frame (default: the map's origin)");
  app.add_option("--out-live-enu", geo.live_tum,
                 "the fused pose as the back end's live correction gave it at each sweep (what pceslamd publishes), TUM, --out-enu's frame");
  app.add_option("--out-gps", geo.gps_tum, "the GPS fixes (those with a height) in --out-enu's frame, TUM without rotation");
  app.add_option("--geo", geo.geojson, "the final trajectory and the GPS fixes as GeoJSON (WGS-84), for a GIS");
  app.add_option("--plot-enu", geo.png, "PNG from above in --out-enu's frame: final trajectory red, odometry black, GPS fixes blue, the map grey");
  app.add_option("--map", out_map, "the map's voxel centroids as an ASCII PCD");
  app.add_option("--stats", out_stats, "per-sweep CSV: stage milliseconds, features, ICP iterations");
  app.add_flag("--realtime", realtime, "pace the input as recorded and report sweeps that missed their deadline");
  app.add_option("--deskew", deskew, "none, batch or continuous (default: continuous; none for kitti:)");
  app.add_flag("--sweep-to-sweep", s2s, "predict with the sweep-to-sweep estimate (default: constant velocity, measured better)");
  app.add_flag("--sync-map", sync_map, "search the local map on the pipeline thread (for comparison)");
  app.add_option("--max-sweeps", max_sweeps, "stop after this many sweeps");
  std::vector<std::string> sets;
  bool list = false;
  app.add_option("--set", sets, "KEY=VALUE: any pipeline parameter (repeatable; --list-params shows them)");
  app.add_flag("--list-params", list, "print every pipeline parameter with its default, unit and range");
  app.add_flag("--quiet", quiet, "no progress line");
  app.footer("The input's own compensation decides the default deskew (kitti: none); --set deskew=... overrides it.");
  CLI11_PARSE(app, argc, argv);
  drv::retain_freed_memory();  // before the pipeline starts its threads

  pl::PipelineConfig cfg;
  if (list) {
    for (const auto& p : pl::parameter_table().keys()) {
      std::cout << p.key << '=' << pl::parameter_table().get(cfg, p.key) << "  (" << p.type << (p.unit.empty() ? "" : ", " + p.unit);
      if (!p.min.empty()) std::cout << ", " << p.min << ".." << p.max;
      std::cout << ")  " << p.description << '\n';
    }
    return 0;
  }
  if (input.empty()) {
    std::cerr << "pceslam-run: --input is required\n";
    return 2;
  }
  std::unique_ptr<pceslam::run::Feed> feed;
  try {
    feed = pceslam::run::open_feed(input);
  } catch (const std::invalid_argument& e) {
    std::cerr << "pceslam-run: --" << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "pceslam-run: " << e.what() << "\n";
    return 1;
  }
  if (feed->compensated()) cfg.deskew = pl::Deskew::none;
  try {
    if (!deskew.empty()) pl::parameter_table().set(cfg, "deskew", deskew, "--deskew " + deskew);
    if (s2s) cfg.sweep_to_sweep.enabled = true;
    if (sync_map) cfg.mapping.async_search = false;
    pl::parameter_table().set_all(cfg, sets);
  } catch (const pceslam::settings::ConfigError& e) {
    std::cerr << "pceslam-run: " << e.what() << "\n";
    return 2;
  }

  std::optional<pl::Geodetic> origin;
  if (!enu_origin.empty()) {
    pl::Geodetic g;
    char tail = 0;
    if (std::sscanf(enu_origin.c_str(), "%lf,%lf,%lf%c", &g.lat_deg, &g.lon_deg, &g.alt_m, &tail) != 3 || std::abs(g.lat_deg) > 90.0 ||
        std::abs(g.lon_deg) > 180.0 || !std::isfinite(g.alt_m)) {
      std::cerr << "pceslam-run: --enu-origin " << enu_origin << ": expected LAT,LON,HEIGHT (latitude within 90, longitude within 180 degrees)\n";
      return 2;
    }
    origin = g;
  }

  std::unique_ptr<pl::Odometry> odo;
  // The back end works inside this loop, in the input's order: a replay gives the same
  // result on any machine (--realtime: on its own thread, as in pceslamd).
  pl::Backend backend(cfg, realtime);
  std::vector<std::int64_t> stamps;
  std::vector<pceslam::run::LivePose> live;  // --out-live-enu
  std::vector<drv::GpsFix> gps_fixes;
  pceslam::eval::Trajectory traj;
  std::ofstream stats;
  if (!out_stats.empty()) {
    stats.open(out_stats);
    stats << "sweep,stamp_ns,points,edges,planes,map_points,decode_ms,features_ms,sweep_to_sweep_ms,batch_max_ms,batch_sum_ms,"
             "deskew_ms,map_wait_ms,map_build_ms,map_base_build_ms,sweep_to_map_ms,map_update_ms,total_ms,icp_iterations,icp_associations,icp_pairs,icp_error_m,"
             "degenerate,min_eigenvalue,pred_tx,pred_ty,pred_tz,pred_rx,pred_ry,pred_rz,icp_searched_points,source_points,track,gap_s,"
             "prediction_sigma_m,searched,refused,still_d2,still,error_ratio,paired_ratio\n";
  }
  pceslam::run::StageLog log;
  std::uint64_t points = 0, missed = 0;
  std::array<std::uint64_t, pl::kTracks> tracks{};  // sweeps per pl::Track
  std::array<std::uint64_t, pl::kRefusals> refusals{};  // sweeps per pl::Refusal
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
      for (const drv::GpsFix& f : feed->take_fixes()) {
        backend.add_fix(f);
        if (geo.any()) gps_fixes.push_back(f);
      }
      const auto t0 = Clock::now();
      const pl::SweepResult r = odo->process(s);
      backend.add_sweep(r);
      stamps.push_back(r.stamp_ns);
      if (!geo.live_tum.empty()) {
        if (auto p = pceslam::run::live_pose(static_cast<double>(r.stamp_ns) * 1e-9, backend.correction(), r.pose)) live.push_back(*p);
      }
      const double took = std::chrono::duration<double, std::milli>(Clock::now() - t0).count() + decode_ms;
      if (realtime && took > static_cast<double>(s.end_ns - s.start_ns) * 1e-6) {
        ++missed;
        std::fprintf(stderr, "\npceslam-run: sweep %llu missed its deadline: %.1f ms for a %.1f ms sweep\n",
                     static_cast<unsigned long long>(r.index), took, static_cast<double>(s.end_ns - s.start_ns) * 1e-6);
      }
      points += s.points.size();
      traj.push_back({static_cast<double>(r.stamp_ns) * 1e-9, r.pose});
      log.add(r, decode_ms);
      ++tracks[static_cast<std::size_t>(r.track)];
      ++refusals[static_cast<std::size_t>(r.refused)];
      if (stats) {
        stats << r.index << ',' << r.stamp_ns << ',' << s.points.size() << ',' << r.edges << ',' << r.planes << ','
              << r.map_points << ',' << decode_ms << ',' << r.ms.features << ',' << r.ms.sweep_to_sweep << ','
              << r.ms.batch_max << ',' << r.ms.batch_sum << ',' << r.ms.deskew << ',' << r.ms.map_wait << ','
              << r.ms.map_build << ',' << r.ms.map_base_build << ',' << r.ms.sweep_to_map << ',' << r.ms.map_update << ',' << r.ms.total + decode_ms << ','
              << r.icp.iterations << ',' << r.icp.associations << ',' << r.icp.correspondences << ',' << r.icp.mean_error << ',' << r.icp.degenerate << ','
              << r.icp.eigenvalues(0);
        const Eigen::AngleAxisd aa(r.prediction_motion.linear());
        const Eigen::Vector3d pt = r.prediction_motion.translation(), pr = aa.axis() * aa.angle();
        stats << ',' << pt.x() << ',' << pt.y() << ',' << pt.z() << ',' << pr.x() << ',' << pr.y() << ',' << pr.z() << ',' << r.icp.searched_points << ','
              << r.source_points << ',' << pl::to_string(r.track) << ',' << r.gap_s << ',' << r.prediction_sigma_m << ',' << r.searched
              << ',' << pl::to_string(r.refused) << ',' << r.still_d2 << ',' << (r.still ? 1 : 0) << ',' << r.error_ratio << ',' << r.paired_ratio << '\n';
      }
      if (!quiet && (tty || traj.size() % 100 == 0)) {
        const double wall = std::chrono::duration<double>(Clock::now() - wall0).count();
        const double rate = static_cast<double>(traj.size()) / std::max(wall, 1e-9);
        // ETA from the sweep count when known (KITTI, PCD folders), else from the bytes read (pcap).
        const std::size_t total = feed->expected();
        const double done = feed->progress();
        std::string eta;
        if (total > 0) eta = "ETA " + std::to_string(static_cast<int>(static_cast<double>(total - traj.size()) / rate)) + " s";
        else if (done > 0.0) eta = std::to_string(static_cast<int>(100.0 * done)) + " %  ETA " + std::to_string(static_cast<int>(wall * (1.0 - done) / done)) + " s";
        std::fprintf(stderr, "%ssweep %6zu%s  %6.1f sweeps/s  %s%s", tty ? "\r" : "", traj.size(),
                     total ? (" / " + std::to_string(total)).c_str() : "", rate, eta.c_str(), tty ? "   " : "\n");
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
  for (const drv::GpsFix& f : feed->take_fixes()) backend.add_fix(f);  // after the last sweep: unpaired
  backend.finish();
  const std::optional<pl::Placement> placement = backend.placement();
  try {
    if (!out_tum.empty()) pceslam::eval::write_tum(out_tum, traj);
    pceslam::eval::Trajectory fused = traj;
    for (std::size_t i = 0; i < fused.size(); ++i) fused[i].pose = backend.final_pose(stamps[i], traj[i].pose);
    if (!out_final.empty()) pceslam::eval::write_tum(out_final, fused);
    if (!out_loops.empty()) write_loops(out_loops, backend.closures());
    if (!out_map.empty() && odo) {
      const auto pts = odo->map_points();
      std::ofstream m(out_map);
      m << "# .PCD v0.7 - pceslam map voxel centroids\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH "
        << pts.size() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << pts.size() << "\nDATA ascii\n";
      for (const auto& p : pts) m << p.x() << ' ' << p.y() << ' ' << p.z() << '\n';
      if (!m) throw std::runtime_error(out_map + ": write failed");
    }
    geo.origin = origin;
    pceslam::run::write_geo_outputs(geo, placement, traj, fused, gps_fixes, geo.png.empty() || !odo ? std::vector<Eigen::Vector3f>{} : odo->map_points(),
                                    live);
  } catch (const std::exception& e) {
    std::cerr << "pceslam-run: " << e.what() << "\n";
    return 1;
  }
  const double wall = std::chrono::duration<double>(Clock::now() - wall0).count();
  std::printf("sweeps=%zu\npoints=%llu\nwall_seconds=%.3f\nsweeps_per_s=%.1f\n", traj.size(),
              static_cast<unsigned long long>(points), wall, static_cast<double>(traj.size()) / wall);
  log.print(stdout, {"decode", "features", "sweep_to_sweep", "deskew", "map_search_wait", "sweep_to_map", "map_update",
                     "total", "map_search_async", "map_base_build"});
  if (realtime) std::printf("missed_deadlines=%llu\n", static_cast<unsigned long long>(missed));
  // How the track stood, sweeps of each kind (pl::Track).
  for (std::size_t k = 0; k < tracks.size(); ++k) {
    std::printf("track_%s=%llu\n", pl::to_string(static_cast<pl::Track>(k)), static_cast<unsigned long long>(tracks[k]));
  }
  // Why registrations from the prediction were not taken (pl::Refusal), sweeps of each reason.
  for (std::size_t k = 1; k < refusals.size(); ++k) {
    std::printf("refused_%s=%llu\n", pl::to_string(static_cast<pl::Refusal>(k)), static_cast<unsigned long long>(refusals[k]));
  }
  {
    const pl::BackendStats b = backend.stats();
    std::printf("keyframes=%zu\ngps_fixes=%zu\ngps_used=%zu\n", b.keyframes, b.fixes, b.used);
    for (std::size_t k = 0; k < b.rejected.size(); ++k) {
      std::printf("gps_rejected_%s=%zu\n", pl::to_string(static_cast<pl::FixRejection>(k)), b.rejected[k]);
    }
    std::vector<double> ms = b.solve_ms;
    std::sort(ms.begin(), ms.end());
    auto pct = [&](double q) { return ms.empty() ? 0.0 : ms[std::min(ms.size() - 1, static_cast<std::size_t>(q * static_cast<double>(ms.size())))]; };
    std::printf("gps_rejoined=%zu\nbackend_solves=%zu\nbackend_solve_ms_p50=%.2f\nbackend_solve_ms_p99=%.2f\nbackend_solve_ms_max=%.2f\n"
                "backend_final_solve_ms=%.1f\ngeoreferenced=%d\n",
                b.rejoined, b.solves, pct(0.5), pct(0.99), ms.empty() ? 0.0 : ms.back(), b.final_solve_ms, placement ? 1 : 0);
    std::printf("backend_tilt_rate_across_deg_per_100m=%.4f\nbackend_tilt_rate_along_deg_per_100m=%.4f\n", b.tilt_rate_deg_per_100m.x(),
                b.tilt_rate_deg_per_100m.y());
    std::printf("backend_tilt_rate_chi2=%.3f\nbackend_tilt_rate_kept_solves=%zu\n", b.tilt_rate_chi2, b.tilt_rate_kept_solves);
    std::size_t rejected = 0;
    for (const std::size_t n : b.loop_rejected) rejected += n;
    std::printf("loop_candidates=%zu\nloop_closures=%zu\nloop_rejected=%zu\n", b.loop_candidates, b.loop_closures, rejected);
    for (std::size_t k = 0; k < b.loop_rejected.size(); ++k) {
      std::printf("loop_rejected_%s=%zu\n", pl::to_string(static_cast<pl::LoopRejection>(k)), b.loop_rejected[k]);
    }
    std::vector<double> lms = b.loop_ms;
    std::sort(lms.begin(), lms.end());
    std::printf("loop_verify_ms_p50=%.1f\nloop_verify_ms_max=%.1f\n", lms.empty() ? 0.0 : lms[lms.size() / 2], lms.empty() ? 0.0 : lms.back());
    std::printf("loop_keyframes=%zu\nloop_keyframe_mb=%.1f\nloop_keyframes_let_go=%zu\n", b.loop_keyframes, static_cast<double>(b.loop_bytes) * 1e-6,
                b.loop_forgotten);
    if (placement) {
      const pl::GeoFrame g = placement->geo_frame();
      std::printf("map_origin=%.9f,%.9f,%.3f\nmap_heading_deg=%.4f\n", g.lat_deg, g.lon_deg, g.alt_m, g.heading_deg);
    }
    // The odometry's frame (the map's tiles) on the Earth as a whole, as pceslamd stores it.
    if (const auto g = backend.map_georeference()) {
      std::printf("map_georeference=%.9f,%.9f,%.3f\nmap_georeference_heading_deg=%.4f\nmap_georeference_sigma_m=%.3f\n", g->lat_deg, g->lon_deg,
                  g->alt_m, g->heading_deg, g->sigma_m);
    }
  }
  if (const auto* stp = feed->stats()) {
    const auto& st = *stp;
    std::printf("data_packets=%llu\npackets_lost=%llu\n", static_cast<unsigned long long>(st.data_packets),
                static_cast<unsigned long long>(st.missing_packets + st.duplicates + st.late));
  }
  if (const std::string why = feed->error(); !why.empty()) {
    // What was read is written and reported above; the input was not read to its end.
    std::cerr << "pceslam-run: " << why << "\n";
    return 1;
  }
  return 0;
}
