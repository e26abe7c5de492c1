// libFuzzer entry: the first byte picks a decoder, the rest is its input.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "pceslam/drivers/data_packet.hpp"
#include "pceslam/drivers/nmea.hpp"
#include "pceslam/drivers/pcap_source.hpp"
#include "pceslam/drivers/position_packet.hpp"
#include "pceslam/drivers/sweep_assembler.hpp"

using namespace pceslam::drivers;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::uint8_t which = data[0] % 5;
  const Bytes in(data + 1, size - 1);
  switch (which) {
    case 0: {  // data packet through every model's decoder
      const auto h = parse_data_packet(in);
      if (!h) break;
      std::vector<Point> pts;
      DropCounters drops;
      for (SensorModel m : {SensorModel::vlp16, SensorModel::vlp16_hires, SensorModel::hdl32e}) {
        DataPacketDecoder dec(m, DecoderConfig{});
        dec.decode(h.value(), in, 0, 0, kBlocksPerPacket, pts, drops);
        dec.decode(h.value(), in, 0, 3, 7, pts, drops);
      }
      break;
    }
    case 1: {  // position packet and its sentence
      const auto p = parse_position_packet(in);
      if (p) (void)parse_nmea(p->nmea);
      break;
    }
    case 2: {  // NMEA text
      // NOLINTNEXTLINE(cppcoreguidelines-pro-type-reinterpret-cast)
      (void)parse_nmea(std::string_view(reinterpret_cast<const char*>(in.data()), in.size()));
      break;
    }
    case 3: {  // a stream of data and position packets into the assembler
      AssemblerConfig cfg;
      cfg.emit_partial = true;
      SweepAssembler a(cfg, [](Sweep&&) {}, [](const GpsFix&) {});
      std::size_t at = 0;
      std::int64_t t = 1'700'000'000'000'000'000LL;
      while (at < in.size()) {
        const std::size_t len = in[at] % 2 == 0 ? kDataPacketSize : kPositionPacketSize;
        const std::size_t n = std::min(len, in.size() - at - 1);
        const Bytes chunk = in.subspan(at + 1, n);
        if (len == kDataPacketSize) {
          a.push_data(chunk, t);
        } else {
          a.push_position(chunk, t);
        }
        t += 1'327'000;
        at += 1 + n;
      }
      a.finish();
      break;
    }
    case 4: {  // a captured frame of any link type
      if (in.empty()) break;
      Datagram d;
      DropReason r{};
      for (int dlt : {1, 113, 276, 12, 0, 108}) {
        (void)PcapSource::parse_frame(dlt, in.subspan(1), static_cast<std::uint32_t>(in.size() - 1 + in[0] % 3), PortConfig{}, d, r);
      }
      break;
    }
    default: break;
  }
  return 0;
}
