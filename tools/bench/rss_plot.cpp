// pceslam-bench rss --png: RSS and map disk size against simulated minutes.
//
// pceslam::plot draws lines and rectangles but no text, so the tick labels and the few words
// (min, MB, RSS, disk) come from a 5x7 pixel font of just those characters, here.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>

#include "pceslam/plot/image.hpp"
#include "rss.hpp"

namespace pceslam::bench {

namespace {

namespace pl = pceslam::plot;

constexpr pl::Rgb kGrey{150, 150, 150};
constexpr pl::Rgb kGrid{230, 230, 230};
constexpr int kScale = 2;  // screen pixels per font pixel

/// Rows top to bottom; bit 4 is the leftmost column.
struct Glyph {
  char c;
  std::array<std::uint8_t, 7> rows;
};
constexpr std::array<Glyph, 21> kFont{{
    {'0', {0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E}}, {'1', {0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E}},
    {'2', {0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F}}, {'3', {0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E}},
    {'4', {0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02}}, {'5', {0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E}},
    {'6', {0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E}}, {'7', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08}},
    {'8', {0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E}}, {'9', {0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C}},
    {'M', {0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11}}, {'B', {0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E}},
    {'R', {0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11}}, {'S', {0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E}},
    {'m', {0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11}}, {'i', {0x04, 0x00, 0x0C, 0x04, 0x04, 0x04, 0x0E}},
    {'n', {0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11}}, {'d', {0x01, 0x01, 0x0D, 0x13, 0x11, 0x11, 0x0F}},
    {'s', {0x00, 0x00, 0x0E, 0x10, 0x0E, 0x01, 0x1E}}, {'k', {0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12}},
    {'.', {0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C}},
}};

constexpr int kAdvance = 6 * kScale;  // glyph width and one column of space

int text_width(const std::string& s) { return static_cast<int>(s.size()) * kAdvance - kScale; }

/// Text with its top-left corner at (x, y); characters outside the font are left blank.
void text(pl::Image& img, int x, int y, const std::string& s, pl::Rgb c) {
  for (const char ch : s) {
    const auto g = std::find_if(kFont.begin(), kFont.end(), [ch](const Glyph& f) { return f.c == ch; });
    for (int r = 0; g != kFont.end() && r < 7; ++r) {
      for (int col = 0; col < 5; ++col) {
        if ((g->rows[static_cast<std::size_t>(r)] >> (4 - col) & 1U) != 0) {
          img.fill_rect(x + col * kScale, y + r * kScale, x + (col + 1) * kScale - 1, y + (r + 1) * kScale - 1, c);
        }
      }
    }
    x += kAdvance;
  }
}

/// A round step (1, 2 or 5 times a power of ten) giving at most `most` intervals over `span`.
double nice_step(double span, int most) {
  const double raw = std::max(span, 1e-9) / most;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (const double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * p >= raw) return m * p;
  }
  return 10 * p;
}

std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%g", v);
  return buf;
}

struct Frame {
  int left = 80, right = 30, top = 40, bottom = 60, width = 960, height = 560;
  double x_max = 60, y_max = 500;
  [[nodiscard]] double px(double minute) const { return left + minute / x_max * (width - left - right); }
  [[nodiscard]] double py(double mb) const { return height - bottom - mb / y_max * (height - top - bottom); }
};

void axes(pl::Image& img, const Frame& f, double x_step, double y_step) {
  const int x0 = f.left, x1 = f.width - f.right, y0 = f.height - f.bottom, y1 = f.top;
  for (double m = 0; m <= f.x_max + 1e-9; m += x_step) {
    const int x = static_cast<int>(std::lround(f.px(m)));
    img.line(x, y0, x, y1, kGrid);
    img.line(x, y0, x, y0 + 6, pl::kBlack);
    text(img, x - text_width(number(m)) / 2, y0 + 10, number(m), pl::kBlack);
  }
  for (double mb = 0; mb <= f.y_max + 1e-9; mb += y_step) {
    const int y = static_cast<int>(std::lround(f.py(mb)));
    img.line(x0, y, x1, y, kGrid);
    img.line(x0 - 6, y, x0, y, pl::kBlack);
    text(img, x0 - 10 - text_width(number(mb)), y - 7, number(mb), pl::kBlack);
  }
  img.line(x0, y0, x1, y0, pl::kBlack);
  img.line(x0, y0, x0, y1, pl::kBlack);
  text(img, (x0 + x1) / 2 - text_width("min") / 2, y0 + 34, "min", pl::kBlack);
  text(img, 8, y1 - 28, "MB", pl::kBlack);
}

void series(pl::Image& img, const Frame& f, const std::vector<RssSample>& v, double RssSample::*field, pl::Rgb c) {
  for (std::size_t i = 1; i < v.size(); ++i) {
    img.line(f.px(v[i - 1].minute), f.py(v[i - 1].*field), f.px(v[i].minute), f.py(v[i].*field), c, 2.0);
  }
  for (const auto& s : v) img.disc(f.px(s.minute), f.py(s.*field), 2.5, c);
}

}  // namespace

void plot_rss(const std::filesystem::path& png, const std::vector<RssSample>& samples, double minutes) {
  Frame f;
  double top = 500;  // the target
  for (const auto& s : samples) top = std::max({top, s.rss_mb, s.disk_mb});
  const double y_step = nice_step(top * 1.05, 10);
  f.y_max = std::ceil(top * 1.05 / y_step) * y_step;
  f.x_max = std::max(minutes, samples.empty() ? 1.0 : std::ceil(samples.back().minute));
  pl::Image img(f.width, f.height);
  axes(img, f, nice_step(f.x_max, 12), y_step);
  // The target (500 MB) solid grey; minute 10, where RSS should have levelled off, dotted.
  img.line(f.px(0), f.py(500), f.px(f.x_max), f.py(500), kGrey, 1.5);
  for (double y = f.py(0); y > f.py(f.y_max); y -= 8) img.line(f.px(10), y, f.px(10), y - 4, kGrey);
  series(img, f, samples, &RssSample::disk_mb, pl::kRed);
  series(img, f, samples, &RssSample::rss_mb, pl::kBlue);
  // Legend, top left inside the frame.
  const int lx = f.left + 16, ly = f.top + 12;
  img.fill_rect(lx, ly + 5, lx + 20, ly + 8, pl::kBlue);
  text(img, lx + 28, ly, "RSS", pl::kBlue);
  img.fill_rect(lx + 90, ly + 5, lx + 110, ly + 8, pl::kRed);
  text(img, lx + 118, ly, "disk", pl::kRed);
  img.save_png(png);
}

}  // namespace pceslam::bench
