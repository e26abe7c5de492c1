#pragma once
/// Reads the comparison's inputs into what KISS-ICP's RegisterFrame takes: points in the sensor
/// frame and, where the file has them, each point's time. Our own code, no part of KISS-ICP.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace pceslam::bench::kiss {

/// One sweep as KissICP::RegisterFrame takes it.
struct Frame {
  std::vector<Eigen::Vector3d> points_m;  ///< x forward, y left, z up, sensor frame, metres
  std::vector<double> times_s;            ///< per point, seconds from the sweep's start; empty: none (no deskew)
};

/// The files ending in `ext` (".bin", ".pcd") in `dir`, or in `dir`/velodyne when `dir` is a
/// KITTI sequence folder, in name order. Throws std::runtime_error when there are none.
[[nodiscard]] std::vector<std::filesystem::path> list_sweep_files(const std::filesystem::path& dir,
                                                                  const std::string& ext);

/// A KITTI odometry scan: float32 x y z reflectance per point. With `raise_deg` != 0 each point
/// is raised by that angle about the horizontal axis perpendicular to its azimuth, its range
/// kept: the HDL-64E vertical-angle correction KISS-ICP's KITTI loader applies (0.205 degrees).
/// KITTI scans have no per-point time, so `times_s` stays empty.
[[nodiscard]] Frame read_kitti_bin(const std::filesystem::path& path, double raise_deg);

/// A PCD file (DATA ascii or binary) with fields x y z of any numeric type, and `time` (seconds
/// from the sweep's start, as pceslam-decode --write-pcd writes it) when present. Points with a
/// non-finite coordinate are skipped. Throws std::runtime_error naming the file and the reason.
[[nodiscard]] Frame read_pcd(const std::filesystem::path& path);

/// The sweep index in a file name's last run of digits (sweep_000012.pcd -> 12), if any.
[[nodiscard]] std::optional<std::uint64_t> index_in_name(const std::filesystem::path& path);

}  // namespace pceslam::bench::kiss
