#include "pceslam/drivers/capture_edit.hpp"

#include <pcap/pcap.h>

#include <charconv>
#include <cmath>
#include <memory>
#include <random>
#include <stdexcept>

#include "pceslam/drivers/data_packet.hpp"
#include "pceslam/drivers/packet_writer.hpp"
#include "pceslam/drivers/position_packet.hpp"

namespace pceslam::drivers {
namespace {

double number(const std::string& spec, const std::string& text, const char* what) {
  double v = 0.0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size() || !std::isfinite(v) || v < 0.0) {
    throw std::invalid_argument("packet loss '" + spec + "': " + what + " '" + text + "' is not a number >= 0");
  }
  return v;
}

/// The UDP payload's size of an Ethernet / IPv4 / UDP frame, or 0 for anything else.
std::size_t udp_payload_size(const std::uint8_t* f, std::size_t n) {
  std::size_t at = 14;
  if (n < at + 20) return 0;
  std::uint16_t type = static_cast<std::uint16_t>(f[12] << 8 | f[13]);
  if (type == 0x8100 && n >= 18 + 20) {  // one VLAN tag
    type = static_cast<std::uint16_t>(f[16] << 8 | f[17]);
    at = 18;
  }
  if (type != 0x0800 || (f[at] >> 4) != 4 || f[at + 9] != 17) return 0;
  const std::size_t ihl = static_cast<std::size_t>(f[at] & 0x0F) * 4;
  if (n < at + ihl + 8) return 0;
  return n - at - ihl - 8;
}

}  // namespace

PacketLoss parse_packet_loss(const std::string& spec) {
  const auto colon = spec.find(':');
  if (colon == std::string::npos) throw std::invalid_argument("packet loss '" + spec + "': expected KIND:PARAMETERS");
  const std::string kind = spec.substr(0, colon);
  std::string rest = spec.substr(colon + 1);
  PacketLoss loss;
  std::string at;
  if (const auto a = rest.find('@'); a != std::string::npos) {
    at = rest.substr(a + 1);
    rest = rest.substr(0, a);
  }
  if (!at.empty()) loss.at_s = number(spec, at, "time");
  const auto slash = rest.find('/');
  const std::string first = rest.substr(0, slash);
  const std::string second = slash == std::string::npos ? "" : rest.substr(slash + 1);
  if (kind == "burst" || kind == "window") {
    if (second.empty()) throw std::invalid_argument("packet loss '" + spec + "': expected " + kind + ":" + (kind == "burst" ? "COUNT" : "DURATION_S") + "/EVERY_S");
    loss.kind = kind == "burst" ? PacketLoss::Kind::burst : PacketLoss::Kind::window;
    if (kind == "burst") loss.count = static_cast<std::size_t>(number(spec, first, "count"));
    else loss.duration_s = number(spec, first, "duration");
    loss.every_s = number(spec, second, "period");
    if (loss.every_s <= 0.0) throw std::invalid_argument("packet loss '" + spec + "': the period must be above 0");
  } else if (kind == "random") {
    loss.kind = PacketLoss::Kind::random;
    loss.probability = number(spec, first, "probability");
    if (loss.probability > 1.0) throw std::invalid_argument("packet loss '" + spec + "': a probability is at most 1");
    if (!second.empty()) loss.seed = static_cast<std::uint64_t>(number(spec, second, "seed"));
  } else if (kind == "silence") {
    if (at.empty()) throw std::invalid_argument("packet loss '" + spec + "': expected silence:DURATION_S@AT_S");
    loss.kind = PacketLoss::Kind::silence;
    loss.duration_s = number(spec, first, "duration");
  } else {
    throw std::invalid_argument("packet loss '" + spec + "': unknown kind '" + kind + "' (burst, random, window, silence)");
  }
  return loss;
}

PacketLossStats remove_packets(const std::filesystem::path& in, const std::filesystem::path& out, const PacketLoss& loss) {
  char err[PCAP_ERRBUF_SIZE] = {};
  const std::unique_ptr<pcap_t, decltype(&pcap_close)> src(
      pcap_open_offline_with_tstamp_precision(in.c_str(), PCAP_TSTAMP_PRECISION_NANO, err), &pcap_close);
  if (!src) throw std::runtime_error(in.string() + ": " + err);
  if (pcap_datalink(src.get()) != DLT_EN10MB) throw std::runtime_error(in.string() + ": not an Ethernet capture");
  PcapWriter dst(out);
  std::mt19937_64 rng(loss.seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  PacketLossStats st;
  std::int64_t first_ns = -1;
  std::int64_t burst_due_ns = 0;  // the next burst starts at the first data packet from then on
  std::size_t burst_left = 0;
  pcap_pkthdr* h = nullptr;
  const u_char* frame = nullptr;
  int rc = 0;
  while ((rc = pcap_next_ex(src.get(), &h, &frame)) == 1) {
    const std::int64_t t_ns = static_cast<std::int64_t>(h->ts.tv_sec) * 1'000'000'000LL + static_cast<std::int64_t>(h->ts.tv_usec);
    if (first_ns < 0) {
      first_ns = t_ns;
      burst_due_ns = first_ns + static_cast<std::int64_t>(std::llround((loss.at_s > 0 ? loss.at_s : loss.every_s) * 1e9));
    }
    const double t = static_cast<double>(t_ns - first_ns) * 1e-9;
    const std::size_t payload = udp_payload_size(frame, h->caplen);
    const bool data = payload == kDataPacketSize, position = payload == kPositionPacketSize;
    if (data) ++st.data_packets;
    bool remove = false;
    switch (loss.kind) {
      case PacketLoss::Kind::burst:
        if (data && burst_left == 0 && t_ns >= burst_due_ns) {
          burst_left = loss.count;
          burst_due_ns += static_cast<std::int64_t>(std::llround(loss.every_s * 1e9));
        }
        if (data && burst_left > 0) {
          remove = true;
          --burst_left;
        }
        break;
      case PacketLoss::Kind::random: remove = data && uniform(rng) < loss.probability; break;
      case PacketLoss::Kind::window:
        if (data && t >= loss.at_s) remove = std::fmod(t - loss.at_s, loss.every_s) < loss.duration_s;
        break;
      case PacketLoss::Kind::silence: remove = t >= loss.at_s && t < loss.at_s + loss.duration_s; break;
    }
    if (remove) {
      if (data) ++st.data_removed;
      if (position) ++st.position_removed;
      continue;
    }
    dst.write_frame(t_ns, Bytes(frame, h->caplen), h->len);
  }
  if (rc == PCAP_ERROR) throw std::runtime_error(in.string() + ": " + pcap_geterr(src.get()));
  dst.flush();
  return st;
}

}  // namespace pceslam::drivers
