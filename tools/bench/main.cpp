// pceslam-bench: benchmarks printed as key=value lines (see BENCHMARK.md). Not a test.
#include <CLI/CLI.hpp>

#include <pcl/io/vlp_grabber.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>
#include <vector>

#include <sys/resource.h>
#include <tbb/global_control.h>

#include "jitter.hpp"
#include "latency.hpp"
#include "rss.hpp"
#include "soak.hpp"
#include "pceslam/drivers/capture_edit.hpp"
#include "pceslam/drivers/packet_writer.hpp"
#include "pceslam/drivers/process.hpp"
#include "pceslam/pipeline/odometry.hpp"
#include "pceslam/run/feed.hpp"
#include "pceslam/run/stage_log.hpp"
#include "pceslam/sim/drive.hpp"

#include "pceslam/drivers/pcap_source.hpp"
#include "pceslam/drivers/sweep_assembler.hpp"

namespace drv = pceslam::drivers;

namespace {

/// Decode: every data packet of a capture (read into memory first) parsed and turned into
/// points on one thread, repeated for at least `seconds`; then the same through the whole
/// sweep assembler (reorder window, cuts, statistics).
void bench_pcl(const std::vector<drv::Datagram>& all, std::size_t copies);

int bench_decode(const std::string& path, double seconds, std::size_t pcl_copies) {
  drv::PcapConfig pc;
  pc.path = path;
  drv::PcapSource src(pc);
  std::vector<drv::Datagram> all, batch(64);
  while (!src.at_end()) {
    const std::size_t n = src.read(batch);
    for (std::size_t i = 0; i < n; ++i) {
      if (batch[i].stream == drv::Stream::data) all.push_back(batch[i]);
    }
  }
  if (all.empty()) {
    std::fprintf(stderr, "pceslam-bench: no data packets in %s\n", path.c_str());
    return 1;
  }
  const auto first = drv::parse_data_packet(all.front().payload());
  const auto model = drv::model_from_product(first ? first->product_byte : 0x22).value_or(drv::SensorModel::vlp16);
  // The bench file's product byte may be the early-firmware 0x21: take the assembler's verdict.
  drv::SensorModel decoded_model = model;
  {
    drv::SweepAssembler probe(drv::AssemblerConfig{}, [](drv::Sweep&&) {});
    for (std::size_t i = 0; i < all.size() && i < 64; ++i) probe.push_data(all[i].payload(), all[i].receive_ns);
    probe.finish();
    if (probe.stats().model) decoded_model = *probe.stats().model;
  }
  const drv::DataPacketDecoder decoder(decoded_model, drv::DecoderConfig{});
  std::vector<drv::Point> points;
  points.reserve(40000);
  drv::DropCounters drops;

  using clock = std::chrono::steady_clock;
  std::uint64_t packets = 0, n_points = 0;
  const auto t0 = clock::now();
  double elapsed = 0.0;
  while (elapsed < seconds) {
    for (const auto& d : all) {
      const auto h = drv::parse_data_packet(d.payload());
      if (!h) continue;
      if (points.size() > 30000) {
        n_points += points.size();
        points.clear();
      }
      decoder.decode(h.value(), d.payload(), d.receive_ns, 0, drv::kBlocksPerPacket, points, drops);
      ++packets;
    }
    elapsed = std::chrono::duration<double>(clock::now() - t0).count();
  }
  n_points += points.size();
  std::printf("bench=decode\nfile=%s\nmodel=%s\npackets=%llu\nseconds=%.3f\npackets_per_s=%.0f\npoints_per_s=%.0f\n",
              path.c_str(), std::string(drv::to_string(decoded_model)).c_str(), static_cast<unsigned long long>(packets),
              elapsed, static_cast<double>(packets) / elapsed, static_cast<double>(n_points) / elapsed);

  // Whole assembler: a new one per pass so that every pass cuts the same sweeps.
  std::uint64_t a_packets = 0, a_points = 0, a_sweeps = 0;
  const auto t1 = clock::now();
  elapsed = 0.0;
  // With the window a switch that reorders needs (8 packets), as BENCHMARK.md's figure was taken.
  drv::AssemblerConfig assembler;
  assembler.reorder_window = 8;
  while (elapsed < seconds) {
    drv::SweepAssembler a(assembler, [&](drv::Sweep&& s) {
      a_points += s.points.size();
      ++a_sweeps;
    });
    for (const auto& d : all) a.push_data(d.payload(), d.receive_ns);
    a.finish();
    a_packets += all.size();
    elapsed = std::chrono::duration<double>(clock::now() - t1).count();
  }
  std::printf("assembler_packets_per_s=%.0f\nassembler_points_per_s=%.0f\nassembler_sweeps_per_s=%.1f\n",
              static_cast<double>(a_packets) / elapsed, static_cast<double>(a_points) / elapsed,
              static_cast<double>(a_sweeps) / elapsed);
  if (pcl_copies > 0) bench_pcl(all, pcl_copies);
  return 0;
}

/// The same packets through PCL 1.13's VLPGrabber (Debian's libpcl-io): a well-known
/// open-source VLP-16 decoder, measured in the same run. VLPGrabber only reads pcap files and
/// sleeps between packets by their capture times, so it gets a copy of the capture's data
/// packets, `copies` times over, all stamped with one capture time: it then reads as fast as
/// it can. Its reader and decoder are two threads; the figure is packets over the time from
/// start() to the last sweep it delivers.
void bench_pcl(const std::vector<drv::Datagram>& all, std::size_t copies) {
  const auto path = std::filesystem::temp_directory_path() / "pceslam-bench-pcl.pcap";
  {
    drv::PcapWriter w(path);
    for (std::size_t k = 0; k < copies; ++k) {
      for (const auto& d : all) w.write_udp(1'400'000'000'000'000'000LL, 2368, d.payload());
    }
  }
  std::atomic<std::uint64_t> points{0}, sweeps{0};
  std::atomic<std::int64_t> last_ns{0};
  using clock = std::chrono::steady_clock;
  pcl::VLPGrabber grabber(path.string());
  std::function<void(const pcl::PointCloud<pcl::PointXYZI>::ConstPtr&)> on_sweep =
      [&](const pcl::PointCloud<pcl::PointXYZI>::ConstPtr& c) {
        points += c->size();
        ++sweeps;
        last_ns = clock::now().time_since_epoch().count();
      };
  grabber.registerCallback(on_sweep);
  const auto t0 = clock::now();
  grabber.start();
  // The grabber has no end-of-file signal: wait until it has delivered nothing for 2 s.
  std::uint64_t seen = 0;
  auto quiet_since = clock::now();
  while (clock::now() - quiet_since < std::chrono::seconds(2) && clock::now() - t0 < std::chrono::seconds(600)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (sweeps != seen) {
      seen = sweeps;
      quiet_since = clock::now();
    }
  }
  grabber.stop();
  std::filesystem::remove(path);
  const double s = static_cast<double>(last_ns.load() - t0.time_since_epoch().count()) * 1e-9;
  const double packets = static_cast<double>(all.size() * copies);
  std::printf("pcl_vlp_grabber_packets=%.0f\npcl_vlp_grabber_sweeps=%llu\npcl_vlp_grabber_seconds=%.3f\n"
              "pcl_vlp_grabber_packets_per_s=%.0f\npcl_vlp_grabber_points_per_s=%.0f\n",
              packets, static_cast<unsigned long long>(sweeps.load()), s, s > 0 ? packets / s : 0.0,
              s > 0 ? static_cast<double>(points.load()) / s : 0.0);
}

/// Sim: a whole scenario generated as pceslam-sim does (world, packets on all cores, ground truth,
/// overview), then the packets alone on one thread (rays per second), then the pcap read back.
int bench_sim(const std::string& scenario, const std::string& profile, std::uint64_t seed, const std::string& out, bool keep) {
  auto cfg = pceslam::sim::scenario_defaults(scenario);
  if (!cfg) {
    std::fprintf(stderr, "pceslam-bench: unknown scenario %s\n", scenario.c_str());
    return 2;
  }
  try {
    pceslam::sim::apply_profile(*cfg, profile);
  } catch (const pceslam::settings::ConfigError& e) {
    std::fprintf(stderr, "pceslam-bench: %s\n", e.what());
    return 2;
  }
  cfg->seed = seed;
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  const pceslam::sim::Drive drive(*cfg);
  const double build_s = std::chrono::duration<double>(clock::now() - t0).count();
  const std::filesystem::path dir = out.empty() ? std::filesystem::temp_directory_path() / ("pceslam-bench-sim-" + scenario) : std::filesystem::path(out);
  const auto summary = drive.write(dir);
  const double total_s = build_s + summary.wall_seconds;
  // One thread, packets only: the ray-casting rate without parallelism or file output.
  double one_s = 0.0;
  std::uint64_t one_packets = 0;
  {
    const tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    const auto a = clock::now();
    for (std::uint64_t k = 0; k < drive.packet_count() && one_s < 3.0; ++k, ++one_packets) {
      volatile auto byte = drive.data_packet(k)[100];
      (void)byte;
      if (k % 256 == 0) one_s = std::chrono::duration<double>(clock::now() - a).count();
    }
    one_s = std::chrono::duration<double>(clock::now() - a).count();
  }
  const double rays_per_packet = static_cast<double>(summary.rays) / static_cast<double>(summary.data_packets);
  // Read back by our decoder: packets lost must be zero.
  const auto feed = pceslam::run::open_feed("pcap:" + (dir / "drive.pcap").string());
  std::uint64_t sweeps = 0;
  drv::Sweep sweep;
  for (double ms = 0; feed->next(sweep, ms);) ++sweeps;
  const auto& st = *feed->stats();
  std::printf("scenario=%s\nprofile=%s\nseed=%llu\nthreads=%u\nsim_seconds=%.3f\nroute_length_m=%.1f\ndistance_m=%.1f\n"
              "triangles=%zu\nworld_build_seconds=%.3f\nwrite_seconds=%.3f\ntotal_seconds=%.3f\nrealtime_factor=%.2f\n"
              "data_packets=%llu\nrays=%llu\nrays_per_s=%.0f\nsingle_thread_rays_per_s=%.0f\n"
              "decoded_sweeps=%llu\ndecoded_packets=%llu\npackets_lost=%llu\ngps_fixes=%llu\n",
              scenario.c_str(), profile.c_str(), static_cast<unsigned long long>(seed), std::thread::hardware_concurrency(),
              summary.sim_seconds, summary.route_length_m, summary.distance_m, summary.triangles, build_s,
              summary.wall_seconds, total_s, summary.sim_seconds / total_s,
              static_cast<unsigned long long>(summary.data_packets), static_cast<unsigned long long>(summary.rays),
              static_cast<double>(summary.rays) / summary.wall_seconds,
              one_s > 0 ? static_cast<double>(one_packets) * rays_per_packet / one_s : 0.0,
              static_cast<unsigned long long>(sweeps), static_cast<unsigned long long>(st.data_packets),
              static_cast<unsigned long long>(st.gaps + st.missing_packets + st.duplicates + st.late),
              static_cast<unsigned long long>(st.valid_fixes));
  if (!keep && out.empty()) std::filesystem::remove_all(dir);
  return 0;
}

/// Slam: the pipeline over a recording (default: the simulated 60 s demo drive), per stage;
/// then the same with the local-map search on the pipeline thread, to show what the
/// asynchronous search hides.
pceslam::run::StageLog run_slam(const std::string& input, bool async, bool sweep_to_sweep = false) {
  pceslam::run::StageLog log;
  auto feed = pceslam::run::open_feed(input);
  pceslam::pipeline::PipelineConfig cfg;
  cfg.mapping.async_search = async;
  cfg.sweep_to_sweep.enabled = sweep_to_sweep;
  if (feed->compensated()) cfg.deskew = pceslam::pipeline::Deskew::none;
  std::unique_ptr<pceslam::pipeline::Odometry> odo;
  drv::Sweep s;
  double decode_ms = 0;
  while (feed->next(s, decode_ms)) {
    if (!odo) odo = std::make_unique<pceslam::pipeline::Odometry>(cfg, feed->rings(s));
    log.add(odo->process(s), decode_ms);
  }
  return log;
}

int bench_slam(std::vector<std::string> inputs, bool release_memory) {
  if (!release_memory && !pceslam::drivers::retain_freed_memory()) std::fprintf(stderr, "pceslam-bench: mallopt refused\n");
  std::printf("retain_freed_memory=%d\n", release_memory ? 0 : 1);
  std::filesystem::path tmp;
  if (inputs.empty()) {
    auto cfg = *pceslam::sim::scenario_defaults("demo");
    tmp = std::filesystem::temp_directory_path() / "pceslam-bench-slam";
    pceslam::sim::Drive(cfg).write(tmp);
    inputs.push_back("pcap:" + (tmp / "drive.pcap").string());
  }
  using pceslam::run::percentile;
  const auto faults = [] {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return u.ru_minflt + u.ru_majflt;
  };
  // Several inputs (the KITTI snippets): each run on its own, the figures pooled over all sweeps.
  pceslam::run::StageLog a, b, c;
  long faults_a = 0;
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    const long faults0 = faults();
    const auto ai = run_slam(inputs[i], true);
    faults_a += faults() - faults0;
    if (inputs.size() > 1) {
      std::printf("input_%zu=%s\ninput_%zu_median_ms=%.3f\ninput_%zu_p99_ms=%.3f\n", i, inputs[i].c_str(), i,
                  percentile(ai.series("total"), 0.5), i, percentile(ai.series("total"), 0.99));
    }
    a.append(ai);
    b.append(run_slam(inputs[i], false));
    c.append(run_slam(inputs[i], true, true));
  }
  std::string input;
  for (const auto& in : inputs) input += (input.empty() ? "" : ",") + in;
  const auto& total = a.series("total");
  std::printf("input=%s\nsweeps=%zu\nmedian_ms=%.3f\np99_ms=%.3f\n", input.c_str(), a.sweeps(), percentile(total, 0.5),
              percentile(total, 0.99));
  a.print(stdout, {"decode", "features", "sweep_to_sweep", "deskew", "map_search_wait", "sweep_to_map", "map_update"});
  std::printf("page_faults=%ld\n", faults_a);
  // Overlap: the search runs on its own thread for build ms; the pipeline waits only wait ms.
  const double build = percentile(a.series("map_search_async"), 0.5), wait = percentile(a.series("map_search_wait"), 0.5);
  std::printf("map_search_async_median_ms=%.3f\nmap_search_hidden_pct=%.1f\n", build, build > 0 ? 100.0 * (1.0 - wait / build) : 0.0);
  // Sweep-to-sweep (off by default): its cost, and how much its four batches overlap on the cores.
  std::printf("s2s_median_ms=%.3f\ns2s_p99_ms=%.3f\ns2s_stage_median_ms=%.3f\ns2s_batches_sum_over_max=%.2f\n",
              percentile(c.series("total"), 0.5), percentile(c.series("total"), 0.99),
              percentile(c.series("sweep_to_sweep"), 0.5), c.batch_overlap());
  std::printf("sync_map_median_ms=%.3f\nsync_map_p99_ms=%.3f\n", percentile(b.series("total"), 0.5),
              percentile(b.series("total"), 0.99));
  if (!tmp.empty()) std::filesystem::remove_all(tmp);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pceslam benchmarks (key=value output)"};
  app.require_subcommand(1);
  auto* decode = app.add_subcommand("decode", "data-packet decoding on one thread");
  std::string file = PCESLAM_DEFAULT_CAPTURE;
  double seconds = 3.0;
  decode->add_option("file", file, "capture (default: the VeloView VLP-16 capture)")->check(CLI::ExistingFile);
  decode->add_option("--seconds", seconds, "minimum measuring time per figure")->check(CLI::PositiveNumber);
  std::size_t pcl_copies = 50;
  decode->add_option("--pcl-copies", pcl_copies, "copies of the capture fed to PCL's VLPGrabber (0: skip it)");
  auto* simc = app.add_subcommand("sim", "pceslam-sim: a whole scenario, its speed, and the pcap read back");
  std::string scenario = "urban-loop", out, profile = "real";
  std::uint64_t seed = 1;
  bool keep = false;
  simc->add_option("--scenario", scenario, "scenario (default urban-loop: 1 km)");
  simc->add_option("--profile", profile, "real or ideal, as pceslam-sim's --profile")->capture_default_str();
  simc->add_option("--seed", seed, "seed");
  simc->add_option("--out", out, "keep the drive in this directory (default: a temporary one, removed)");
  simc->add_flag("--keep", keep, "keep the temporary directory");
  auto* slam = app.add_subcommand("slam", "the pipeline per stage (default: the simulated demo drive)");
  std::vector<std::string> slam_input;
  slam->add_option("--input", slam_input, "pcap:FILE, kitti:DIR or pcd:DIR; repeat to pool several recordings");
  bool release_memory = false;
  slam->add_flag("--release-memory", release_memory,
                 "leave glibc's default of returning freed memory to the kernel (to compare; see retain_freed_memory)");
  auto* latency = app.add_subcommand("latency", "end to end: sweep's last packet sent -> its pose in a subscriber, through pceslamd");
  std::string latency_input;
  double latency_rate = 1.0;
  std::size_t reorder_window = 0;  // pceslamd's default (sensor.reorder_window)
  latency->add_option("--input", latency_input, "capture to send (default: the simulated demo drive)")->check(CLI::ExistingFile);
  latency->add_option("--rate", latency_rate, "send rate, 1 = as recorded")->check(CLI::Range(0.1, 10.0));
  latency->add_option("--reorder-window", reorder_window, "pceslamd's sensor.reorder_window (packets held back to reorder)");
  std::vector<std::string> latency_sets;
  latency->add_option("--set", latency_sets, "KEY=VALUE passed on to pceslamd (repeatable)");
  std::string latency_mode = "both", roudi_config = PCESLAM_SOURCE_DIR "/config/roudi.toml";
  unsigned latency_load = 0;
  latency->add_option("--load", latency_load, "busy threads of the bench's own while it measures (another program loading the cores)")
      ->check(CLI::Range(0U, 64U));
  latency->add_option("--mode", latency_mode, "network, shm or both")->check(CLI::IsMember({"network", "shm", "both"}));
  latency->add_option("--roudi-config", roudi_config, "iox-roudi configuration, when the bench starts RouDi itself");
  auto* rss = app.add_subcommand("rss", "pceslamd's resident memory over a simulated 1-hour drive, replayed as fast as it runs");
  pceslam::bench::RssOptions rss_options;
  rss_options.work = std::filesystem::temp_directory_path() / "pceslam-bench-rss";
  rss->add_option("--input", rss_options.input, "capture to replay (default: simulate the drive into --work)")->check(CLI::ExistingFile);
  rss->add_option("--work", rss_options.work, "work directory: the drive (reused if its scenario.yaml matches), map/, pceslamd.log");
  rss->add_option("--minutes", rss_options.minutes, "simulated minutes of the drive (default 60: one pass of the route; with --input, the plot's span)")
      ->check(CLI::Range(1, 60));
  rss->add_option("--set", rss_options.sets, "KEY=VALUE passed on to pceslamd (repeatable)");
  rss->add_option("--csv", rss_options.csv, "write minute,rss_mb,hwm_mb,disk_mb,anon_mb,file_mb,sweeps,wall_s here");
  rss->add_option("--png", rss_options.png, "plot RSS and the map's disk size against simulated minutes here");
  rss->add_option("--domain", rss_options.domain_id, "DDS domain for the daemon (default: 201 + pid % 30)")->check(CLI::Range(1, 230));
  rss->add_flag("--quiet", rss_options.quiet, "no progress line");
  auto* soak = app.add_subcommand("soak", "pceslamd fed live over loopback for minutes on end, every topic read, the daemon sampled");
  pceslam::bench::SoakOptions soak_options;
  soak_options.work = std::filesystem::temp_directory_path() / "pceslam-bench-soak";
  soak->add_option("--input", soak_options.input, "capture to send (default: simulate an urban-loop drive into --work)")->check(CLI::ExistingFile);
  soak->add_option("--work", soak_options.work, "work directory: the drive (reused if its scenario.yaml matches), map/, pceslamd.log");
  soak->add_option("--rate", soak_options.rate, "send rate, 1 = as recorded (default 4)")->check(CLI::Range(0.1, 10.0));
  soak->add_option("--minutes", soak_options.minutes, "wall minutes of sending (default 8; the drive is rate x minutes long, at most 60 min)")
      ->check(CLI::Range(2.0, 600.0));
  soak->add_option("--interval", soak_options.interval_s, "seconds between samples of the daemon (default 10)")->check(CLI::Range(1.0, 600.0));
  soak->add_option("--set", soak_options.sets, "KEY=VALUE passed on to pceslamd (repeatable)");
  soak->add_option("--csv", soak_options.csv, "write one row per sample here (minute,rss_mb,hwm_mb,fds,threads,cpu_pct,latency_p50_ms,...)");
  soak->add_option("--png", soak_options.png, "plot the samples against wall minutes here");
  soak->add_option("--domain", soak_options.domain_id, "DDS domain for the daemon (default: 60 + pid % 30)")->check(CLI::Range(1, 230));
  soak->add_flag("--quiet", soak_options.quiet, "no progress line");
  auto* jitter = app.add_subcommand("jitter", "this machine's timing noise: a fixed computation every 100 ms, like a sweep");
  double jitter_ms = 6.0;
  std::size_t jitter_periods = 600, jitter_threads = 2;
  jitter->add_option("--work-ms", jitter_ms, "the computation's time on one core (default 6: the pipeline's median)")->check(CLI::Range(0.1, 90.0));
  jitter->add_option("--periods", jitter_periods, "how many (default 600: the demo drive's sweeps)")->check(CLI::Range(10, 100000));
  jitter->add_option("--threads", jitter_threads, "then split over this many threads (default 2)")->check(CLI::Range(1, 64));
  auto* lossy = app.add_subcommand("lossy", "a copy of a capture with packets removed: lost data made to order, to run the pipeline on");
  std::string lossy_in, lossy_out, lossy_spec;
  lossy->add_option("input", lossy_in, "capture (classic pcap, Ethernet)")->required()->check(CLI::ExistingFile);
  lossy->add_option("output", lossy_out, "the copy")->required();
  lossy->add_option("--loss", lossy_spec,
                    "burst:COUNT/EVERY_S[@AT_S], random:P[/SEED], window:DURATION_S/EVERY_S[@AT_S] or silence:DURATION_S@AT_S")
      ->required();
  CLI11_PARSE(app, argc, argv);
  try {
    if (lossy->parsed()) {
      pceslam::drivers::PacketLoss loss;
      try {
        loss = pceslam::drivers::parse_packet_loss(lossy_spec);
      } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "pceslam-bench lossy: --loss: %s\n", e.what());
        return 2;
      }
      const auto st = pceslam::drivers::remove_packets(lossy_in, lossy_out, loss);
      std::printf("data_packets=%llu\ndata_removed=%llu\nposition_removed=%llu\n", static_cast<unsigned long long>(st.data_packets),
                  static_cast<unsigned long long>(st.data_removed), static_cast<unsigned long long>(st.position_removed));
      return 0;
    }
    if (rss->parsed()) return pceslam::bench::bench_rss(rss_options);
    if (soak->parsed()) return pceslam::bench::bench_soak(soak_options);
    if (jitter->parsed()) return pceslam::bench::bench_jitter(jitter_ms, jitter_periods, jitter_threads);
    if (slam->parsed()) return bench_slam(slam_input, release_memory);
    if (latency->parsed()) {
      std::filesystem::path tmp;
      if (latency_input.empty()) {
        tmp = std::filesystem::temp_directory_path() / "pceslam-bench-latency";
        pceslam::sim::Drive(*pceslam::sim::scenario_defaults("demo")).write(tmp);
        latency_input = (tmp / "drive.pcap").string();
      }
      const int rc =
          pceslam::bench::bench_latency({latency_input, latency_rate, reorder_window, latency_sets, latency_mode, roudi_config, latency_load});
      if (!tmp.empty()) std::filesystem::remove_all(tmp);
      return rc;
    }
    if (decode->parsed()) return bench_decode(file, seconds, pcl_copies);
    if (simc->parsed()) return bench_sim(scenario, profile, seed, out, keep);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pceslam-bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
