// pceslam-sim: a simulated VLP-16 drive with ground truth (README, BENCHMARK.md).
#include <CLI/CLI.hpp>

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <exception>
#include <iostream>
#include <string>
#include <vector>

#include "pceslam/sim/drive.hpp"

namespace sim = pceslam::sim;

int main(int argc, char** argv) {
  CLI::App app{"pceslam-sim: writes DIR/drive.pcap (a VLP-16's UDP packets), DIR/groundtruth.tum, DIR/sweeps.csv,\n"
               "DIR/groundtruth_geo.csv, DIR/scenario.yaml and DIR/overview.png for a procedural scenario."};
  std::string scenario, config_file, out;
  std::uint64_t seed = 0, world_seed = 0;
  double duration = -1.0;
  std::vector<std::string> sets;
  bool noise_off = false, list = false, print = false, quiet = false;
  std::string profile = "real";
  app.add_option("--scenario", scenario, "urban-loop, parking, tunnel, repeated-streets, demo, rough, city or highway");
  app.add_option("--seed", seed, "seed of the traffic, the sensor noise and the GPS errors; the same seeds give the same bytes");
  app.add_option("--world-seed", world_seed,
                 "seed of the static world and so of the ground truth path (0 = --seed); one world_seed and two seeds "
                 "drive the same streets with other traffic and noise");
  app.add_option("--profile", profile,
                 "real: the unit's calibration errors, a tilted mount and the body's roll, pitch and vibration (BENCHMARK.md "
                 "lists their magnitudes); ideal: exact geometry, for tests. Not applied over --config unless given")
      ->check(CLI::IsMember(sim::profile_names()))
      ->capture_default_str();
  app.add_option("--config", config_file, "a scenario.yaml to start from (reproduces that run)")->check(CLI::ExistingFile);
  app.add_option("--out", out, "output directory (created)");
  app.add_option("--duration", duration, "seconds of data (shorthand for --set duration_s=...)");
  app.add_option("--set", sets, "KEY=VALUE, any parameter (see --list); repeatable");
  app.add_flag("--noise-off", noise_off, "no range noise, dropouts or GPS error");
  app.add_flag("--list", list, "print the scenarios and every parameter, then exit");
  app.add_flag("--print-config", print, "print the effective configuration as YAML, then exit");
  app.add_flag("--quiet", quiet, "no progress line");
  CLI11_PARSE(app, argc, argv);

  if (list) {
    std::cout << "scenarios:";
    for (const auto& n : sim::scenario_names()) std::cout << " " << n;
    std::cout << "\nprofiles:";
    for (const auto& n : sim::profile_names()) std::cout << " " << n;
    std::cout << "\nparameters:\n";
    for (const auto& p : sim::parameter_table().keys()) {
      std::cout << "  " << p.key << " (" << p.type << (p.range().empty() ? "" : " " + p.range()) << "): " << p.description << "\n";
    }
    return 0;
  }
  sim::SimConfig cfg;
  try {
    if (!config_file.empty()) {
      cfg = sim::load_yaml(config_file);
      if (!scenario.empty() && scenario != cfg.scenario) {
        std::cerr << "pceslam-sim: --scenario " << scenario << " contradicts " << config_file << " (" << cfg.scenario << ")\n";
        return 2;
      }
    } else {
      const auto d = sim::scenario_defaults(scenario.empty() ? "urban-loop" : scenario);
      if (!d) {
        std::cerr << "pceslam-sim: unknown scenario '" << scenario << "' (see --list)\n";
        return 2;
      }
      cfg = *d;
    }
    // Over the scenario's defaults; a scenario.yaml already holds the values of its run.
    if (config_file.empty() || app.count("--profile") > 0) sim::apply_profile(cfg, profile);
    if (app.count("--seed") > 0) cfg.seed = seed;
    if (app.count("--world-seed") > 0) cfg.world_seed = world_seed;
    if (noise_off) {
      cfg.sensor.range_noise_m = 0;
      cfg.sensor.dropout = 0;
      cfg.gps.sigma_h_m = 0;
      cfg.gps.sigma_v_m = 0;
    }
    if (duration >= 0) sets.insert(sets.begin(), "duration_s=" + std::to_string(duration));
    sim::parameter_table().set_all(cfg, sets);
  } catch (const pceslam::settings::ConfigError& e) {
    std::cerr << "pceslam-sim: " << e.what() << "\n";
    return 2;
  }
  if (const auto errors = sim::validate(cfg); !errors.empty()) {
    for (const auto& e : errors) std::cerr << "pceslam-sim: " << e << "\n";
    return 2;
  }
  if (print) {
    std::cout << sim::to_yaml(cfg);
    return 0;
  }
  if (out.empty()) {
    std::cerr << "pceslam-sim: --out DIR is required\n";
    return 2;
  }
  try {
    const auto t0 = std::chrono::steady_clock::now();
    const sim::Drive drive(cfg);
    const double build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const bool tty = isatty(STDERR_FILENO) != 0;
    double last_report = -1.0;
    auto progress = [&](double done, double total) {
      if (quiet) return;
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() - build_s;
      const double rate = wall > 0 ? done / wall : 0.0;
      const double eta = rate > 0 ? (total - done) / rate : 0.0;
      if (!tty && done < total && done - last_report < total / 10) return;
      last_report = done;
      std::fprintf(stderr, "%ssim %7.1f / %.1f s  %5.1fx real time  ETA %4.0f s%s", tty ? "\r" : "", done, total, rate, eta,
                   tty ? "" : "\n");
      std::fflush(stderr);
    };
    const sim::RunSummary s = drive.write(out, progress);
    if (!quiet && tty) std::fputc('\n', stderr);
    std::printf("scenario=%s\nseed=%llu\nworld_seed=%llu\nout=%s\nsim_seconds=%.3f\nroute_length_m=%.1f\ndistance_m=%.1f\n"
                "data_packets=%llu\nposition_packets=%llu\nsweeps=%llu\nrays=%llu\nreturns=%llu\ngps_fixes=%llu\n"
                "gps_outage_epochs=%llu\ntriangles=%zu\nworld_build_seconds=%.3f\nwall_seconds=%.3f\nrealtime_factor=%.2f\n",
                cfg.scenario.c_str(), static_cast<unsigned long long>(cfg.seed),
                static_cast<unsigned long long>(sim::world_seed_of(cfg)), out.c_str(), s.sim_seconds,
                s.route_length_m, s.distance_m, static_cast<unsigned long long>(s.data_packets),
                static_cast<unsigned long long>(s.position_packets), static_cast<unsigned long long>(s.sweeps),
                static_cast<unsigned long long>(s.rays), static_cast<unsigned long long>(s.returns),
                static_cast<unsigned long long>(s.fixes), static_cast<unsigned long long>(s.outage_epochs), s.triangles,
                build_s, build_s + s.wall_seconds, s.sim_seconds / (build_s + s.wall_seconds));
  } catch (const std::exception& ex) {
    std::cerr << "pceslam-sim: " << ex.what() << "\n";
    return 1;
  }
  return 0;
}
