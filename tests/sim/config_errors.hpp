#pragma once
// The simulator's configuration errors as text, for the tests that check them.
#include <filesystem>
#include <string>

#include "pceslam/sim/config.hpp"

namespace pceslam::test {

/// What setting `key` to `value` says ("" when it is taken), as --set would.
inline std::string set_error(sim::SimConfig& c, const std::string& key, const std::string& value) {
  try {
    sim::parameter_table().set(c, key, value, "--set " + key + "=" + value);
    return "";
  } catch (const settings::ConfigError& e) {
    return e.what();
  }
}

/// What reading the YAML file says ("" when it is read).
inline std::string load_error(const std::filesystem::path& file) {
  try {
    (void)sim::load_yaml(file);
    return "";
  } catch (const settings::ConfigError& e) {
    return e.what();
  }
}

}  // namespace pceslam::test
