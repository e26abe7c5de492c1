#include "pceslam/eval/geojson.hpp"

#include <cstdio>
#include <stdexcept>

namespace pceslam::eval {

void write_geojson(const std::filesystem::path& path, const std::vector<GeoJsonFeature>& features) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (!f) throw std::runtime_error(path.string() + ": cannot be created");
  auto ring = [&](const std::vector<std::array<double, 3>>& pts) {
    std::fputc('[', f);
    for (std::size_t i = 0; i < pts.size(); ++i) std::fprintf(f, "%s[%.9f,%.9f,%.3f]", i ? "," : "", pts[i][0], pts[i][1], pts[i][2]);
    std::fputc(']', f);
  };
  std::fprintf(f, "{\"type\":\"FeatureCollection\",\"features\":[");
  for (std::size_t k = 0; k < features.size(); ++k) {
    const GeoJsonFeature& ft = features[k];
    std::fprintf(f, "%s\n{\"type\":\"Feature\",\"properties\":{", k ? "," : "");
    for (std::size_t i = 0; i < ft.properties.size(); ++i) {
      std::fprintf(f, "%s%s:%s", i ? "," : "", json_string(ft.properties[i].first).c_str(), ft.properties[i].second.c_str());
    }
    std::fprintf(f, "},\"geometry\":{\"type\":");
    switch (ft.kind) {
      case GeoJsonFeature::Kind::line:
        std::fprintf(f, "\"LineString\",\"coordinates\":");
        ring(ft.parts.empty() ? std::vector<std::array<double, 3>>{} : ft.parts.front());
        break;
      case GeoJsonFeature::Kind::points:
        std::fprintf(f, "\"MultiPoint\",\"coordinates\":");
        ring(ft.parts.empty() ? std::vector<std::array<double, 3>>{} : ft.parts.front());
        break;
      case GeoJsonFeature::Kind::polygons:
        std::fprintf(f, "\"MultiPolygon\",\"coordinates\":[");
        for (std::size_t i = 0; i < ft.parts.size(); ++i) {
          std::fprintf(f, "%s[", i ? "," : "");
          ring(ft.parts[i]);
          std::fputc(']', f);
        }
        std::fputc(']', f);
        break;
    }
    std::fprintf(f, "}}");
  }
  std::fprintf(f, "\n]}\n");
  const bool ok = std::ferror(f) == 0;
  if (std::fclose(f) != 0 || !ok) {
    std::filesystem::remove(tmp);
    throw std::runtime_error(path.string() + ": write failed");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw std::runtime_error(path.string() + ": " + ec.message());
}

}  // namespace pceslam::eval
