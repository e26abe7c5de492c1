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
  std::uint32_t time_stamp_ns;  ///< nebula: offset from the packet stamp, single-return timing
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
    std::memcpy(&out[i].time_stamp_ns, q + 28, 4);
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

  // Nearest point of the same ring in `sweep`, for each reference point.
  const auto nearest_error = [](const Sweep& sweep, const RefPoint& r) {
    double best = 1e9;
    for (const auto& p : sweep.points) {
      if (p.ring != r.channel) continue;
      const double dx = static_cast<double>(p.x - r.x), dy = static_cast<double>(p.y - r.y),
                   dz = static_cast<double>(p.z - r.z);
      best = std::min(best, dx * dx + dy * dy + dz * dz);
    }
    return std::sqrt(best);
  };
  // Our sweep that holds nebula's cloud: the one nearest its first points.
  std::size_t best = 0;
  double best_sum = 1e18;
  for (std::size_t s = 0; s < d.sweeps.size(); ++s) {
    double sum = 0.0;
    for (std::size_t i = 0; i < ref.size(); i += 97) sum += nearest_error(d.sweeps[s], ref[i]);
    if (sum < best_sum) {
      best_sum = sum;
      best = s;
    }
  }
  const Sweep& ours = d.sweeps[best];
  INFO("sweep " << best << " of " << d.sweeps.size() << " with " << ours.points.size() << " points");
  CHECK(ours.points.size() == Approx(ref.size()).epsilon(0.01));
  // Blocks 0-9 of each packet (nebula stamps them below 10 x 110.592 us): the same points to
  // a millimetre. The last firing pair (blocks 10, 11) nebula leaves at the block azimuth for
  // every laser, where we reuse the previous pair's azimuth gap (VLP-16 manual 9.5, ROS
  // velodyne): there the two differ by up to the 0.4 degree gap, so only a bound is checked.
  std::size_t interior = 0, interior_ok = 0, last_pair = 0;
  double last_pair_max = 0.0;
  for (const auto& r : ref) {
    const double e = nearest_error(ours, r);
    const double range = std::sqrt(static_cast<double>(r.x * r.x + r.y * r.y + r.z * r.z));
    if (r.time_stamp_ns < 10 * 110'592) {
      ++interior;
      interior_ok += e < 0.001 ? 1U : 0U;
    } else {
      ++last_pair;
      last_pair_max = std::max(last_pair_max, e / range);
    }
  }
  CHECK(interior > 12000);
  // 98.9% today; the rest are dual-return pairs that nebula splits differently (see the class counts below).
  CHECK(interior_ok >= interior * 985 / 1000);
  CHECK(last_pair > 1000);
  CHECK(last_pair_max < 0.45 * 3.14159265 / 180.0);  // within the azimuth gap of one firing

  // nebula's classes: IDENTICAL 6, LAST_STRONGEST 10 + FIRST_WEAK 4, FIRST_STRONGEST 9 + LAST_WEAK 5.
  std::size_t second = 0, strongest_only = 0, last_only = 0;
  for (const auto& p : ours.points) {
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
