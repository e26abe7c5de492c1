// pceslam-bench: benchmarks printed as key=value lines (see BENCHMARK.md). Not a test.
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <vector>

#include "pceslam/drivers/pcap_source.hpp"
#include "pceslam/drivers/sweep_assembler.hpp"

namespace drv = pceslam::drivers;

namespace {

/// Decode: every data packet of a capture (read into memory first) parsed and turned into
/// points on one thread, repeated for at least `seconds`; then the same through the whole
/// sweep assembler (reorder window, cuts, statistics).
int bench_decode(const std::string& path, double seconds) {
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
  while (elapsed < seconds) {
    drv::SweepAssembler a(drv::AssemblerConfig{}, [&](drv::Sweep&& s) {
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
  CLI11_PARSE(app, argc, argv);
  try {
    if (decode->parsed()) return bench_decode(file, seconds);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pceslam-bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
