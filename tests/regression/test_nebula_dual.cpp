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

  // Nearest point of the same ring in `sweep`, and its distance, for a reference point.
  const auto nearest = [](const Sweep& sweep, const RefPoint& r) {
    double best = 1e18;
    const Point* at = nullptr;
    for (const auto& p : sweep.points) {
      if (p.ring != r.channel) continue;
      const double dx = static_cast<double>(p.x - r.x), dy = static_cast<double>(p.y - r.y),
                   dz = static_cast<double>(p.z - r.z);
      const double e = dx * dx + dy * dy + dz * dz;
      if (e < best) {
        best = e;
        at = &p;
      }
    }
    return std::pair{std::sqrt(best), at};
  };
  // Our sweep that holds nebula's cloud: the one nearest a sample of its points.
  std::size_t best = 0;
  double best_sum = 1e18;
  for (std::size_t s = 0; s < d.sweeps.size(); ++s) {
    double sum = 0.0;
    for (std::size_t i = 0; i < ref.size(); i += 97) sum += nearest(d.sweeps[s], ref[i]).first;
    if (sum < best_sum) {
      best_sum = sum;
      best = s;
    }
  }
  const Sweep& ours = d.sweeps[best];
  INFO("sweep " << best << " of " << d.sweeps.size() << " with " << ours.points.size() << " points");
  CHECK(ours.points.size() == Approx(ref.size()).epsilon(0.01));

  // nebula's return classes: 6 IDENTICAL (one return), and for two returns 9 / 10 the brighter
  // and 4 / 5 the weaker one. Ours: one return is last|strongest; of two, the brighter carries
  // the strongest bit.
  constexpr auto kStrongest = static_cast<std::uint8_t>(ReturnFlag::strongest);
  const auto nebula_two_returns = [](const RefPoint& r) { return r.return_type != 6; };
  const auto nebula_brighter = [](const RefPoint& r) { return r.return_type == 6 || r.return_type == 9 || r.return_type == 10; };

  // Where both decoders agree on the azimuth, they give the same point: the even blocks 0-8
  // (nebula's time_stamp uses single-return timing, so block b is stamped from b x 110.592 us).
  // The tolerance is nebula's rounding of the azimuth to 0.01 degree (range x 8.7e-5).
  // Elsewhere nebula's azimuth differs from ours and the manual's by up to one firing's gap
  // (0.4 degrees at 600 rpm), so only that bound is checked:
  // - odd blocks take the next pair's azimuth (nebula carries azimuth_next from block 2k to 2k+1);
  // - block 10, the last pair's even block, gets no azimuth gap at all.
  std::size_t even = 0, even_ok = 0, class_ok = 0, other = 0;
  double other_max = 0.0;
  for (const auto& r : ref) {
    const auto [e, p] = nearest(ours, r);
    REQUIRE(p != nullptr);
    const double range = std::sqrt(static_cast<double>(r.x * r.x + r.y * r.y + r.z * r.z));
    const std::uint32_t block = r.time_stamp_ns / 110'592;
    if (block % 2 == 0 && block < 10) {
      ++even;
      const bool same = e < 0.0005 + range * 1e-4;
      even_ok += same ? 1U : 0U;
      const bool ours_brighter = (p->return_type & kStrongest) != 0;
      class_ok += same && ours_brighter == nebula_brighter(r) ? 1U : 0U;
    } else {
      ++other;
      other_max = std::max(other_max, e / range);
    }
  }
  CHECK(even > 12000);
  CHECK(even_ok == even);
  CHECK(class_ok == even);
  CHECK(other > 2000);
  CHECK(other_max < 0.45 * 3.14159265 / 180.0);

  // The same firings hold two returns in both decoders.
  std::map<std::pair<std::int64_t, std::uint16_t>, int> per_firing;
  for (const auto& p : ours.points) per_firing[{p.stamp_ns, p.ring}]++;
  std::size_t our_pairs = 0;
  for (const auto& [firing, n] : per_firing) our_pairs += n == 2 ? 1U : 0U;
  const auto ref_two = static_cast<std::size_t>(std::count_if(ref.begin(), ref.end(), nebula_two_returns));
  CHECK(our_pairs * 2 == ref_two);
}
