#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace pceslam::bench {

struct RssOptions {
  std::filesystem::path input;    ///< capture to replay; empty: the simulated drive in `work`
  std::filesystem::path work;     ///< the drive (reused when its scenario.yaml matches), map/, pceslamd.log
  int minutes = 60;               ///< simulated minutes of the drive (pceslam-sim --duration minutes * 60)
  std::vector<std::string> sets;  ///< KEY=VALUE for pceslamd
  std::filesystem::path csv;      ///< minute,rss_mb,hwm_mb,disk_mb,... (empty: none)
  std::filesystem::path png;      ///< RSS and map disk size against simulated minutes (empty: none)
  std::uint32_t domain_id = 0;    ///< DDS domain of the daemon; 0: one from this process id
  bool quiet = false;             ///< no progress line
};

/// One sample of the daemon's memory, taken when a further simulated minute has been processed.
struct RssSample {
  double minute = 0;         ///< simulated minutes processed: sweeps / 600 (10 Hz at 600 rpm)
  std::uint64_t sweeps = 0;  ///< sweeps processed (pceslam/status)
  double wall_s = 0;         ///< seconds since the daemon started
  double rss_mb = 0;         ///< VmRSS, MB (10^6 bytes)
  double hwm_mb = 0;         ///< VmHWM: the peak VmRSS so far, MB
  double anon_mb = 0;        ///< RssAnon (heap, stacks, anonymous maps), MB
  double file_mb = 0;        ///< RssFile (binaries, libraries, mapped files), MB
  double disk_mb = 0;        ///< sum of the file sizes under the map directory, MB
};

/// Resident memory of a real pceslamd replaying a long drive as fast as it runs (a child
/// process, sampled from /proc/PID/status each simulated minute, minutes from pceslam/status
/// over DDS on loopback), and the map's size on disk; prints key=value lines.
int bench_rss(const RssOptions& options);

/// RSS (blue) and map disk size (red) in MB against simulated minutes, with ticks, tick labels,
/// the 500 MB target (grey) and minute 10 (dotted). Throws std::runtime_error when it cannot write.
void plot_rss(const std::filesystem::path& png, const std::vector<RssSample>& samples, double minutes);

}  // namespace pceslam::bench
