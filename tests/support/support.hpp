#pragma once
// Helpers shared by the tests: the shared data folder, pinned SHA-256, synthetic packet streams.
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pceslam/drivers/packet_source.hpp"
#include "pceslam/drivers/sweep.hpp"
#include "pceslam/drivers/sweep_assembler.hpp"
#include "pceslam/pipeline/tiles.hpp"

namespace pceslam::test {

/// ../shared/data/<rel>, as configured at build time.
std::filesystem::path shared_data(const std::string& rel);
/// Lower-case hex SHA-256 of a file's bytes.
std::string sha256_file(const std::filesystem::path& path);
/// Fails the current test unless `path` exists and hashes to `sha256`.
void require_pinned(const std::filesystem::path& path, const std::string& sha256);

/// `n` random points of a tile with intensity, spread over [-span, span]^2 (both signs of every
/// key) and heights -3 to 25 m.
pipeline::Tile random_points(std::size_t n, float span, std::uint32_t seed);

/// All datagrams of a capture, read as fast as possible; the source's counters in `stats`.
std::vector<drivers::Datagram> read_capture(const std::filesystem::path& path, drivers::SourceStats* stats = nullptr);

/// Runs a capture through a single-threaded assembler; returns the sweeps.
struct Decoded {
  std::vector<drivers::Sweep> sweeps;
  std::vector<drivers::GpsFix> fixes;
  drivers::DriverStats stats;
  drivers::SourceStats source;
};
Decoded decode_capture(const std::filesystem::path& path, const drivers::AssemblerConfig& config);
Decoded decode_datagrams(const std::vector<drivers::Datagram>& datagrams, const drivers::AssemblerConfig& config);

/// A synthetic VLP-16 stream: `packets` single-return packets at `rpm`, every channel returning
/// `raw` (2 mm units), stamps from `first_stamp_us`.
std::vector<drivers::Datagram> synthetic_vlp16(std::size_t packets, double rpm, std::uint32_t first_stamp_us,
                                               std::uint16_t raw = 5000, double start_azimuth_deg = 10.0);

/// Runs a shell command (stderr folded into stdout); its exit status and output.
struct CommandResult {
  int status = -1;
  std::string out;
};
CommandResult run_command(const std::string& command);

/// Sends `n` datagrams of `size` bytes (0xAB) to 127.0.0.1:`port`, paced so that loopback drops
/// none of them (a pause every 32).
void send_datagrams(std::uint16_t port, std::size_t n, std::size_t size);

/// A fresh empty directory under the build tree's test scratch area, named after `name`.
std::filesystem::path scratch_dir(const std::string& name);

/// The whole of a file's bytes (empty when it cannot be read).
std::string read_text(const std::filesystem::path& file);
/// Damages a file: the byte at `at` (from its end when negative) becomes `c`.
void overwrite_byte(const std::filesystem::path& file, std::streamoff at, char c = 'x');
/// `to` made a copy of the directory `from` (whatever was at `to` removed first).
std::filesystem::path copy_directory(const std::filesystem::path& from, const std::filesystem::path& to);

/// Root mean square of `v` (0 for none).
double rms(const std::vector<double>& v);

/// The key=value lines of a program's output, keys of lowercase letters and '_' (other lines
/// are ignored).
std::map<std::string, std::string> parse_summary(const std::string& out);

}  // namespace pceslam::test
