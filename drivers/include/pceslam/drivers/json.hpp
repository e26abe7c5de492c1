#pragma once
/// JSON text for the files and schemas the tools write (GeoJSON, the configuration's schema).
#include <cstdio>
#include <string>

namespace pceslam::drivers {

/// A quoted JSON string: quotes, backslashes and control characters escaped.
[[nodiscard]] inline std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char esc[8];
      std::snprintf(esc, sizeof esc, "\\u%04x", static_cast<unsigned>(static_cast<unsigned char>(c)));
      out += esc;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

}  // namespace pceslam::drivers
