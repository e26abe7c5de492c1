#pragma once
/// GeoJSON (RFC 7946) for a GIS: features of WGS-84 coordinates (longitude, latitude, height),
/// written by pceslam-run --geo and pceslam-map export --geojson.
#include <array>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "pceslam/drivers/json.hpp"

namespace pceslam::eval {

struct GeoJsonFeature {
  enum class Kind { line, points, polygons };
  Kind kind = Kind::line;
  /// Coordinates: the line's, the points', or each polygon's closed ring (first point = last).
  std::vector<std::vector<std::array<double, 3>>> parts;
  /// Properties as name and a JSON value already formatted ("\"map\"", "3", "1.5").
  std::vector<std::pair<std::string, std::string>> properties;
};

using drivers::json_string;

/// Writes a FeatureCollection (through a temporary file, renamed into place). Throws
/// std::runtime_error naming the file.
void write_geojson(const std::filesystem::path& path, const std::vector<GeoJsonFeature>& features);

}  // namespace pceslam::eval
