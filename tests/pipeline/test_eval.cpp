// Trajectory files and metrics with known answers.
#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>

#include "pceslam/eval/trajectory.hpp"
#include "support/support.hpp"

namespace ev = pceslam::eval;
using Eigen::Isometry3d;
using Eigen::Vector3d;

namespace {

ev::Trajectory circle(std::size_t n, double radius) {
  ev::Trajectory t;
  for (std::size_t i = 0; i < n; ++i) {
    const double a = 2 * M_PI * static_cast<double>(i) / static_cast<double>(n);
    ev::Stamped s;
    s.t = 100.0 + 0.1 * static_cast<double>(i);
    s.pose.linear() = Eigen::AngleAxisd(a + M_PI / 2, Vector3d::UnitZ()).toRotationMatrix();
    s.pose.translation() = Vector3d(radius * std::cos(a), radius * std::sin(a), 0.01 * static_cast<double>(i % 7));
    t.push_back(s);
  }
  return t;
}

}  // namespace

TEST_CASE("ATE after alignment is zero for a moved copy and the offset for a shifted half", "[eval]") {
  const auto ref = circle(200, 50.0);
  auto est = ref;
  Isometry3d g = Isometry3d::Identity();
  g.linear() = Eigen::AngleAxisd(0.7, Vector3d(0.1, 0.2, 1).normalized()).toRotationMatrix();
  g.translation() = Vector3d(10, -4, 2);
  for (auto& s : est) s.pose = g * s.pose;
  auto m = ev::associate(est, ref, false);
  REQUIRE(m.est.size() == ref.size());
  auto r = ev::evaluate(m);
  CHECK(r.ate_rmse_m < 1e-9);
  CHECK(r.rpe_trans_pct < 1e-7);
  CHECK(r.length_m == Approx(2 * M_PI * 50).epsilon(0.01));
  CHECK(r.kitti_segments > 0);
  CHECK(r.kitti_trans_pct < 1e-7);
  // Every estimated position 0.3 m too high: no rotation fits that better than a shift.
  est = ref;
  for (auto& s : est) s.pose.translation().z() += 0.3;
  r = ev::evaluate(ev::associate(est, ref, false));
  CHECK(r.ate_rmse_m < 1e-9);  // a pure shift aligns away
  // The circle 1 m wider: no rigid motion removes a scale, and by symmetry the best is none, so
  // every position is 1 m off.
  est = ref;
  for (auto& s : est) s.pose.translation().head<2>() *= 51.0 / 50.0;
  r = ev::evaluate(ev::associate(est, ref, false));
  CHECK(r.ate_rmse_m == Approx(1.0).epsilon(1e-6));
  CHECK(r.ate_max_m == Approx(1.0).epsilon(1e-6));
}

TEST_CASE("TUM and KITTI files read back what was written, and bad lines are named", "[eval]") {
  const auto dir = pceslam::test::scratch_dir("eval-files");
  const auto t = circle(20, 5.0);
  ev::write_tum(dir / "a.tum", t);
  ev::write_kitti(dir / "a.txt", t);
  const auto a = ev::read_trajectory(dir / "a.tum");
  const auto b = ev::read_trajectory(dir / "a.txt");
  REQUIRE(a.size() == 20);
  REQUIRE(b.size() == 20);
  for (std::size_t i = 0; i < 20; ++i) {
    CHECK(a[i].t == Approx(t[i].t));
    CHECK((a[i].pose.translation() - t[i].pose.translation()).norm() < 1e-5);
    CHECK((b[i].pose.matrix() - t[i].pose.matrix()).norm() < 1e-6);
    CHECK(b[i].t == static_cast<double>(i));
  }
  std::ofstream(dir / "bad.tum") << "1 2 3 4 0 0 0 1\n1 2 three 4 0 0 0 1\n";
  CHECK_THROWS_WITH(ev::read_trajectory(dir / "bad.tum"), Catch::Contains("bad.tum:2"));
  std::ofstream(dir / "short.tum") << "1 2 3\n";
  CHECK_THROWS_WITH(ev::read_trajectory(dir / "short.tum"), Catch::Contains("expected 8 (TUM) or 12 (KITTI)"));
}

TEST_CASE("KITTI camera poses convert to the velodyne frame with Tr", "[eval][kitti]") {
  const auto calib = pceslam::test::shared_data("kitti-odometry-groundtruth/velo_to_cam_Tr.txt");
  const Isometry3d tr = ev::read_kitti_calib(calib, "04");
  // The velodyne's x (forward) is the camera's z: Tr maps velodyne x to about camera +z.
  CHECK((tr.linear() * Vector3d::UnitX()).z() > 0.99);
  CHECK_THROWS(ev::read_kitti_calib(calib, "99"));
  // A camera pose moving 1 m along its z (forward) is a velodyne pose moving 1 m along x.
  ev::Trajectory cam(2);
  cam[1].pose.translation() = Vector3d(0, 0, 1);
  const auto velo = ev::camera_to_velodyne(cam, tr);
  CHECK((velo[1].pose.translation() - velo[0].pose.translation()).x() == Approx(1.0).margin(0.02));
}
