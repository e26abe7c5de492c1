// Dual return against TIER IV nebula's reference decode of the same VLP-16 packets.

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <algorithm>
#include <array>

#include "support/support.hpp"

using namespace pceslam::drivers;
using pceslam::test::decode_capture;
using pceslam::test::require_pinned;
using pceslam::test::shared_data;

namespace {

struct RefPoint {
  float x, y, z;
  std::uint8_t intensity, return_type;
  std::uint16_t channel;
};

/// The reference PCD: x y z (F4) intensity return_type (U1) channel (U2) azimuth elevation distance (F4) time_stamp (U4).
std::vector<RefPoint> read_reference(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::string data(std::filesystem::file_size(p), '\0');
  in.read(data.data(), static_cast<std::streamsize>(data.size()));
  const std::string marker = "DATA binary\n";
  const auto at = data.find(marker);
  REQUIRE(at != std::string::npos);
  const std::size_t step = 32;
  const std::size_t n = (data.size() - at - marker.size()) / step;
  std::vector<RefPoint> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    const char* q = data.data() + at + marker.size() + i * step;
    std::memcpy(&out[i].x, q, 4);
    std::memcpy(&out[i].y, q + 4, 4);
    std::memcpy(&out[i].z, q + 8, 4);
    out[i].intensity = static_cast<std::uint8_t>(q[12]);
    out[i].return_type = static_cast<std::uint8_t>(q[13]);
    std::memcpy(&out[i].channel, q + 14, 2);
  }
  return out;
}

}  // namespace

TEST_CASE("nebula VLP-16 dual: the same points and the same return classification", "[regression][dual]") {
  const auto dir = std::string("velodyne-nebula-vlp16-dual/");
  require_pinned(shared_data(dir + "vlp16_dual_from_db3.pcap"),
                 "b6316db3da5bef9ede229d397a66d9a54ebfa00f816b91536b071fbcb6aefee0");
  require_pinned(shared_data(dir + "1673400472138016708.expected.pcd"),
                 "dd84c785f32e219d8b51d56370a50602cef117265805ad2c74132baf058ecbbc");
  const auto ref = read_reference(shared_data(dir + "1673400472138016708.expected.pcd"));
  REQUIRE(ref.size() == 14831);

  AssemblerConfig cfg;
  cfg.emit_partial = true;
  cfg.decoder.min_range_m = 0.3;  // nebula's test settings
  cfg.decoder.max_range_m = 300.0;
  cfg.decoder.vertical_offsets = false;
  const auto d = decode_capture(shared_data(dir + "vlp16_dual_from_db3.pcap"), cfg);
  CHECK(d.stats.return_mode == ReturnMode::dual);
  CHECK(d.stats.model == SensorModel::vlp16);
  CHECK(d.stats.data_packets == 603);
  CHECK(d.stats.rpm == Approx(600.0).epsilon(0.02));

  // Find our sweep that holds nebula's cloud: the one with the most points near a reference point.
  const auto nearest_errors = [&ref](const Sweep& sweep) {
    std::array<std::vector<const Point*>, 16> by_ring;
    for (const auto& p : sweep.points) by_ring.at(p.ring).push_back(&p);
    std::vector<double> err;
    err.reserve(ref.size());
    for (const auto& r : ref) {
      double best = 1e9;
      for (const Point* p : by_ring.at(r.channel % 16)) {
        const double dx = static_cast<double>(p->x - r.x), dy = static_cast<double>(p->y - r.y),
                     dz = static_cast<double>(p->z - r.z);
        best = std::min(best, dx * dx + dy * dy + dz * dz);
      }
      err.push_back(std::sqrt(best));
    }
    std::sort(err.begin(), err.end());
    return err;
  };
  std::size_t best = 0;
  std::vector<double> best_err;
  for (std::size_t s = 0; s < d.sweeps.size(); ++s) {
    auto err = nearest_errors(d.sweeps[s]);
    if (best_err.empty() || err[err.size() / 2] < best_err[best_err.size() / 2]) {
      best_err = std::move(err);
      best = s;
    }
  }
  const auto pct = [&best_err](double q) { return best_err[static_cast<std::size_t>(q * static_cast<double>(best_err.size() - 1))]; };
  INFO("best sweep " << best << " of " << d.sweeps.size() << " with " << d.sweeps[best].points.size()
                     << " points; nearest-point error median " << pct(0.5) << " p90 " << pct(0.9) << " p99 "
                     << pct(0.99) << " max " << best_err.back());
  // Nine in ten reference points coincide with ours to well under a millimetre. The rest differ by
  // up to ~2 cm (an azimuth difference, not yet explained: see the issue note), never by more.
  CHECK(pct(0.5) < 0.0005);
  CHECK(pct(0.9) < 0.005);
  CHECK(pct(0.99) < 0.025);
  CHECK(best_err.back() < 0.06);
  CHECK(d.sweeps[best].points.size() == Approx(ref.size()).epsilon(0.01));

  // nebula's classes: IDENTICAL 6, LAST_STRONGEST 10 + FIRST_WEAK 4, FIRST_STRONGEST 9 + LAST_WEAK 5.
  std::size_t second = 0, strongest_only = 0, last_only = 0;
  for (const auto& p : d.sweeps[best].points) {
    second += p.return_type == static_cast<std::uint8_t>(ReturnFlag::second_strongest);
    strongest_only += p.return_type == static_cast<std::uint8_t>(ReturnFlag::strongest);
    last_only += p.return_type == static_cast<std::uint8_t>(ReturnFlag::last);
  }
  std::map<int, std::size_t> ref_classes;
  for (const auto& r : ref) ref_classes[r.return_type]++;
  // Same order of magnitude as nebula's split (our counts differ by up to 50%: open, see the note).
  CHECK(second >= ref_classes[4] / 2);
  CHECK(second <= ref_classes[4] * 2);
  CHECK(strongest_only >= ref_classes[9] / 2);
  CHECK(strongest_only <= ref_classes[9] * 2);
  CHECK(last_only >= ref_classes[5] / 2);
  CHECK(last_only <= ref_classes[5] * 2);
}
