#include "render.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "pceslam/plot/image.hpp"

namespace pceslam::mapcli {

RenderStats render_png(const std::filesystem::path& png, const std::vector<Eigen::Vector3f>& points,
                       const std::vector<std::uint8_t>& intensity, const std::vector<Eigen::Vector3d>& trajectory,
                       const RenderOptions& options) {
  if (points.empty() && trajectory.empty()) throw std::runtime_error("nothing to draw: the map is empty");
  double lo_x = std::numeric_limits<double>::infinity(), lo_y = lo_x, hi_x = -lo_x, hi_y = -lo_x;
  auto grow = [&](double x, double y) {
    lo_x = std::min(lo_x, x);
    lo_y = std::min(lo_y, y);
    hi_x = std::max(hi_x, x);
    hi_y = std::max(hi_y, y);
  };
  for (const auto& p : points) grow(p.x(), p.y());
  for (const auto& p : trajectory) grow(p.x(), p.y());
  int max_px = options.max_px;
  if (options.metres_per_pixel > 0) {
    max_px = std::min(options.max_px, static_cast<int>(std::ceil(std::max(hi_x - lo_x, hi_y - lo_y) / options.metres_per_pixel)) + 40);
  }
  const plot::View view(lo_x, lo_y, hi_x, hi_y, max_px);
  const bool by_height = options.colour != "intensity";
  // Per pixel: the highest point (height) or the sum of intensities and a count.
  const auto w = static_cast<std::size_t>(view.width()), h = static_cast<std::size_t>(view.height());
  std::vector<float> value(w * h, -std::numeric_limits<float>::infinity());
  std::vector<std::uint32_t> count(w * h, 0);
  for (std::size_t i = 0; i < points.size(); ++i) {
    const auto col = static_cast<long>(std::floor(view.px(points[i].x())));
    const auto row = static_cast<long>(std::floor(view.py(points[i].y())));
    if (col < 0 || row < 0 || col >= view.width() || row >= view.height()) continue;
    const std::size_t k = static_cast<std::size_t>(row) * w + static_cast<std::size_t>(col);
    if (by_height) {
      value[k] = std::max(value[k], points[i].z());
    } else {
      value[k] = (count[k] == 0 ? 0.0F : value[k]) + static_cast<float>(i < intensity.size() ? intensity[i] : 0);
    }
    ++count[k];
  }
  // Colours between the 2nd and 98th percentiles, so a few outliers do not flatten the rest.
  std::vector<float> seen;
  for (std::size_t k = 0; k < value.size(); ++k) {
    if (count[k] == 0) continue;
    if (!by_height) value[k] /= static_cast<float>(count[k]);
    seen.push_back(value[k]);
  }
  RenderStats st{view.width(), view.height(), view.metres_per_pixel(), seen.size()};
  float lo = 0, hi = 1;
  if (!seen.empty()) {
    std::sort(seen.begin(), seen.end());
    lo = seen[seen.size() * 2 / 100];
    hi = seen[std::min(seen.size() - 1, seen.size() * 98 / 100)];
    if (hi <= lo) hi = lo + 1;
  }
  plot::Image img(view.width(), view.height(), plot::kWhite);
  for (std::size_t k = 0; k < value.size(); ++k) {
    if (count[k] == 0) continue;
    const double t = static_cast<double>(value[k] - lo) / static_cast<double>(hi - lo);
    img.set(static_cast<int>(k % w), static_cast<int>(k / w), plot::colormap(t));
  }
  for (std::size_t i = 1; i < trajectory.size(); ++i) {
    img.line(view.px(trajectory[i - 1].x()), view.py(trajectory[i - 1].y()), view.px(trajectory[i].x()), view.py(trajectory[i].y()),
             plot::kRed, 2.0);
  }
  if (!trajectory.empty()) {
    img.disc(view.px(trajectory.front().x()), view.py(trajectory.front().y()), 5, plot::kGreen);
    img.disc(view.px(trajectory.back().x()), view.py(trajectory.back().y()), 5, plot::kRed);
  }
  img.save_png(png);
  return st;
}

}  // namespace pceslam::mapcli
