#pragma once
/// Deterministic randomness. Sequential draws use Rng; the noise of one ray is a pure function
/// of (seed, packet, channel, salt), so a parallel run gives the same bytes as a serial one.
#include <cmath>
#include <cstdint>
#include <numbers>

namespace pceslam::sim {

[[nodiscard]] constexpr std::uint64_t splitmix64(std::uint64_t x) noexcept {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

/// Uniform in [0, 1) from 53 bits.
[[nodiscard]] constexpr double unit_double(std::uint64_t bits) noexcept {
  return static_cast<double>(bits >> 11) * 0x1.0p-53;
}

/// A stateless hash of several keys: the stream a ray draws from.
[[nodiscard]] constexpr std::uint64_t hash_keys(std::uint64_t seed, std::uint64_t a, std::uint64_t b = 0,
                                                std::uint64_t c = 0) noexcept {
  return splitmix64(splitmix64(splitmix64(seed ^ 0x6A09E667F3BCC909ULL) ^ a) ^ (b * 0x9E3779B97F4A7C15ULL)) ^
         splitmix64(c + 0xBB67AE8584CAA73BULL);
}

/// A standard normal from two uniform draws (Box-Muller; written out so every libstdc++ gives the same value).
[[nodiscard]] inline double normal_from(std::uint64_t h1, std::uint64_t h2) noexcept {
  const double u1 = 1.0 - unit_double(h1);  // (0, 1]
  const double u2 = unit_double(h2);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

/// A small sequential generator (splitmix64 stream).
class Rng {
 public:
  explicit Rng(std::uint64_t seed) noexcept : state_(splitmix64(seed)) {}
  std::uint64_t next() noexcept {
    state_ += 0x9E3779B97F4A7C15ULL;
    return splitmix64(state_);
  }
  double uniform() noexcept { return unit_double(next()); }
  double uniform(double lo, double hi) noexcept { return lo + (hi - lo) * uniform(); }
  double normal() noexcept {
    const std::uint64_t a = next();
    return normal_from(a, next());
  }
  bool chance(double p) noexcept { return uniform() < p; }
  /// Integer in [lo, hi].
  int integer(int lo, int hi) noexcept {
    return lo + static_cast<int>(next() % static_cast<std::uint64_t>(hi - lo + 1));
  }
  /// A child generator for a named sub-task, independent of how many draws came before.
  [[nodiscard]] static Rng child(std::uint64_t seed, std::uint64_t stream) noexcept {
    return Rng(hash_keys(seed, stream, 0x5157));
  }

 private:
  std::uint64_t state_;
};

}  // namespace pceslam::sim
