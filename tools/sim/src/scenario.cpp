#include "pceslam/sim/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <stdexcept>

#include "pceslam/sim/random.hpp"

namespace pceslam::sim {
namespace {

using V2 = Eigen::Vector2d;
using V3 = Eigen::Vector3d;

constexpr double kRoadHalf = 8.0;   // kerb to street centre line
constexpr double kLane = 2.5;       // lane centre to the right of the centre line
constexpr double kPavement = 3.5;
constexpr double kKerb = 0.15;

/// Everything a scenario builder fills in.
struct Builder {
  const SimConfig& cfg;
  Terrain terrain;
  MeshBuilder mesh;
  std::vector<Mover> movers;
  std::vector<V2> junctions;
  std::vector<std::function<bool(const V2&)>> roads;  // asphalt where any says so

  double ground(const V2& p) const { return terrain.height(p.x(), p.y()); }

  void pole(const V2& p, double height, bool sign, double facing, Rng& rng) {
    const double g = ground(p);
    mesh.add_cylinder(p, 0.12, g - 0.5, g + height, Material::metal, 8);
    if (sign) {
      const V2 off = p + 0.15 * V2(std::cos(facing), std::sin(facing));
      const double z = g + rng.uniform(2.0, 2.6);
      mesh.add_box(off, facing + std::numbers::pi / 2, 0.7, 0.04, z, z + 0.7, Material::sign);
    }
  }

  void tree(const V2& p, Rng& rng) {
    const double g = ground(p);
    const double trunk = rng.uniform(2.5, 4.0), crown = rng.uniform(1.6, 2.8);
    mesh.add_cylinder(p, rng.uniform(0.15, 0.3), g - 0.5, g + trunk + 0.5 * crown, Material::bark, 8);
    mesh.add_sphere(V3(p.x(), p.y(), g + trunk + 0.8 * crown), crown, Material::foliage, 1);
  }

  void parked_car(const V2& c, double yaw, Rng& rng) {
    const double g = ground(c);
    const double len = rng.uniform(3.9, 4.9), wid = rng.uniform(1.7, 1.9);
    mesh.add_box(c, yaw, len, wid, g + 0.3, g + 1.0, Material::car);
    const V2 back = c - 0.15 * len * V2(std::cos(yaw), std::sin(yaw));
    mesh.add_box(back, yaw, 0.55 * len, wid - 0.15, g + 1.0, g + rng.uniform(1.4, 1.6), Material::car);
  }

  /// A building whose footprint sits on the terrain: its base reaches below the lowest corner.
  void building(const V2& c, double yaw, double length, double width, double height) {
    double lo = 1e9, hi = -1e9;
    for (double a : {-0.5, 0.5}) {
      for (double b : {-0.5, 0.5}) {
        const V2 q = c + a * length * V2(std::cos(yaw), std::sin(yaw)) + b * width * V2(-std::sin(yaw), std::cos(yaw));
        lo = std::min(lo, ground(q));
        hi = std::max(hi, ground(q));
      }
    }
    mesh.add_box(c, yaw, length, width, lo - 1.0, hi + height, Material::facade);
  }

