// pceslamd: the vehicle's LiDAR SLAM daemon (see README.md and daemon/include/pceslam/daemon/).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>

#include "pceslam/daemon/config.hpp"
#include "pceslam/daemon/daemon.hpp"
#include "pceslam/daemon/logging.hpp"
#include "pceslam/daemon/notify.hpp"
#include "pceslam/daemon/threads.hpp"
#include "pceslam/drivers/process.hpp"

namespace pd = pceslam::daemon;

int main(int argc, char** argv) {
  // Before any thread exists, so that all of them inherit the mask (signals go to run()).
  pd::block_signals();
  CLI::App app{"pceslamd: real-time LiDAR SLAM from a Velodyne VLP-16, published over DDS."};
  std::string config_file, check_file;
  std::vector<std::string> overrides;
  bool print = false, print_schema = false;
  app.add_option("--config", config_file, "YAML configuration (grouped: source, sensor, pipeline, map, gps, dds, logging)");
  app.add_option("--check-config", check_file, "check this configuration file and exit (0: valid, 2: not)");
  app.add_option("--set", overrides, "KEY=VALUE, overrides a key of the file (repeatable), e.g. --set source.type=pcap");
  app.add_flag("--print-config", print, "print the full effective configuration (defaults included) and exit");
  app.add_flag("--print-schema", print_schema, "print every key as a JSON Schema of the configuration file (for editors and deployment tools) and exit");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : pd::kExitBadConfig;
  }
  if (print_schema) {
    std::fputs(pd::json_schema().c_str(), stdout);
    return pd::kExitOk;
  }
  pd::DaemonConfig cfg;
  try {
    cfg = pd::load_config(!check_file.empty() ? check_file : config_file, overrides);
  } catch (const pd::ConfigError& e) {
    std::fprintf(stderr, "pceslamd: %s\n", e.what());
    return pd::kExitBadConfig;
  }
  if (!check_file.empty()) {
    std::printf("%s: valid\n", check_file.c_str());
    return pd::kExitOk;
  }
  if (print) {
    std::fputs(pd::to_yaml(cfg).c_str(), stdout);
    return pd::kExitOk;
  }
  try {
    pd::Log log(cfg.logging);
    auto& l = log.logger();
    l.info("pceslamd starting, configuration {}", config_file.empty() ? "(defaults)" : config_file);
    for (const auto& k : pd::schema()) l.info("config {} = {}", k.key, pd::get_key(cfg, k.key));
    pd::Notifier notifier;
    if (notifier.enabled()) {
      l.info("systemd notify socket present, watchdog {}", notifier.watchdog_interval().count() > 0
                                                                 ? std::to_string(notifier.watchdog_interval().count() / 1000) + " ms"
                                                                 : std::string("off"));
    }
    pceslam::drivers::retain_freed_memory();  // the program's allocator policy, before the threads start
    pd::Daemon daemon(cfg, log, notifier);
    return daemon.run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pceslamd: %s\n", e.what());
    return pd::kExitStartFailed;
  }
}
