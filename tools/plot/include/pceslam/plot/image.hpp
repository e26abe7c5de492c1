#pragma once
/// A small RGB raster for top-down plots of trajectories and maps, written as PNG (libpng).
#include <cstdint>
#include <filesystem>
#include <vector>

namespace pceslam::plot {

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
};

inline constexpr Rgb kWhite{255, 255, 255};
inline constexpr Rgb kBlack{0, 0, 0};
inline constexpr Rgb kRed{220, 40, 40};
inline constexpr Rgb kBlue{40, 90, 220};
inline constexpr Rgb kGreen{30, 160, 60};

/// Perceptually ordered colour for t in [0, 1] (clamped): dark blue, teal, green, yellow.
[[nodiscard]] Rgb colormap(double t) noexcept;

/// Maps world metres (x east, y north) to pixels (row 0 at the top), one scale for both axes.
class View {
 public:
  /// Fits [min_x, max_x] x [min_y, max_y] with `margin_px` around it into at most
  /// `max_px` pixels along the longer side.
  View(double min_x, double min_y, double max_x, double max_y, int max_px, int margin_px = 20);
  [[nodiscard]] int width() const noexcept { return width_; }
  [[nodiscard]] int height() const noexcept { return height_; }
  [[nodiscard]] double px(double x) const noexcept { return margin_ + (x - min_x_) * scale_; }
  [[nodiscard]] double py(double y) const noexcept { return height_ - margin_ - (y - min_y_) * scale_; }
  [[nodiscard]] double metres_per_pixel() const noexcept { return 1.0 / scale_; }
  /// World coordinates of a pixel's centre.
  [[nodiscard]] double wx(int col) const noexcept { return min_x_ + (col + 0.5 - margin_) / scale_; }
  [[nodiscard]] double wy(int row) const noexcept { return min_y_ + (height_ - margin_ - row - 0.5) / scale_; }

 private:
  double min_x_, min_y_, scale_;
  int margin_, width_, height_;
};

class Image {
 public:
  Image(int width, int height, Rgb background = kWhite);
  [[nodiscard]] int width() const noexcept { return width_; }
  [[nodiscard]] int height() const noexcept { return height_; }
  /// Ignores pixels outside the image.
  void set(int x, int y, Rgb c) noexcept;
  /// Mixes `c` into the pixel with weight `alpha` in [0, 1].
  void blend(int x, int y, Rgb c, double alpha) noexcept;
  [[nodiscard]] Rgb at(int x, int y) const noexcept;
  /// An anti-aliased line of `width` pixels between two points in pixel coordinates.
  void line(double x0, double y0, double x1, double y1, Rgb c, double width = 1.0) noexcept;
  void disc(double cx, double cy, double radius, Rgb c) noexcept;
  void fill_rect(int x0, int y0, int x1, int y1, Rgb c) noexcept;
  /// Writes an 8-bit RGB PNG; throws std::runtime_error naming the path on failure.
  void save_png(const std::filesystem::path& path) const;

 private:
  int width_, height_;
  std::vector<std::uint8_t> rgb_;
};

}  // namespace pceslam::plot