  /// A city block between streets: pavement with kerbs, poles, trees, buildings along the
  /// edges, cars parked along the kerbs.
  void block(const V2& lo, const V2& hi, Rng& rng) {
    const double wx = hi.x() - lo.x(), wy = hi.y() - lo.y();
    if (wx < 20 || wy < 20) return;
    // Pavement ring (four strips, kerb height).
    const double h = kPavement / 2;
    mesh.add_raised_strip(terrain, {lo.x(), lo.y() + h}, {hi.x(), lo.y() + h}, kPavement, kKerb, Material::concrete);
    mesh.add_raised_strip(terrain, {lo.x(), hi.y() - h}, {hi.x(), hi.y() - h}, kPavement, kKerb, Material::concrete);
    mesh.add_raised_strip(terrain, {lo.x() + h, lo.y() + kPavement}, {lo.x() + h, hi.y() - kPavement}, kPavement, kKerb,
                          Material::concrete);
    mesh.add_raised_strip(terrain, {hi.x() - h, lo.y() + kPavement}, {hi.x() - h, hi.y() - kPavement}, kPavement, kKerb,
                          Material::concrete);
    // Four sides: start, direction along the kerb, inward normal, length.
    struct Side {
      V2 a, u, in;
      double len;
    };
    const std::array<Side, 4> sides{{{lo, {1, 0}, {0, 1}, wx},
                                     {{hi.x(), lo.y()}, {0, 1}, {-1, 0}, wy},
                                     {hi, {-1, 0}, {0, -1}, wx},
                                     {{lo.x(), hi.y()}, {0, -1}, {1, 0}, wy}}};
    const double max_depth = std::min(18.0, 0.5 * std::min(wx, wy) - kPavement - 1.0);
    for (std::size_t si = 0; si < sides.size(); ++si) {
      const Side& s = sides[si];
      const double yaw = std::atan2(s.u.y(), s.u.x());
      // Buildings in lots along the side; the corners belong to sides 0 and 2.
      const double margin = (si % 2 == 1) ? kPavement + max_depth : kPavement;
      double x = margin;
      while (x < s.len - margin - 6) {
        const double lot = std::min(rng.uniform(10, 28), s.len - margin - x);
        if (rng.chance(0.85) && lot > 6) {
          const double setback = rng.uniform(0.0, 2.0), depth = rng.uniform(std::min(8.0, max_depth), max_depth);
          const V2 c = s.a + (x + lot / 2) * s.u + (kPavement + setback + depth / 2) * s.in;
          building(c, yaw, lot - rng.uniform(0.0, 1.5), depth, rng.uniform(6, 28));
        }
        x += lot;
      }
      // Street furniture on the pavement, close to the kerb.
      for (double p = 8; p < s.len - 8; p += rng.uniform(11, 15)) {
        const V2 q = s.a + p * s.u + 0.8 * s.in;
        if (std::fmod(p, 50.0) < 13.0) {
          pole(q, rng.uniform(5, 8), rng.chance(0.3), yaw - std::numbers::pi / 2, rng);
        } else if (rng.chance(cfg.world.trees)) {
          tree(s.a + p * s.u + 1.8 * s.in, rng);
        }
      }
      // Parked cars in the street's parking lane, along the kerb, away from the junctions.
      for (double p = 10; p < s.len - 10; p += 6.0) {
        if (rng.chance(cfg.world.parked_cars)) parked_car(s.a + p * s.u - 1.1 * s.in, yaw + (rng.chance(0.1) ? 3.14159 : 0), rng);
      }
    }
  }

  /// Blocks of a street grid of pitch `pitch`, cells [i0, i1) x [j0, j1), moved by `offset`.
  void grid_blocks(double pitch, int i0, int i1, int j0, int j1, const V2& offset, Rng& rng) {
    for (int i = i0; i < i1; ++i) {
      for (int j = j0; j < j1; ++j) {
        block(offset + V2(i * pitch + kRoadHalf, j * pitch + kRoadHalf),
              offset + V2((i + 1) * pitch - kRoadHalf, (j + 1) * pitch - kRoadHalf), rng);
      }
    }
    for (int i = i0; i <= i1; ++i) {
      for (int j = j0; j <= j1; ++j) junctions.push_back(offset + V2(i * pitch, j * pitch));
    }
    const V2 lo = offset + V2(i0 * pitch, j0 * pitch), hi = offset + V2(i1 * pitch, j1 * pitch);
    roads.emplace_back([=](const V2& p) {
      if (p.x() < lo.x() - kRoadHalf || p.x() > hi.x() + kRoadHalf || p.y() < lo.y() - kRoadHalf || p.y() > hi.y() + kRoadHalf)
        return false;
      const double fx = std::abs(std::remainder(p.x() - offset.x(), pitch));
      const double fy = std::abs(std::remainder(p.y() - offset.y(), pitch));
      return fx < kRoadHalf || fy < kRoadHalf;
    });
  }

  /// Traffic circling block (i, j) clockwise on its lane.
  void circling(double pitch, int i, int j, const V2& offset, Rng& rng) {
    const std::vector<V2> cw{offset + V2(i * pitch, j * pitch), offset + V2(i * pitch, (j + 1) * pitch),
                             offset + V2((i + 1) * pitch, (j + 1) * pitch), offset + V2((i + 1) * pitch, j * pitch)};
    Mover m;
    m.path = Path(Path::offset_right(cw, true, kLane), true, 6.0);
    m.speed = rng.uniform(5.0, 10.0);
    m.phase_m = rng.uniform(0.0, m.path.length());
    m.length = rng.uniform(4.0, 5.5);
    m.width = rng.uniform(1.7, 2.0);
    m.height = rng.uniform(1.4, 2.2);
    movers.push_back(std::move(m));
  }

