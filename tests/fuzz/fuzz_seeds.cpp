// Writes a seed corpus for fuzz_decoders: well-formed inputs for each decoder, built by hand.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "pceslam/drivers/packet_writer.hpp"

using namespace pceslam::drivers;

namespace {
void write(const std::filesystem::path& dir, const std::string& name, std::uint8_t which, Bytes body) {
  std::ofstream f(dir / name, std::ios::binary);
  f.put(static_cast<char>(which));
  f.write(reinterpret_cast<const char*>(body.data()), static_cast<std::streamsize>(body.size()));
}
}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_seeds DIR\n");
    return 2;
  }
  const std::filesystem::path dir = argv[1];
  std::filesystem::create_directories(dir);
  int n = 0;
  for (ReturnMode mode : {ReturnMode::strongest, ReturnMode::last, ReturnMode::dual}) {
    for (std::uint8_t product : {0x21, 0x22, 0x24}) {
      DataPacketBuilder b(mode, product);
      for (std::size_t blk = 0; blk < 12; ++blk) {
        b.set_azimuth(blk, static_cast<std::uint16_t>(35800 + 40 * (mode == ReturnMode::dual ? blk / 2 : blk)) % 36000);
        for (std::size_t c = 0; c < 32; ++c) b.set_return(blk, c, static_cast<std::uint16_t>(100 + 97 * c), static_cast<std::uint8_t>(c));
      }
      b.set_stamp(3'599'999'000U);
      write(dir, "data" + std::to_string(n++), 0, b.bytes());
      std::vector<std::uint8_t> stream;
      for (int k = 0; k < 3; ++k) {
        stream.push_back(0);
        stream.insert(stream.end(), b.bytes().begin(), b.bytes().end());
      }
      write(dir, "stream" + std::to_string(n++), 3, stream);
    }
  }
  const std::vector<std::string> sentences = {
      "GPRMC,214106,A,3707.8178,N,12139.2690,W,010.3,188.2,230715,013.8,E,D",
      "GPRMC,081802.00,A,3649.7478558,N,00224.4542928,W,0.034,212.5,210116,0.0,E,A",
      "GPGGA,054423.00,3746.79275,N,12224.40754,W,1,05,2.58,73.0,M,-29.7,M,,",
      "GNRMC,105440.000,A,6012.5669,N,02449.6536,E,0.00,0.00,061112,,,D"};
  for (const auto& s : sentences) {
    const std::string text = nmea_sentence(s);
    // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast)
    write(dir, "nmea" + std::to_string(n++), 2, Bytes(reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
    const auto pos = build_position_packet(1'000'000, PpsStatus::locked, text);
    write(dir, "position" + std::to_string(n++), 1, pos);
  }
  std::printf("fuzz_seeds: %d seeds in %s\n", n, dir.c_str());
  return 0;
}
