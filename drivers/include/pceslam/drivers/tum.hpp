#pragma once
/// Time stamps and trajectory lines as the project's programs write them (pceslamd's
/// map.trajectory_tum, pceslam-run's and pceslam-eval's TUM files, the simulator's ground truth,
/// pceslam-echo's lines).
#include <array>
#include <cstdint>
#include <string>

namespace pceslam::drivers {

/// A stamp in ns as seconds with nine decimals, exactly (an integer split: a double holds about
/// 16 digits, a stamp in ns has 19).
[[nodiscard]] std::string format_seconds(std::int64_t stamp_ns);

/// One line of a TUM trajectory, "timestamp tx ty tz qx qy qz qw\n": the stamp exact, the
/// position to the micrometre, the quaternion (x y z w) to 1e-9.
[[nodiscard]] std::string tum_line(std::int64_t stamp_ns, const std::array<double, 3>& position, const std::array<double, 4>& orientation);

}  // namespace pceslam::drivers
