#pragma once
/// Explicit little-endian reads and writes on byte spans. Network payloads are never
/// reinterpreted as structs (see ../shared/STYLE.md, "Bytes from the network").
#include <cstddef>
#include <cstdint>
#include <span>

namespace pceslam::drivers {

using Bytes = std::span<const std::uint8_t>;

/// Reads a little-endian u16 at `offset`; the caller has checked the size.
[[nodiscard]] inline std::uint16_t read_u16_le(Bytes b, std::size_t offset) noexcept {
  return static_cast<std::uint16_t>(b[offset] | (b[offset + 1] << 8));
}

/// Reads a little-endian u32 at `offset`; the caller has checked the size.
[[nodiscard]] inline std::uint32_t read_u32_le(Bytes b, std::size_t offset) noexcept {
  return static_cast<std::uint32_t>(b[offset]) | (static_cast<std::uint32_t>(b[offset + 1]) << 8) |
         (static_cast<std::uint32_t>(b[offset + 2]) << 16) |
         (static_cast<std::uint32_t>(b[offset + 3]) << 24);
}

/// Reads a big-endian (network order) u16 at `offset`.
[[nodiscard]] inline std::uint16_t read_u16_be(Bytes b, std::size_t offset) noexcept {
  return static_cast<std::uint16_t>((b[offset] << 8) | b[offset + 1]);
}

inline void write_u16_le(std::span<std::uint8_t> b, std::size_t offset, std::uint16_t v) noexcept {
  b[offset] = static_cast<std::uint8_t>(v & 0xFFu);
  b[offset + 1] = static_cast<std::uint8_t>(v >> 8);
}

inline void write_u32_le(std::span<std::uint8_t> b, std::size_t offset, std::uint32_t v) noexcept {
  for (std::size_t i = 0; i < 4; ++i) b[offset + i] = static_cast<std::uint8_t>((v >> (8 * i)) & 0xFFu);
}

inline void write_u16_be(std::span<std::uint8_t> b, std::size_t offset, std::uint16_t v) noexcept {
  b[offset] = static_cast<std::uint8_t>(v >> 8);
  b[offset + 1] = static_cast<std::uint8_t>(v & 0xFFu);
}

}  // namespace pceslam::drivers
