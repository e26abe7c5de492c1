#pragma once
/// The pose graph behind the odometry, solved by Ceres (the math alone; backend.hpp decides what
/// goes in): keyframe poses T_map_sensor joined by odometry edges, GPS position factors whose
/// error is a white part plus a first-order Gauss-Markov bias shared by consecutive fixes, and the
/// map frame's placement T_enu_map in a local east-north-up frame.
#include <array>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "pceslam/pipeline/geometry.hpp"

namespace ceres {
class Problem;
}

namespace pceslam::pipeline {

class PoseGraph {
 public:
  /// The odometry's motion from the previous keyframe to this one (T_prev_this) and its
  /// information (rotation vector, then translation, in the previous keyframe's frame).
  struct Edge {
    Pose measured = Pose::Identity();
    Matrix6d information = Matrix6d::Identity();
  };
  /// A fix: the antenna at `lever` in the keyframe's frame was at `enu` (m, the ENU frame of
  /// the placement) plus the bias plus white noise of `white_sigma` (east, north, up; up 0 for a
  /// fix without height). The bias follows the previous fix's: b = phi b_prev + w, with the
  /// stationary sigma `bias_sigma` per axis and phi = exp(-dt / tau).
  struct Fix {
    std::size_t keyframe = 0;
    Eigen::Vector3d lever = Eigen::Vector3d::Zero();
    Eigen::Vector3d enu = Eigen::Vector3d::Zero();
    Eigen::Vector3d white_sigma = Eigen::Vector3d::Ones();
    Eigen::Vector3d bias_sigma = Eigen::Vector3d::Zero();
    double phi = 0.0;      ///< correlation with the previous fix's bias (0: none)
    bool has_height = true;
  };
  /// A loop closure: keyframe `to` seen from keyframe `from` (T_from_to, by ICP against the map
  /// around `from`) and its information (as an Edge's). It weighs through a Cauchy loss: a
  /// closure that disagrees with the rest of the graph by many sigma pulls it little (the
  /// robust back end that one wrong closure cannot wreck).
  struct Loop {
    std::size_t from = 0, to = 0;
    Pose measured = Pose::Identity();
    Matrix6d information = Matrix6d::Identity();
  };
  /// A closure against a keyframe stored with the map (loop_closure.hpp, KeptKeyframe): keyframe
  /// `keyframe` seen from the stored one, which stays at `T_map_stored`. It ties the graph to the
  /// stored map as a Loop with a fixed end, behind the same Cauchy loss.
  struct Tie {
    std::size_t keyframe = 0;
    Pose T_map_stored = Pose::Identity();
    Pose measured = Pose::Identity();  ///< T_stored_keyframe
    Matrix6d information = Matrix6d::Identity();
  };
  struct Report {
    std::size_t iterations = 0;
    double initial_cost = 0.0, final_cost = 0.0;
    double ms = 0.0;
    bool usable = false;   ///< Ceres' own verdict
  };