  void country_trees(const V2& a, const V2& b, Rng& rng) {
    const V2 d = (b - a).normalized(), n(-d.y(), d.x());
    const double len = (b - a).norm();
    for (double s = 5; s < len - 5; s += rng.uniform(8, 25)) {
      const double side = rng.chance(0.5) ? 1 : -1;
      tree(a + s * d + side * rng.uniform(kRoadHalf + 2, kRoadHalf + 12) * n, rng);
    }
  }

  std::vector<Stop> stops_at_junctions(const Path& route) const {
    std::vector<Stop> stops;
    if (cfg.route.stop_every <= 0 || cfg.route.max_speed_mps <= 0) return stops;
    std::vector<double> on_route;
    for (const V2& j : junctions) {
      const auto [s, d] = route.project(j);
      if (d < kRoadHalf) on_route.push_back(s);
    }
    std::sort(on_route.begin(), on_route.end());
    std::size_t passed = 0;
    double last = -1e9;
    for (double s : on_route) {
      if (s - last < 20) continue;  // the same junction twice
      last = s;
      const double stop = s - 12.0;
      if (stop < 15 || stop > route.length() - 15) continue;
      if (++passed % static_cast<std::size_t>(cfg.route.stop_every) == 0) stops.push_back({stop, cfg.route.stop_duration_s});
    }
    return stops;
  }
};

Path lane_route(const std::vector<V2>& centre_line, bool closed, double radius) {
  return Path(Path::offset_right(centre_line, closed, kLane), closed, radius);
}

void add_traffic(Builder& b, double pitch, const std::vector<std::pair<int, int>>& blocks, const V2& offset, Rng& rng) {
  for (std::int64_t k = 0; k < b.cfg.world.traffic; ++k) {
    const auto& [i, j] = blocks[static_cast<std::size_t>(k) % blocks.size()];
    b.circling(pitch, i, j, offset, rng);
  }
}

}  // namespace

Scenario build_scenario(const SimConfig& cfg) {
  Builder b{cfg, Terrain(cfg.seed, cfg.world.terrain_slope_m, cfg.world.terrain_bump_m), {}, {}, {}, {}};
  Rng rng = Rng::child(cfg.seed, 0x3011d);
  Rng traffic = Rng::child(cfg.seed, 0x7aff1c);
  Scenario sc;
  const double L = cfg.route.length_m;
  const double radius = cfg.route.corner_radius_m;
  std::vector<V2> centre;
  bool closed = true;
  Material ground_default = Material::grass;

  if (cfg.scenario == "urban-loop" || cfg.scenario == "demo") {
    const bool demo = cfg.scenario == "demo";
    // urban-loop: an L-shaped loop of 10 grid pitches (left and right turns); demo: 2 x 1 blocks.
    const double pitch = demo ? L / 6.0 : L / 10.0;
    if (pitch < 45) throw std::invalid_argument("route.length_m: too short for this scenario's street grid");
    if (demo) {
      centre = {{0, 0}, {2 * pitch, 0}, {2 * pitch, pitch}, {0, pitch}};
      b.grid_blocks(pitch, -1, 3, -1, 2, V2::Zero(), rng);
      add_traffic(b, pitch, {{0, 0}, {1, 0}}, V2::Zero(), traffic);
    } else {
      centre = {{0, 0}, {3 * pitch, 0}, {3 * pitch, pitch}, {2 * pitch, pitch}, {2 * pitch, 2 * pitch}, {0, 2 * pitch}};
      b.grid_blocks(pitch, -1, 4, -1, 3, V2::Zero(), rng);
      add_traffic(b, pitch, {{0, 0}, {1, 1}, {2, 0}, {0, 1}, {1, 0}}, V2::Zero(), traffic);
    }
    sc.description = demo ? "demo: a 60 s drive around two city blocks" : "urban-loop: an L-shaped loop through a city grid";
  } else if (cfg.scenario == "repeated-streets") {
    const double pitch = 80.0;
    const double gap = (L - 8 * pitch) / 2.0;  // district B's offset
    if (gap < 4 * pitch + 40) throw std::invalid_argument("route.length_m: repeated-streets needs at least 1360 m");
    // Two identical districts (the same random stream), a country road between them.
    for (const V2& off : {V2(0, 0), V2(gap, 0)}) {
      Rng district = Rng::child(cfg.seed, 0xd157);
      b.grid_blocks(pitch, -1, 3, -1, 3, off, district);
    }
    b.roads.emplace_back([=](const V2& p) { return (std::abs(p.y()) < kRoadHalf || std::abs(p.y() - 2 * pitch) < kRoadHalf); });
    b.country_trees({3 * pitch + kRoadHalf, 0}, {gap - pitch - kRoadHalf, 0}, rng);
    b.country_trees({3 * pitch + kRoadHalf, 2 * pitch}, {gap - pitch - kRoadHalf, 2 * pitch}, rng);
    centre = {{0, 0}, {gap + 2 * pitch, 0}, {gap + 2 * pitch, 2 * pitch}, {0, 2 * pitch}};
    add_traffic(b, pitch, {{0, 0}, {1, 1}}, V2(gap, 0), traffic);
    sc.description = "repeated-streets: two identical districts joined by country roads";
  } else if (cfg.scenario == "tunnel") {
    const double tl = cfg.world.tunnel_length_m;
    const double approach = (L - tl) / 2.0;
    if (approach < 80) throw std::invalid_argument("route.length_m: must exceed world.tunnel_length_m by 160 m");
    const double xa = approach, xb = approach + tl;
    closed = false;
    centre = {{0, 0}, {L, 0}};
    // Town on both sides before and after the tunnel.
    for (const auto& [a, z] : {std::pair{-60.0, xa - 30.0}, std::pair{xb + 30.0, L + 60.0}}) {
      for (double x = a; x < z - 30; x += 80) {
        const double x1 = std::min(x + 64, z);
        b.block({x, kRoadHalf}, {x1, 60}, rng);
        b.block({x, -60}, {x1, -kRoadHalf}, rng);
      }
    }
    b.roads.emplace_back([](const V2& p) { return std::abs(p.y()) < kRoadHalf; });
    // The tube: vertical walls and an arched roof, following the terrain along the road.
    constexpr double kHalfWidth = 6.5, kWall = 4.5, kCrown = 6.5;
    const std::array<V2, 7> section{{{-kHalfWidth, -0.3}, {-kHalfWidth, kWall}, {-4.0, 5.9}, {0.0, kCrown}, {4.0, 5.9},
                                     {kHalfWidth, kWall}, {kHalfWidth, -0.3}}};
    const int steps = static_cast<int>(std::ceil(tl / 4.0));
    for (int i = 0; i < steps; ++i) {
      const double x0 = xa + tl * i / steps, x1 = xa + tl * (i + 1) / steps;
      const double g0 = b.ground({x0, 0}), g1 = b.ground({x1, 0});
      for (std::size_t k = 0; k + 1 < section.size(); ++k) {
        const V2 p = section[k], q = section[k + 1];
        b.mesh.add_quad({x0, p.x(), g0 + p.y()}, {x1, p.x(), g1 + p.y()}, {x1, q.x(), g1 + q.y()}, {x0, q.x(), g0 + q.y()},
                        Material::concrete);
      }
    }
    // Portals: a wall around each opening.
    for (const double x : {xa, xb}) {
      const double g = b.ground({x, 0});
      const double t = x == xa ? -0.5 : 0.5;
      b.mesh.add_box({x + t, -18}, 0, 1.0, 23.0, g - 1, g + 12, Material::concrete);
      b.mesh.add_box({x + t, 18}, 0, 1.0, 23.0, g - 1, g + 12, Material::concrete);
      b.mesh.add_box({x + t, 0}, 0, 1.0, 2 * kHalfWidth + 0.2, g + kCrown, g + 12, Material::concrete);
    }
    sc.covered.push_back({{xa, -kHalfWidth}, {xb, kHalfWidth}});
    // Oncoming traffic in the other lane; its return leg is far out of range.
    for (std::int64_t k = 0; k < cfg.world.traffic; ++k) {
      Mover m;
      m.path = Path({{L + 80, kLane}, {-80, kLane}, {-80, 600}, {L + 80, 600}}, true, 10.0);
      m.speed = traffic.uniform(9.0, 14.0);
      m.phase_m = traffic.uniform(0.0, m.path.length());
      b.movers.push_back(std::move(m));
    }
    sc.description = "tunnel: town, a straight featureless tunnel without GPS, town";
  } else if (cfg.scenario == "parking") {
    const double lx = (L - 136.0) / 4.0;
    if (lx < 30) throw std::invalid_argument("route.length_m: parking needs at least 260 m");
    ground_default = Material::asphalt;
    centre = {{-8, 0}, {lx, 0}, {lx, 20}, {0, 20}, {0, 40}, {lx, 40}, {lx, 60}, {-8, 60}};
    // Rows of perpendicular bays between the aisles, nose to nose across a low kerb.
    for (const double yr : {10.0, 30.0, 50.0}) {
      b.mesh.add_raised_strip(b.terrain, {6, yr}, {lx - 6, yr}, 0.6, 0.15, Material::concrete);
      for (double x = 7.3; x < lx - 7; x += 2.6) {
        for (const double side : {-1.0, 1.0}) {
          if (rng.chance(cfg.world.parked_cars)) b.parked_car({x, yr + side * 2.7}, side * std::numbers::pi / 2, rng);
        }
      }
      for (double x = 20; x < lx - 10; x += 25) b.pole({x, yr}, 8.0, false, 0, rng);
      for (const double x : {5.0, lx - 5.0}) {
        const double g = b.ground({x, yr});
        b.mesh.add_cylinder({x, yr}, 0.1, g - 0.3, g + 1.0, Material::metal, 8);
      }
    }
    // Low boundary walls, a kiosk, trees outside.
    const double x0 = -16, x1 = lx + 10, y0 = -10, y1 = 70;
    for (const auto& [a, z] : {std::pair{V2(x0, y0), V2(x1, y0)}, std::pair{V2(x1, y0), V2(x1, y1)},
                               std::pair{V2(x1, y1), V2(x0, y1)}, std::pair{V2(x0, y1), V2(x0, y0)}}) {
      const V2 d = z - a;
      const double len = d.norm();
      for (double s = 0; s < len; s += 5.0) {
        const double e = std::min(5.0, len - s);
        const V2 c = a + (s + e / 2) * d / len;
        const double g = b.ground(c);
        if (rng.chance(0.9)) b.mesh.add_box(c, std::atan2(d.y(), d.x()), e, 0.3, g - 0.5, g + 1.0, Material::concrete);
      }
      b.country_trees(a, z, rng);
    }
    b.building({lx + 20, 30}, 0.2, 6, 4, 3.0);
    b.building({-26, 55}, 0.0, 10, 8, 4.0);
    for (std::int64_t k = 0; k < cfg.world.traffic; ++k) {
      Mover m;
      m.path = Path({{-12, -5}, {-12, 65}, {lx + 6, 65}, {lx + 6, -5}}, true, 5.0);
      m.speed = traffic.uniform(2.0, 4.0);
      m.phase_m = traffic.uniform(0.0, m.path.length());
      b.movers.push_back(std::move(m));
    }
    sc.description = "parking: a car park, slow tight turns along the aisles";
  } else {
    throw std::invalid_argument("scenario: unknown '" + cfg.scenario + "'");
  }

  // Driving on the right-hand lane; in the car park along the aisles' centre.
  sc.route = cfg.scenario == "parking" ? Path(centre, closed, radius) : lane_route(centre, closed, radius);
  sc.limits = {cfg.route.max_speed_mps, cfg.route.lateral_accel_mps2, cfg.route.accel_mps2, cfg.route.decel_mps2};
  sc.stops = cfg.scenario == "parking" ? std::vector<Stop>{} : b.stops_at_junctions(sc.route);
  if (cfg.scenario == "parking" && cfg.route.stop_every > 0 && cfg.route.max_speed_mps > 0) {
    // Stops where the aisles meet (the route's corners).
    std::size_t k = 0;
    for (std::size_t i = 1; i < centre.size(); ++i) {
      const double s = sc.route.project(centre[i]).first - 6.0;
      if (++k % static_cast<std::size_t>(cfg.route.stop_every) == 0 && s > 10) sc.stops.push_back({s, cfg.route.stop_duration_s});
    }
  }

  // Terrain under everything the sensor can see from the route.
  V2 lo(1e9, 1e9), hi(-1e9, -1e9);
  for (double s = 0; s <= sc.route.length(); s += 1.0) {
    lo = lo.cwiseMin(sc.route.at(s).position);
    hi = hi.cwiseMax(sc.route.at(s).position);
  }
  const double reach = cfg.sensor.max_range_m + 5.0;
  lo -= V2(reach, reach);
  hi += V2(reach, reach);
  lo = (lo / 2.0).array().floor() * 2.0;
  hi = (hi / 2.0).array().ceil() * 2.0;
  const auto roads = b.roads;
  b.mesh.add_terrain(b.terrain, lo, hi, 1.0, [&](double x, double y) {
    for (const auto& r : roads) {
      if (r({x, y})) return Material::asphalt;
    }
    return ground_default;
  });
  sc.world = std::make_unique<World>(std::move(b.mesh), std::move(b.movers), b.terrain, lo, hi);
  return sc;
}

}  // namespace pceslam::sim