  /// The first keyframe is the gauge: it is held where it is put (in a continued map, where the
  /// odometry started in the stored map: registered against it, as good as a tie).
  std::size_t add_keyframe(const Pose& initial);
  std::size_t add_keyframe(const Pose& initial, const Edge& from_previous);
  std::size_t add_fix(const Fix& fix);
  std::size_t add_loop(const Loop& loop);
  std::size_t add_tie(const Tie& tie);
  /// Loosens the edges into keyframes first + 1 .. last: each one's translation variance grows by
  /// sigma_m^2 / n and its rotation's by (sigma_m / 20 m)^2 / n (n edges), so that together they
  /// can take a break of about sigma_m that the odometry did not report.
  void relax(std::size_t first, std::size_t last, double sigma_m);
  /// The map frame in the ENU frame (initial value, refined by solve()), where up is expected in
  /// the map frame, and how far it may be from that (one sigma, rad).
  void set_placement(const Pose& T_enu_map, const Eigen::Vector3d& up_in_map, double tilt_sigma_rad);
  /// The odometry's systematic tilt per metre travelled, estimated with the poses (0: none, the
  /// default). A common elevation error of the lasers makes the ground a shallow cone around the
  /// sensor, and each sweep's registration then tilts about the horizontal axis across its
  /// travel, in proportion to it (KITTI's 0.2 degrees, IMLS-SLAM; the simulator's `real`
  /// profile: 0.4 degrees per 100 m), and a mount tilted on the vehicle turns part of it about
  /// the travel. Each edge's measured motion is followed by the rotation across (z x t) + along
  /// t, t its translation; the two rates (rad/m) have a zero-mean prior of `sigma_rad_per_m`.
  /// Fixes over a long drive see the height this tilt builds up.
  ///
  /// With `gate_chi2` > 0 the rate is kept only where the graph can tell it from zero: every
  /// tenth window solve and every solve of the whole graph test it, rate' C^-1 rate of its free
  /// estimate against its marginal covariance C (Ceres' Covariance; a score test from the
  /// gradient while it is held at 0). Under the gate it is held at 0, above it free, and a
  /// change solves the window again. Over a small extent the fixes' slow error alone decides a
  /// free rate; the gate leaves such a rate out.
  void set_tilt_rate_prior(double sigma_rad_per_m, double gate_chi2 = 0.0) {
    tilt_rate_sigma_ = sigma_rad_per_m;
    tilt_rate_gate_ = gate_chi2;
  }
  /// The rates: across, along the travel (rad/m).
  [[nodiscard]] Eigen::Vector2d tilt_rate() const { return {tilt_rate_[0], tilt_rate_[1]}; }
  /// The last test of the rate: rate' C^-1 rate of its free estimate (-1: not tested, or its
  /// covariance could not be computed), and whether the rate is kept.
  [[nodiscard]] double tilt_rate_chi2() const noexcept { return tilt_rate_chi2_; }
  [[nodiscard]] bool tilt_rate_kept() const noexcept { return tilt_rate_kept_; }

  /// Solves for keyframes from `first_keyframe` on and the fixes from `first_fix` on (with the
  /// placement); the others are held, and so are the loops and fixes that hang from keyframes
  /// held (before first_keyframe - 1, the window's held anchor). `threads` for Ceres' linear solver.
  Report solve(std::size_t first_keyframe, std::size_t first_fix, std::size_t max_iterations, int threads = 1);

  [[nodiscard]] std::size_t keyframes() const noexcept { return poses_.size(); }
  [[nodiscard]] std::size_t fixes() const noexcept { return fixes_.size(); }
  [[nodiscard]] Pose keyframe(std::size_t i) const;
  [[nodiscard]] const Fix& fix(std::size_t i) const { return fixes_[i]; }
  [[nodiscard]] std::size_t loops() const noexcept { return loops_.size(); }
  [[nodiscard]] const Loop& loop(std::size_t i) const { return loops_[i]; }
  [[nodiscard]] std::size_t ties() const noexcept { return ties_.size(); }
  [[nodiscard]] const Tie& tie(std::size_t i) const { return ties_[i]; }
  [[nodiscard]] Eigen::Vector3d bias(std::size_t i) const { return Eigen::Vector3d(biases_[i].data()); }
  [[nodiscard]] Pose placement() const;
  /// Where the graph puts fix i's antenna (ENU, without the bias).
  [[nodiscard]] Eigen::Vector3d antenna(std::size_t i) const;

 private:
  struct State {
    double q[4];  ///< x y z w (Eigen's order)
    double t[3];
  };
  static State to_state(const Pose& p);
  static Pose to_pose(const State& s);

  std::vector<State> poses_;
  std::vector<Edge> edges_;  ///< edges_[i]: from keyframe i - 1 to i (edges_[0] unused)
  std::vector<Fix> fixes_;
  std::vector<Loop> loops_;
  std::vector<Tie> ties_;
  std::vector<State> tie_ends_;  ///< ties_[i]'s stored end, as a block held in every solve
  std::vector<std::array<double, 3>> biases_;
  State placement_ = to_state(Pose::Identity());
  Eigen::Vector3d up_in_map_ = Eigen::Vector3d::UnitZ();
  double tilt_sigma_rad_ = 0.05;
  double tilt_rate_[2] = {0.0, 0.0};  ///< across, along the travel (rad/m)
  double tilt_rate_sigma_ = 0.0;
  double tilt_rate_gate_ = 0.0;
  double tilt_rate_chi2_ = -1.0;
  bool tilt_rate_kept_ = false;

  std::size_t solves_since_test_ = 0;

  /// The rate's test in `problem` (solved): its free estimate (out) and that estimate's
  /// rate' C^-1 rate, or -1 when its covariance is not available.
  double tilt_rate_test(ceres::Problem& problem, Eigen::Vector2d& estimate);
};

}  // namespace pceslam::pipeline
