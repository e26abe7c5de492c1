// pceslamd's tiled map: it survives SIGKILL at any moment, and it is continued after a restart.
#include <map>
#include <random>
#include <cmath>
#include <regex>
#include <set>
#include <sstream>

#include "daemon_fixture.hpp"
#include "pceslam/eval/trajectory.hpp"
#include <GeographicLib/LocalCartesian.hpp>

#include "pceslam/drivers/capture_edit.hpp"
#include "pceslam/pipeline/geo.hpp"
#include "pceslam/store/tile_store.hpp"
#include "support/small_disk.hpp"

namespace pl = pceslam::pipeline;
namespace st = pceslam::store;
using namespace pceslam::test::daemon;
using pceslam::test::Child;
using pceslam::test::NotifySocket;

namespace {

const std::string kSim = PCESLAM_BINARY_DIR "/tools/sim/pceslam-sim";

/// A simulated drive written by the project's simulator (the test's own data): `seed` draws the
/// noise and the traffic, `world_seed` the streets.
fs::path simulated_drive(const fs::path& dir, double seconds, int seed = 5, int world_seed = 0) {
  const auto r = pceslam::test::run_command(kSim + " --scenario demo --seed " + std::to_string(seed) + " --world-seed " +
                                            std::to_string(world_seed) + " --duration " + std::to_string(seconds) +
                                            " --quiet --out " + dir.string() + " 2>&1");
  INFO(r.out);
  REQUIRE(r.status == 0);
  return dir / "drive.pcap";
}

/// The map as it is on disk, read-only, with the grid it was written with.
st::TileStore open_map(const fs::path& map_dir) {
  st::MapInfo any;
  any.tile_m = 0.0;
  return st::TileStore(map_dir, any, false);
}

/// Every tile the index names reads back (checksum, points inside their tile); the count.
std::size_t check_consistent(const fs::path& map_dir) {
  const st::TileStore store = open_map(map_dir);
  for (const auto& [key, entry] : store.entries()) {
    INFO("tile " << key.x << " " << key.y);
    const auto t = store.load(key);
    CHECK(t);
    CHECK((t ? std::string() : t.error().what) == "");
  }
  return store.entries().size();
}

/// The stored tiles' versions, by key.
std::map<std::pair<std::int32_t, std::int32_t>, std::uint64_t> stored_versions(const fs::path& map_dir) {
  std::map<std::pair<std::int32_t, std::int32_t>, std::uint64_t> out;
  const st::TileStore store = open_map(map_dir);
  for (const auto& [key, entry] : store.entries()) out[{key.x, key.y}] = entry.version;
  return out;
}

/// Waits until the stored map has not changed for `quiet` (the daemon has worked off its
/// queue and saved the last tiles), at most `limit`; whether it settled.
bool wait_map_settled(const fs::path& map_dir, std::chrono::milliseconds quiet, std::chrono::milliseconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  auto last = stored_versions(map_dir);
  auto since = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(100ms);
    auto now = stored_versions(map_dir);
    if (now != last) {
      last = std::move(now);
      since = std::chrono::steady_clock::now();
    } else if (!last.empty() && std::chrono::steady_clock::now() - since >= quiet) {
      return true;
    }
  }
  return false;
}

/// Files a write in progress leaves: temporary files, and tile files the index does not name yet.
std::size_t unfinished_files(const fs::path& map_dir) {
  const st::TileStore store = open_map(map_dir);
  std::size_t n = fs::exists(map_dir / "index.txt.tmp") ? 1 : 0;
  if (!fs::exists(map_dir / "tiles")) return n;
  for (const auto& e : fs::directory_iterator(map_dir / "tiles")) {
    const std::string rel = "tiles/" + e.path().filename().string();
    const bool named = std::any_of(store.entries().begin(), store.entries().end(), [&](const auto& kv) { return kv.second.file == rel; });
    if (!named) ++n;
  }
  return n;
}

/// Whether a file is being written in the map (drivers::write_file_atomic's ".tmp", in the
/// directory or its tiles): a cheap look, for aiming a kill at a write.
bool writing(const fs::path& map_dir) {
  std::error_code ec;
  for (const fs::path& d : {map_dir, map_dir / "tiles"}) {
    for (fs::directory_iterator it(d, ec), end; !ec && it != end; it.increment(ec)) {
      if (it->path().extension() == ".tmp") return true;
    }
  }
  return false;
}

}  // namespace

TEST_CASE("pceslamd's map survives SIGKILL at random moments during its writes", "[daemon][integration][map]") {
  const auto dir = pceslam::test::scratch_dir("daemon-map-crash");
  const fs::path pcap = simulated_drive(dir / "sim", 20.0);
  const fs::path map_dir = dir / "map";
  // Replayed as fast as it runs, in a loop, into 10 m tiles written every 50 ms: a save writes
  // tens of files, each synced, so many moments are during a write.
  const auto args = daemon_args({"source.type=pcap", "source.pcap.path=" + pcap.string(), "source.pcap.rate=0", "source.pcap.loop=true",
                                 "map.directory=" + map_dir.string(), "map.save_period_s=0.05", "map.publish_tiles=false",
                                 "pipeline.mapping.tile_m=10"});
  std::mt19937 rng(20261214);
  std::uniform_int_distribution<int> after_ms(150, 900);
  const auto deadline = std::chrono::steady_clock::now() + 150s;
  std::size_t kills = 0, interrupted = 0, tiles = 0;
  // At least 50 kills, and on until 5 of them landed during a write (an idle, fast machine
  // writes quicker, so fewer random kills land in one: 4 of 50 seen once).
  while ((kills < 50 || interrupted < 5) && std::chrono::steady_clock::now() < deadline) {
    NotifySocket notify(dir / "notify.sock");
    Child d(args, {notify.env()}, dir / "pceslamd.log");
    std::vector<std::string> seen;
    const bool ready = wait_ready(notify, seen, 15s);
    INFO("restart " << kills << ":\n" << d.output());
    // Every restart loads the map the previous run left (a damaged index would stop it: exit 1).
    REQUIRE(ready);
    std::this_thread::sleep_for(std::chrono::milliseconds(after_ms(rng)));
    if (kills % 2 == 1) {
      // Every other kill is aimed: it waits (at most half a second) for a file being written. On
      // a loaded machine the daemon writes less in the time before a random kill, and as the
      // map grows each start takes longer: 3 of 225 random kills landed in a write once.
      const auto until = std::chrono::steady_clock::now() + 500ms;
      while (!writing(map_dir) && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(200us);
    }
    d.signal(SIGKILL);
    REQUIRE(d.wait(5s) == 128 + SIGKILL);
    ++kills;
    if (unfinished_files(map_dir) > 0) ++interrupted;
    const std::size_t now = check_consistent(map_dir);
    CHECK(now >= tiles);  // a map only grows: no kill takes a tile away
    tiles = now;
  }
  INFO("kills " << kills << ", during a write " << interrupted << ", tiles " << tiles);
  CHECK(kills >= 50);
  CHECK(interrupted >= 5);  // kills did land in the middle of writes
  CHECK(tiles > 4);

  // A clean run after all that: it loads the map, continues it, and stops cleanly.
  NotifySocket notify(dir / "notify.sock");
  Child d(args, {notify.env()}, dir / "pceslamd.log");
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 15s));
  std::this_thread::sleep_for(1s);
  d.signal(SIGTERM);
  CHECK(d.wait(5s) == 0);
  const std::string log = d.output();
  INFO(log);
  CHECK(std::regex_search(log, std::regex(R"(map: .* \(\d+ tiles)")));
  CHECK(log.find("continuing from") != std::string::npos);
  CHECK(unfinished_files(map_dir) == 0);
  CHECK(check_consistent(map_dir) >= tiles);
}

TEST_CASE("a subscriber that joins after pceslamd has mapped receives every tile, as stored", "[daemon][integration][map][e2e]") {
  const auto dir = pceslam::test::scratch_dir("daemon-map-late-joiner");
  const fs::path pcap = simulated_drive(dir / "sim", 15.0);
  const fs::path map_dir = dir / "map";
  const std::uint16_t data = free_udp_port(), position = free_udp_port();
  NotifySocket notify(dir / "notify.sock");
  // 10 m tiles and a 40 m RAM radius: most tiles have left RAM (and the writer's history) by the
  // end, so the late joiner gets them only because the daemon writes them again for it.
  Child d(daemon_args({"source.udp.bind=127.0.0.1", "source.udp.data_port=" + std::to_string(data),
                       "source.udp.position_port=" + std::to_string(position), "map.directory=" + map_dir.string(),
                       "map.save_period_s=0.2", "map.publish_period_s=0.2", "map.cloud_period_s=0.5", "pipeline.mapping.tile_m=10",
                       "pipeline.mapping.local_radius_m=30", "pipeline.mapping.ram_radius_m=40"}),
          {notify.env()}, dir / "pceslamd.log");
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 15s));
  const auto replay = pceslam::test::run_command(kReplay + " " + pcap.string() + " --to 127.0.0.1 --data-port " + std::to_string(data) +
                                                 " --position-port " + std::to_string(position) + " --rate 3 2>&1");
  REQUIRE(replay.status == 0);
  // The source falls silent: once the daemon has worked off its queue (a loaded machine may hold
  // it behind), within a second the last tiles are handed over, saved and published.
  REQUIRE(wait_map_settled(map_dir, 2500ms, 30s));
  const st::TileStore stored = open_map(map_dir);
  const std::size_t n = stored.entries().size();
  INFO(d.output());
  REQUIRE(n > 4);
  const fs::path got = dir / "echo-pcd";
  fs::create_directories(got);
  const auto echo = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic map_tile --count " +
                                               std::to_string(n) + " --timeout 20 --pcd " + got.string() + " 2>&1");
  INFO(echo.out);
  REQUIRE(echo.status == 0);
  std::size_t files = 0;
  for (const auto& [key, entry] : stored.entries()) {
    INFO("tile " << key.x << " " << key.y << " version " << entry.version);
    // Its line names the stored version, its points are the stored ones to within half a centimetre.
    CHECK(echo.out.find("tile=" + std::to_string(key.x) + "," + std::to_string(key.y) + " version=" + std::to_string(entry.version) + " ") !=
          std::string::npos);
    const auto mine = stored.load(key);
    REQUIRE(mine);
    const fs::path f = got / ("tile_" + std::to_string(key.x) + "_" + std::to_string(key.y) + ".pcd");
    REQUIRE(fs::exists(f));
    const pl::Tile theirs = st::read_tile_pcd(f);
    REQUIRE(theirs.size() == mine->size());
    float worst = 0;
    for (std::size_t i = 0; i < mine->size(); ++i) worst = std::max(worst, (theirs.points[i] - mine->points[i]).cwiseAbs().maxCoeff());
    CHECK(worst <= 0.0051F);
    CHECK(theirs.intensity == mine->intensity);
    ++files;
  }
  CHECK(files == n);
  // Many of them came from disk, written again when the echo joined.
  std::smatch again;
  const std::string log = d.output();
  REQUIRE(std::regex_search(log, again, std::regex(R"(subscriber joined pceslam/map_tile; (\d+) tiles not in RAM)")));
  CHECK(std::stoul(again[1]) * 3 > n);
  // And the tiles in RAM as one ROS 2 PointCloud2 on rt/pceslam/map, twice a second, in the
  // odometry's frame the tiles are built in.
  const auto cloud = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic map --count 2 --timeout 10 2>&1");
  INFO(cloud.out);
  CHECK(cloud.status == 0);
  std::size_t stored_points = 0;
  for (const auto& [key, entry] : stored.entries()) stored_points += entry.points;
  std::smatch m;
  REQUIRE(std::regex_search(cloud.out, m, std::regex(R"(frame=odom points=(\d+))")));
  const auto in_cloud = std::stoull(m[1]);
  CHECK(in_cloud > 1000);
  CHECK(in_cloud <= stored_points);  // the tiles near the vehicle, not more than the whole map
  d.signal(SIGTERM);
  CHECK(d.wait(5s) == 0);
}

TEST_CASE("pceslamd across a gap in the data: the track is found again, and its poses say so", "[daemon][integration][loss][e2e]") {
  const auto dir = pceslam::test::scratch_dir("daemon-gap");
  const fs::path pcap = simulated_drive(dir / "sim", 14.0);
  // The sensor silent for 2 s at 6 s: the prediction is 10 m uncertain when data returns.
  const fs::path lossy = dir / "gap.pcap";
  const auto removed = pceslam::drivers::remove_packets(pcap, lossy, pceslam::drivers::parse_packet_loss("silence:2@6"));
  REQUIRE(removed.data_removed > 0);
  LiveDaemon live(dir);
  REQUIRE(live.ready);
  Child& d = live.child;
  const std::uint16_t data = live.data, position = live.position;
  Child echo({kEcho, "--domain", domain(), "--interface", "lo", "--topic", "pose"}, {}, dir / "echo.log");
  std::this_thread::sleep_for(1500ms);  // discovery: the reader must match before the first pose
  const auto replay = pceslam::test::run_command(kReplay + " " + lossy.string() + " --to 127.0.0.1 --data-port " + std::to_string(data) +
                                                 " --position-port " + std::to_string(position) + " --rate 2 2>&1");
  REQUIRE(replay.status == 0);
  // The daemon may still be working off its queue (a loaded machine): until no pose arrives for 2 s.
  {
    std::size_t before = 0;
    auto quiet_since = std::chrono::steady_clock::now();
    const auto limit = quiet_since + 30s;
    while (std::chrono::steady_clock::now() < limit && std::chrono::steady_clock::now() - quiet_since < 2s) {
      std::this_thread::sleep_for(200ms);
      const std::string so_far = echo.output();
      const auto now = static_cast<std::size_t>(std::count(so_far.begin(), so_far.end(), '\n'));
      if (now != before) {
        before = now;
        quiet_since = std::chrono::steady_clock::now();
      }
    }
  }
  echo.signal(SIGTERM);
  CHECK(echo.wait(5s) == 0);
  d.signal(SIGTERM);
  CHECK(d.wait(5s) == 0);
  const std::string log = d.output(), poses = echo.output();
  INFO(log);
  // Every pose's flags: none both lost (8) and converged (1); relocalised (16) if a search found it.
  std::size_t n = 0, relocalised = 0, lost_converged = 0;
  const std::regex flags(R"(flags=(\d+))");
  for (auto it = std::sregex_iterator(poses.begin(), poses.end(), flags); it != std::sregex_iterator(); ++it) {
    const auto f = std::stoul((*it)[1]);
    ++n;
    if ((f & 16U) != 0) ++relocalised;
    if ((f & 8U) != 0 && (f & 1U) != 0) ++lost_converged;
  }
  INFO(n << " poses, " << relocalised << " relocalised");
  CHECK(n > 80);  // 14 s of data less the 2 s gap, at 10 sweeps a second (a loaded machine may drop a few)
  CHECK(lost_converged == 0);
  // Registered from the prediction ("tracked across"), found by the first search ("relocalised
  // after", flagged), or lost first and found later ("found again"): the gap is said, once.
  const std::regex said(R"(sweep \d+: (tracked across|relocalised after) (\d+\.\d+) s without data)");
  std::smatch m;
  if (std::regex_search(log, m, said)) {
    CHECK(std::stod(m[2]) == Approx(2.0).margin(0.2));
    if (m[1] == "relocalised after") CHECK(relocalised >= 1);
  } else {
    CHECK(log.find("track found again") != std::string::npos);
  }
}

namespace {

/// The SHA-256 of every file under `dir`, by relative path.
std::map<std::string, std::string> file_hashes(const fs::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) out[fs::relative(e.path(), dir).string()] = pceslam::test::sha256_file(e.path());
  }
  return out;
}

/// An estimate's positions against the truth put into the map frame (T_map_world), with no
/// fitting: RMSE, the worst, and how many poses the truth covers.
struct MapFrameError {
  double rmse = 0.0, worst = 0.0;
  std::size_t n = 0;
};
MapFrameError map_frame_error(const pceslam::eval::Trajectory& est, const pceslam::eval::Trajectory& gt, const Eigen::Isometry3d& T_map_world) {
  MapFrameError e;
  double sum2 = 0.0;
  for (const auto& s : est) {
    const auto truth = pceslam::eval::interpolate(gt, s.t);
    if (!truth) continue;
    const double d = (s.pose.translation() - (T_map_world * *truth).translation()).norm();
    sum2 += d * d;
    e.worst = std::max(e.worst, d);
    ++e.n;
  }
  e.rmse = std::sqrt(sum2 / static_cast<double>(std::max<std::size_t>(1, e.n)));
  return e;
}

/// pceslamd on a capture (as fast as it runs) until the capture ends; its exit status.
int run_daemon_on(const fs::path& pcap, const fs::path& map_dir, const fs::path& tum, const std::vector<std::string>& extra,
                  const fs::path& log) {
  std::vector<std::string> sets{"source.type=pcap", "source.pcap.path=" + pcap.string(), "source.pcap.rate=0",
                                "map.directory=" + map_dir.string(), "map.trajectory_tum=" + tum.string()};
  sets.insert(sets.end(), extra.begin(), extra.end());
  Child d(daemon_args(sets), log);
  const int status = d.wait(120s).value_or(-1);
  INFO(d.output());
  CHECK(status == 0);
  return status;
}

}  // namespace

TEST_CASE("pceslamd localises in the map of an earlier pass without changing it", "[daemon][integration][map][localize]") {
  namespace ev = pceslam::eval;
  const auto dir = pceslam::test::scratch_dir("daemon-map-localize");
  // The same streets twice (world seed 7), each pass with its own noise and traffic.
  const fs::path first = simulated_drive(dir / "pass1", 30.0, 11, 7);
  const fs::path second = simulated_drive(dir / "pass2", 30.0, 12, 7);
  const fs::path map_dir = dir / "map";
  // The map as the odometry built it, where the first pass's poses put it (moved to the back
  // end's estimate, it is tested below: "pceslamd moves the map it began ...").
  REQUIRE(run_daemon_on(first, map_dir, dir / "pass1.tum", {"map.correct_at_stop=false"}, dir / "pass1.log") == 0);
  const auto before = file_hashes(map_dir);
  REQUIRE(before.size() > 5);

  REQUIRE(run_daemon_on(second, map_dir, dir / "pass2.tum", {"map.mode=localize"}, dir / "pass2.log") == 0);
  CHECK(file_hashes(map_dir) == before);  // localising never writes the map

  // The map frame is the first pass's sensor at its first pose: ground truth into it, no fitting.
  const ev::Trajectory gt1 = ev::read_trajectory(dir / "pass1" / "groundtruth.tum");
  const ev::Trajectory gt2 = ev::read_trajectory(dir / "pass2" / "groundtruth.tum");
  const ev::Trajectory est1 = ev::read_trajectory(dir / "pass1.tum");
  const ev::Trajectory est2 = ev::read_trajectory(dir / "pass2.tum");
  REQUIRE(est1.size() > 250);
  REQUIRE(est2.size() > 250);
  const auto origin = ev::interpolate(gt1, est1.front().t);
  REQUIRE(origin);
  const Eigen::Isometry3d T_map_world = origin->inverse();
  auto error = [&](const ev::Trajectory& est, const ev::Trajectory& gt) { return map_frame_error(est, gt, T_map_world); };
  const MapFrameError mapping = error(est1, gt1);
  auto check_localised = [&](const ev::Trajectory& est) {
    const MapFrameError localising = error(est, gt2);
    REQUIRE(localising.n + 5 >= est.size());
    // The two passes drive the same route on the same timetable: at each time, where the second
    // pass was localised against where the first pass put itself in the map.
    double agree2 = 0.0;
    std::size_t agree_n = 0;
    for (const auto& s : est) {
      const auto in_map = ev::interpolate(est1, s.t);
      if (!in_map) continue;
      agree2 += (s.pose.translation() - in_map->translation()).squaredNorm();
      ++agree_n;
    }
    const double agree = std::sqrt(agree2 / static_cast<double>(std::max<std::size_t>(1, agree_n)));
    const ev::Metrics m = ev::evaluate(ev::associate(est, gt2, false));
    INFO("localisation: ATE " << m.ate_rmse_m << " m (aligned, as pceslam-eval), " << localising.rmse << " m in the map frame (worst "
                              << localising.worst << "), the mapping pass " << mapping.rmse << " m (worst " << mapping.worst
                              << "); the two passes agree to " << agree << " m over " << agree_n << " poses");
    CHECK(m.ate_rmse_m <= 0.10);
    // In the map frame it is as good as the map, and where the map says the first pass was.
    CHECK(localising.rmse <= mapping.rmse + 0.02);
    CHECK(agree <= 0.05);
    CHECK(agree_n + 5 >= est.size());
  };
  // From the pose given in the configuration (the map's origin, where both passes start).
  check_localised(est2);
  // From a rough pose 3.6 m and 40 degrees off, found by searching the map around it: a grid
  // of positions and headings, the best refined.
  REQUIRE(run_daemon_on(second, map_dir, dir / "pass2-search.tum",
                        {"map.mode=localize", "map.initial_x_m=3", "map.initial_y_m=-2", "map.initial_yaw_deg=40",
                         "map.initial_search_radius_m=5", "map.initial_search_yaw_deg=60"},
                        dir / "pass2-search.log") == 0);
  CHECK(file_hashes(map_dir) == before);
  check_localised(ev::read_trajectory(dir / "pass2-search.tum"));

  // GPS placed the map on the Earth while the first pass mapped it: the origin is where the
  // simulator's truth puts the first pass's first pose (its world is ENU at gps.origin_*).
  const st::MapInfo placed_info = open_map(map_dir).info();
  const auto& placed = placed_info.origin;
  REQUIRE(placed);
  // Placed by the back end's pose graph (the fixes fused with the odometry), refitted as it went.
  CHECK(placed_info.origin_source == "pose_graph");
  CHECK(placed_info.origin_revision >= 1);
  const GeographicLib::LocalCartesian world(48.137154, 11.576124, 520.0);  // pceslam-sim's default gps.origin_*
  pl::GeoFrame truth;
  world.Reverse(origin->translation().x(), origin->translation().y(), origin->translation().z(), truth.lat_deg, truth.lon_deg, truth.alt_m);
  truth.heading_deg = std::atan2(origin->linear()(1, 0), origin->linear()(0, 0)) * 180.0 / M_PI;
  const Eigen::Vector3d off = pl::to_map(truth, {placed->lat_deg, placed->lon_deg, placed->alt_m});
  INFO("map placed " << off.head<2>().norm() << " m and " << std::remainder(placed->heading_deg - truth.heading_deg, 360.0)
                     << " deg off, residual " << placed->sigma_m << " m");
  // The fixes' error (1.5 m per axis, correlated for a minute) over a 30 s drive: a bias of the
  // whole pass, up to 3 sigma.
  CHECK(off.head<2>().norm() < 4.5);
  CHECK(std::abs(std::remainder(placed->heading_deg - truth.heading_deg, 360.0)) < 3.0);
  REQUIRE(placed->course_to_sensor_yaw_deg);

  // Localising from GPS: the configured pose is 50 m and 120 degrees off, so only the fixes
  // (of the second pass, with their own errors) can put it right.
  const fs::path gps_log = dir / "pass2-gps.log";
  REQUIRE(run_daemon_on(second, map_dir, dir / "pass2-gps.tum",
                        {"map.mode=localize", "map.initial_pose=gps", "map.initial_x_m=40", "map.initial_y_m=-30",
                         "map.initial_yaw_deg=120"},
                        gps_log) == 0);
  CHECK(file_hashes(map_dir) == before);
  std::ifstream in(gps_log);
  std::stringstream text;
  text << in.rdbuf();
  const std::string log = text.str();
  INFO(log);
  CHECK(log.find("localising from the GPS fix and course") != std::string::npos);
  // The fix of the first sweep's time carried to its end, not the last one read: a replay reads
  // ahead of the pipeline by up to the sweep queue (1.6 s, 9 m here, depending on the load), so
  // the search must find the vehicle within its radius of the fix of its own time.
  const std::regex start_re(R"(localising from the GPS fix and course, \(([-0-9.]+), ([-0-9.]+), [-0-9.]+\) m, heading [-0-9.]+ deg, searching ([0-9.]+) m)");
  const std::regex found_re(R"(found at \(([-0-9.]+), ([-0-9.]+), [-0-9.]+\) m)");
  std::smatch start_m, found_m;
  REQUIRE(std::regex_search(log, start_m, start_re));
  REQUIRE(std::regex_search(log, found_m, found_re));
  const double from_fix = std::hypot(std::stod(found_m[1]) - std::stod(start_m[1]), std::stod(found_m[2]) - std::stod(start_m[2]));
  INFO("found " << from_fix << " m from where the fix put the first sweep");
  CHECK(from_fix < std::stod(start_m[3]));
  check_localised(ev::read_trajectory(dir / "pass2-gps.tum"));
}

TEST_CASE("pceslamd on a full disk goes on tracking, says its map is not saved, and saves it once there is room again",
          "[daemon][integration][map][disk]") {
  const auto dir = pceslam::test::scratch_dir("daemon-map-full");
  pceslam::test::SmallDisk disk(dir / "disk", 8 * 1024 * 1024);  // the whole map fits 8 times
  if (!disk.mounted()) {
    WARN("not run: " << disk.why_not());
    return;
  }
  const fs::path pcap = simulated_drive(dir / "sim", 20.0);
  const fs::path map_dir = disk.dir() / "map";
  disk.fill(0);
  NotifySocket notify(dir / "notify.sock");
  Child d(daemon_args({"source.type=pcap", "source.pcap.path=" + pcap.string(), "source.pcap.rate=2", "source.pcap.loop=true",
                       "map.directory=" + map_dir.string(), "map.save_period_s=0.2", "map.publish_tiles=false"}),
          {notify.env()}, dir / "pceslamd.log");
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 15s));
  const auto status = [&] {
    const auto r = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic status --count 1 --timeout 20 2>&1");
    INFO(r.out);
    CHECK(r.status == 0);
    return r.out;
  };
  INFO(d.output());
  REQUIRE(wait_output(d, std::regex("map: not saved to " + map_dir.string() + ": .*No space left on device"), 30s));
  std::this_thread::sleep_for(3s);  // several tries fail meanwhile
  const std::string full = status();
  CHECK(std::regex_search(full, std::regex(R"(state=running .* map=not_saving map_unsaved=[1-9])")));
  std::smatch m;
  REQUIRE(std::regex_search(full, m, std::regex(R"(sweeps=(\d+))")));
  const auto sweeps_full = std::stoull(m[1]);
  // The systemd STATUS line says so too.
  bool said = false;
  for (const auto until = std::chrono::steady_clock::now() + 5s; !said && std::chrono::steady_clock::now() < until;) {
    if (const auto n = notify.next(200ms)) said = n->find("MAP NOT SAVED: no space left on the disk") != std::string::npos;
  }
  CHECK(said);

  disk.unfill();
  REQUIRE(wait_output(d, std::regex("map: saving to " + map_dir.string() + " again"), 60s));
  std::this_thread::sleep_for(1s);
  const std::string again = status();
  CHECK(std::regex_search(again, std::regex(R"(state=running .* map=saving )")));
  REQUIRE(std::regex_search(again, m, std::regex(R"(sweeps=(\d+))")));
  CHECK(std::stoull(m[1]) > sweeps_full);  // tracking went on all along
  d.signal(SIGTERM);
  CHECK(d.wait(10s) == 0);
  const std::string log = d.output();
  // One error for the whole time the disk was full, however many tries failed.
  std::size_t errors = 0;
  for (std::size_t at = log.find("map: not saved to"); at != std::string::npos; at = log.find("map: not saved to", at + 1)) ++errors;
  CHECK(errors == 1);
  CHECK(log.find("could not be saved") == std::string::npos);
  CHECK(unfinished_files(map_dir) == 0);
  CHECK(check_consistent(map_dir) > 4);
}

TEST_CASE("pceslamd with GPS: rt/pceslam/fix carries the vehicle's fused position once the fixes place the map", "[daemon][integration][gps]") {
  const auto dir = pceslam::test::scratch_dir("daemon-gps-fix");
  const fs::path pcap = simulated_drive(dir / "sim", 40.0);
  // The sensor's true path on the Earth (the simulator's groundtruth_geo.csv), by time.
  std::vector<std::array<double, 3>> truth;  // t, lat, lon
  {
    std::ifstream in(dir / "sim" / "groundtruth_geo.csv");
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      std::array<double, 3> r{};
      REQUIRE(std::sscanf(line.c_str(), "%lf,%lf,%lf", &r[0], &r[1], &r[2]) == 3);
      truth.push_back(r);
    }
  }
  REQUIRE(truth.size() > 1000);
  // The sensor 0.6 m ahead of the vehicle's origin and 1.9 m up, turned 2 degrees: rt/tf_static says so.
  const auto args = daemon_args({"source.type=pcap", "source.pcap.path=" + pcap.string(), "source.pcap.rate=2", "pipeline.sensor.mount_x_m=0.6",
                                 "pipeline.sensor.mount_z_m=1.9", "pipeline.sensor.mount_yaw_deg=2",
                                 "map.trajectory_tum=" + (dir / "daemon.tum").string()});
  NotifySocket notify(dir / "notify.sock");
  Child d(args, {notify.env()}, dir / "pceslamd.log");
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 15s));
  const auto echo = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic fix --count 40 --timeout 30 2>/dev/null");
  // Joined late: rt/tf_static still hands over the mount; rt/tf carries map -> odom (the back
  // end's correction) and odom -> base_link (the odometry's vehicle) per pose.
  const auto tf_static = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic tf_static --count 1 --timeout 10 2>/dev/null");
  const auto tf = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic tf --count 5 --timeout 10 2>/dev/null");
  // Once fixes are used, the poses say that map -> odom rests on them (flag bit 2).
  const auto flagged = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic pose --count 5 --timeout 10 2>/dev/null");
  CHECK(d.wait(30s) == 0);  // the capture's end
  INFO(tf_static.out);
  INFO(tf.out);
  CHECK(tf_static.status == 0);
  CHECK_THAT(tf_static.out, Catch::Contains("frame=base_link child=velodyne x=0.600000 y=0.000000 z=1.900000 qx=0.000000000 qy=0.000000000 qz=0.017452"));
  CHECK(tf.status == 0);
  CHECK_THAT(tf.out, Catch::Contains("frame=map child=odom"));
  CHECK_THAT(tf.out, Catch::Contains("frame=odom child=base_link"));
  CHECK(tf.out.find("frame=map child=base_link") == std::string::npos);
  {
    INFO(flagged.out);
    CHECK(flagged.status == 0);
    std::size_t gps = 0, lines = 0;
    std::istringstream in(flagged.out);
    for (std::string l; std::getline(in, l);) {
      const auto at = l.find("flags=");
      if (at == std::string::npos) continue;
      ++lines;
      if ((std::stoul(l.substr(at + 6)) & 4U) != 0) ++gps;
    }
    CHECK(lines == 5);
    CHECK(gps == lines);
  }
  {
    // The published poses are the vehicle's: pceslam-run's sensor poses through the mount.
    const auto run = pceslam::test::run_command(kRun + " --input pcap:" + pcap.string() + " --out " + (dir / "run.tum").string() +
                                                " --set sensor.mount_x_m=0.6 --set sensor.mount_z_m=1.9 --set sensor.mount_yaw_deg=2 --quiet 2>&1");
    REQUIRE(run.status == 0);
    const Tum sensor = read_tum(dir / "run.tum");
    const Tum vehicle = read_tum(dir / "daemon.tum");
    REQUIRE(sensor.rows.size() > 300);
    REQUIRE(vehicle.rows.size() == sensor.rows.size());
    const auto pose = [](const std::array<double, 8>& r) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = Eigen::Quaterniond(r[7], r[4], r[5], r[6]).normalized().toRotationMatrix();
      T.translation() = Eigen::Vector3d(r[1], r[2], r[3]);
      return T;
    };
    Eigen::Isometry3d T_vehicle_sensor = Eigen::Isometry3d::Identity();
    T_vehicle_sensor.linear() = Eigen::AngleAxisd(2.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T_vehicle_sensor.translation() = Eigen::Vector3d(0.6, 0.0, 1.9);
    double worst_m = 0, worst_rad = 0;
    for (std::size_t i = 0; i < sensor.rows.size(); ++i) {
      const Eigen::Isometry3d want = pose(sensor.rows[i]) * T_vehicle_sensor.inverse();
      const Eigen::Isometry3d got = pose(vehicle.rows[i]);
      worst_m = std::max(worst_m, (want.translation() - got.translation()).norm());
      worst_rad = std::max(worst_rad, Eigen::AngleAxisd(want.linear().transpose() * got.linear()).angle());
    }
    INFO("worst " << worst_m << " m, " << worst_rad << " rad from pceslam-run's sensor poses through the mount");
    CHECK(worst_m < 1e-5);
    CHECK(worst_rad < 1e-6);
    // Not the sensor's: 1.9 m below it.
    CHECK(std::abs(pose(vehicle.rows.back()).translation().z() - pose(sensor.rows.back()).translation().z()) > 1.5);
  }
  const std::string log = d.output();
  INFO(log);
  INFO(echo.out);
  REQUIRE(echo.status == 0);
  CHECK(log.find("gps: the back end placed the map on the Earth") != std::string::npos);
  CHECK(std::regex_search(log, std::regex(R"(gps: \d+ fixes, \d+ used)")));
  std::istringstream lines(echo.out);
  std::size_t n = 0;
  double last_t = 0, worst = 0;
  for (std::string l; std::getline(lines, l);) {
    if (l.rfind("t=", 0) != 0) continue;
    double t = 0, lat = 0, lon = 0;
    int status = -9;
    unsigned type = 9;
    REQUIRE(std::sscanf(l.c_str(), "t=%lf lat=%lf lon=%lf", &t, &lat, &lon) == 3);
    REQUIRE(std::sscanf(l.c_str() + l.find("status="), "status=%d", &status) == 1);
    REQUIRE(std::sscanf(l.c_str() + l.find("covariance_type="), "covariance_type=%u", &type) == 1);
    CHECK(status == 0);
    CHECK(type == 1);
    CHECK(t > last_t);
    last_t = t;
    const auto it = std::lower_bound(truth.begin(), truth.end(), t, [](const std::array<double, 3>& r, double x) { return r[0] < x; });
    REQUIRE(it != truth.end());
    // Metres east and north of the true position (the vehicle is within a metre of the sensor).
    const double north = (lat - (*it)[1]) * 111132.0, east = (lon - (*it)[2]) * 111320.0 * std::cos((*it)[1] * M_PI / 180.0);
    worst = std::max(worst, std::hypot(east, north));
    ++n;
  }
  INFO("worst horizontal error " << worst << " m over " << n << " fixes");
  CHECK(n == 40);
  // The fixes are 1.5 m per axis, most of it a slow drift: the fused position a few metres off at most.
  CHECK(worst < 5.0);
}

TEST_CASE("pceslamd closes the demo's loop without GPS: the first pose after it says so, the stop log counts it, the poses stay the odometry's",
          "[daemon][integration][loop]") {
  // The demo drive's 60 s come back to where they began: one closure near its end (55.7 s at
  // seed 1), as pceslam-run finds it. GPS fusion off: the back end runs for loop closure alone.
  const auto dir = pceslam::test::scratch_dir("daemon-loop");
  const fs::path pcap = simulated_drive(dir / "sim", 60.0, 1);
  const auto run = pceslam::test::run_command(kRun + " --input pcap:" + pcap.string() + " --out " + (dir / "run.tum").string() +
                                              " --set gps.fusion=false --quiet 2>&1");
  INFO(run.out);
  REQUIRE(run.status == 0);
  const auto count = [](const std::string& out, const std::string& key) {
    const auto at = out.find(key + "=");
    return at == std::string::npos ? -1 : std::stoi(out.substr(at + key.size() + 1));
  };
  REQUIRE(count(run.out, "loop_closures") >= 1);
  const auto args = daemon_args({"source.type=pcap", "source.pcap.path=" + pcap.string(), "source.pcap.rate=2", "pipeline.gps.fusion=false",
                                 "map.trajectory_tum=" + (dir / "daemon.tum").string()});
  NotifySocket notify(dir / "notify.sock");
  Child d(args, {notify.env()}, dir / "pceslamd.log");
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 15s));
  // Every pose and every rt/tf sample until the capture's end (30 s at twice its rate).
  const auto poses = pceslam::test::run_command(kEcho + " --domain " + domain() + " --interface lo --topic pose --count 100000 --timeout 40 2>/dev/null");
  CHECK(d.wait(30s) == 0);
  const std::string log = d.output();
  INFO(log);
  std::size_t lines = 0, closed = 0;
  std::istringstream in(poses.out);
  for (std::string l; std::getline(in, l);) {
    const auto at = l.find("flags=");
    if (at == std::string::npos) continue;
    ++lines;
    if ((std::stoul(l.substr(at + 6)) & 128U) != 0) ++closed;
  }
  INFO(lines << " poses, " << closed << " flagged loop_closed");
  CHECK(lines > 300);
  CHECK(closed == static_cast<std::size_t>(count(run.out, "loop_closures")));  // once per closure, on the pose after it
  std::smatch m;
  REQUIRE(std::regex_search(log, m, std::regex(R"(loops: (\d+) candidates, (\d+) closures)")));
  CHECK(std::stoi(m[2].str()) == count(run.out, "loop_closures"));
  // The published poses are the odometry's, closure or not: pceslam-run's --out.
  const Tum odometry = read_tum(dir / "run.tum"), published = read_tum(dir / "daemon.tum");
  REQUIRE(published.rows.size() == odometry.rows.size());
  double worst = 0;
  for (std::size_t i = 0; i < odometry.rows.size(); ++i) {
    for (std::size_t k = 1; k < 4; ++k) worst = std::max(worst, std::abs(odometry.rows[i][k] - published.rows[i][k]));
  }
  CHECK(worst < 1e-5);
}

namespace {

/// RMSE of an estimate's positions from the truth put into the map frame, with no fitting.
double map_frame_rmse(const pceslam::eval::Trajectory& est, const pceslam::eval::Trajectory& gt, const Eigen::Isometry3d& T_map_world) {
  const MapFrameError e = map_frame_error(est, gt, T_map_world);
  REQUIRE(e.n + 5 >= est.size());
  return e.rmse;
}

}  // namespace

TEST_CASE("pceslamd moves the map it began to the loop-closed estimate when it stops, and localisation in it follows that estimate",
          "[daemon][integration][map][loop]") {
  namespace ev = pceslam::eval;
  const auto dir = pceslam::test::scratch_dir("daemon-map-correct");
  // The demo's loop twice on the same streets (world seed 7), each pass with its own noise and
  // traffic; GPS fusion off: the back end corrects by the loop's closure alone.
  const fs::path first = simulated_drive(dir / "pass1", 60.0, 1, 7);
  const fs::path second = simulated_drive(dir / "pass2", 60.0, 2, 7);
  const auto run = pceslam::test::run_command(kRun + " --input pcap:" + first.string() + " --out " + (dir / "run.tum").string() +
                                              " --out-final " + (dir / "final.tum").string() + " --set gps.fusion=false --quiet 2>&1");
  INFO(run.out);
  REQUIRE(run.status == 0);
  REQUIRE(run.out.find("loop_closures=1") != std::string::npos);

  // Mapped twice: moved to the back end's estimate at the stop, and (map.correct_at_stop false)
  // kept as the odometry built it.
  const fs::path corrected = dir / "corrected", raw = dir / "raw";
  NotifySocket notify(dir / "notify.sock");
  {
    Child d(daemon_args({"source.type=pcap", "source.pcap.path=" + first.string(), "source.pcap.rate=0", "map.directory=" + corrected.string(),
                         "map.trajectory_tum=" + (dir / "map1.tum").string(), "pipeline.gps.fusion=false"}),
            {notify.env()}, dir / "map1.log");
    REQUIRE(d.wait(120s).value_or(-1) == 0);
  }
  // Under systemd the rewrite asks for more time than TimeoutStopSec, once the stop has begun.
  std::vector<std::string> said;
  while (const auto m = notify.next(200ms)) said.push_back(*m);
  const auto stopping = std::find_if(said.begin(), said.end(), [](const std::string& m) { return m.find("STOPPING=1") != std::string::npos; });
  REQUIRE(stopping != said.end());
  CHECK(std::any_of(stopping, said.end(), [](const std::string& m) { return m.find("EXTEND_TIMEOUT_USEC=10000000") != std::string::npos; }));
  REQUIRE(run_daemon_on(first, raw, dir / "raw1.tum", {"pipeline.gps.fusion=false", "map.correct_at_stop=false"}, dir / "raw1.log") == 0);
  std::ifstream in(dir / "map1.log");
  std::stringstream text;
  text << in.rdbuf();
  const std::string log = text.str();
  INFO(log);
  // The back end worked off its queue and solved the whole graph first (a replay outruns it).
  CHECK(log.find("back end: what was queued worked off and the whole graph solved for the map") != std::string::npos);
  std::smatch m;
  REQUIRE(std::regex_search(log, m, std::regex(R"(map: moved to the back end's estimate \(1 loop closures, 0 against the stored keyframes\): (\d+) sweeps, (\d+) points moved \(at most ([0-9.]+) m\))")));
  CHECK(std::stoi(m[1]) > 500);
  CHECK(std::stoi(m[2]) > 10000);
  CHECK(std::stod(m[3]) > 0.05);  // the loop's correction, some decimetres at its end
  CHECK(std::stod(m[3]) < 2.0);
  const ev::Trajectory mapped = ev::read_trajectory(dir / "map1.tum");
  {
    const st::TileStore store = open_map(corrected);
    CHECK(store.info().correction_revision == 1);
    CHECK(store.info().sweeps == mapped.size());  // every sweep numbered, the last one's number + 1
    CHECK(open_map(raw).info().correction_revision == 0);
  }
  check_consistent(corrected);

  // The second pass localised in it: in the map frame (the first pass's first pose) against the
  // truth, as good as the back end's estimate that the map now carries, not the odometry's drift.
  REQUIRE(run_daemon_on(second, corrected, dir / "loc.tum", {"map.mode=localize", "pipeline.gps.fusion=false"}, dir / "loc.log") == 0);
  const ev::Trajectory gt1 = ev::read_trajectory(dir / "pass1" / "groundtruth.tum");
  const ev::Trajectory gt2 = ev::read_trajectory(dir / "pass2" / "groundtruth.tum");
  const auto origin = ev::interpolate(gt1, mapped.front().t);
  REQUIRE(origin);
  const Eigen::Isometry3d T_map_world = origin->inverse();
  const double odometry = map_frame_rmse(mapped, gt1, T_map_world);
  const double final_estimate = map_frame_rmse(ev::read_trajectory(dir / "final.tum"), gt1, T_map_world);
  const double localised = map_frame_rmse(ev::read_trajectory(dir / "loc.tum"), gt2, T_map_world);
  INFO("map frame RMSE: mapping odometry " << odometry << " m, back end's final estimate " << final_estimate << " m, localised in the map "
                                           << localised << " m");
  // Seed 1 (2026-12-25): 0.159, 0.114, 0.113 (0.157 in the map as the odometry built it).
  CHECK(final_estimate < 0.85 * odometry);
  CHECK(std::abs(localised - final_estimate) < 0.02);
  CHECK(localised < 0.85 * odometry);

  // With GPS fused the map goes into the back end's frame, and the origin with it, in the same
  // index: the one the log states, near where the truth has the first pass's first pose.
  const fs::path placed_map = dir / "placed";
  REQUIRE(run_daemon_on(first, placed_map, dir / "placed.tum", {}, dir / "placed.log") == 0);
  {
    std::ifstream placed_in(dir / "placed.log");
    std::stringstream placed_log;
    placed_log << placed_in.rdbuf();
    const std::string placed_text = placed_log.str();
    INFO(placed_text);
    std::smatch g;
    REQUIRE(std::regex_search(placed_text, g, std::regex(R"(map: moved to the back end's estimate .*; origin ([-0-9.]+), ([-0-9.]+), ([-0-9.]+) m, x axis ([-0-9.]+) deg from east)")));
    const st::MapInfo info = open_map(placed_map).info();
    REQUIRE(info.origin);
    CHECK(info.origin_source == "pose_graph");
    CHECK(info.correction_revision == 1);
    CHECK(info.origin->lat_deg == Approx(std::stod(g[1])).margin(1e-7));
    CHECK(info.origin->lon_deg == Approx(std::stod(g[2])).margin(1e-7));
    CHECK(info.origin->heading_deg == Approx(std::stod(g[4])).margin(0.01));
    const GeographicLib::LocalCartesian world(48.137154, 11.576124, 520.0);  // pceslam-sim's default gps.origin_*
    pl::GeoFrame truth;
    world.Reverse(origin->translation().x(), origin->translation().y(), origin->translation().z(), truth.lat_deg, truth.lon_deg, truth.alt_m);
    const Eigen::Vector3d off = pl::to_map(truth, {info.origin->lat_deg, info.origin->lon_deg, info.origin->alt_m});
    INFO("origin " << off.head<2>().norm() << " m from the truth");
    CHECK(off.head<2>().norm() < 4.5);  // the fixes' error, correlated over a minute, as above
    check_consistent(placed_map);
  }

  // Continued on another day: its sweeps are numbered on, it closes loops against the keyframes
  // the first pass stored with the map (one every backend.loop_every_m, 5 m), and its new sweeps
  // are moved to its back end's estimate, which those closures tie to the stored map.
  const std::size_t tiles = open_map(corrected).entries().size();
  const std::uint64_t stored = open_map(corrected).keyframe_count();
  CHECK(open_map(corrected).keyframe_chunks() >= 1);  // 50 a chunk, at a save (and the rest at the stop)
  CHECK(stored > 40);
  CHECK(stored < 120);
  CHECK(open_map(corrected).keyframes().size() == stored);
  // A copy whose stored keyframes cannot be read: the run goes on without them, its sweeps stay.
  const fs::path damaged = pceslam::test::copy_directory(corrected, dir / "damaged");
  fs::remove(damaged / st::TileStore::kLockName);
  pceslam::test::overwrite_byte(damaged / "keyframes_1.bin", 100);
  REQUIRE(run_daemon_on(second, damaged, dir / "damaged.tum", {"pipeline.gps.fusion=false"}, dir / "damaged.log") == 0);
  {
    const std::string log2 = pceslam::test::read_text(dir / "damaged.log");
    INFO(log2);
    CHECK(log2.find("keyframes stored with it cannot be read, so this run closes no loop against them: " + (damaged / "keyframes_1.bin").string() +
                    ": missing, or its checksum differs") != std::string::npos);
    CHECK(log2.find("map: continued without keyframes stored with it, so its new sweeps stay where the odometry put them") != std::string::npos);
    CHECK(open_map(damaged).info().correction_revision == 1);
    check_consistent(damaged);
  }
  REQUIRE(run_daemon_on(second, corrected, dir / "more.tum", {"pipeline.gps.fusion=false"}, dir / "more.log") == 0);
  const std::string more = pceslam::test::read_text(dir / "more.log");
  INFO(more);
  CHECK(more.find("map: " + std::to_string(stored) + " keyframes stored with it: this run closes loops against them too") != std::string::npos);
  std::smatch c;
  REQUIRE(std::regex_search(more, c, std::regex(R"(loops: (\d+) candidates, (\d+) closures, (\d+) against the (\d+) keyframes stored with the map)")));
  CHECK(std::stoul(c[4]) == stored);
  CHECK(std::stoul(c[3]) > 10);  // over the streets the first pass stored, about one per keyframe
  REQUIRE(std::regex_search(more, c, std::regex(R"(map: the new sweeps moved to the back end's estimate \(\d+ loop closures, (\d+) against the stored keyframes\): (\d+) sweeps, \d+ points moved \(at most ([0-9.]+) m\))")));
  const std::size_t more_sweeps = ev::read_trajectory(dir / "more.tum").size();
  CHECK(std::stoul(c[2]) > more_sweeps / 2);
  CHECK(std::stod(c[3]) < 1.0);  // tied to the stored map: decimetres at most
  const st::TileStore store = open_map(corrected);
  CHECK(store.info().sweeps == mapped.size() + more_sweeps);
  CHECK(store.info().correction_revision == 2);
  CHECK(store.applied().first + store.applied().size() == store.info().sweeps);
  CHECK(store.entries().size() >= tiles);
  // The second pass drove the same streets: next to every keyframe of it one is stored already, so
  // it stores (nearly) none of its own, and the map's keyframes grow with the streets, not the days.
  CHECK(store.keyframe_count() >= stored);
  CHECK(store.keyframe_count() < stored + 10);
  CHECK(store.keyframes().size() == store.keyframe_count());
  check_consistent(corrected);
}

TEST_CASE("pceslamd killed after a loop closure: the estimate it kept with the map moves the map at the next start",
          "[daemon][integration][map][loop][crash]") {
  namespace ev = pceslam::eval;
  const auto dir = pceslam::test::scratch_dir("daemon-map-pending");
  // The demo's loop (world seed 7) driven on for 20 s past its closure at 56 s, at three times
  // the sensor's rate: the kill comes after the closure, before the capture's end.
  const fs::path first = simulated_drive(dir / "pass1", 75.0, 1, 7);
  const fs::path second = simulated_drive(dir / "pass2", 60.0, 2, 7);
  const fs::path map_dir = dir / "map";
  {
    // Kept at every save if anything changed: without fixes only a closure changes the estimate.
    Child d(daemon_args({"source.type=pcap", "source.pcap.path=" + first.string(), "source.pcap.rate=3", "map.directory=" + map_dir.string(),
                         "map.trajectory_tum=" + (dir / "map1.tum").string(), "map.save_period_s=0.2", "map.keep_corrections_s=0.2",
                         "pipeline.gps.fusion=false"}),
            dir / "map1.log");
    // The index names what is kept once the writer has kept it (a sealed index is read whole).
    const auto until = std::chrono::steady_clock::now() + 90s;
    bool kept = false;
    while (!kept && std::chrono::steady_clock::now() < until && !d.wait(100ms)) {
      std::ifstream in(map_dir / st::TileStore::kIndexName);
      std::stringstream text;
      text << in.rdbuf();
      kept = text.str().find("\npending 1 pending_v1.bin ") != std::string::npos;
    }
    INFO(d.output());
    REQUIRE(kept);
    std::this_thread::sleep_for(1500ms);  // seven more saves
    d.signal(SIGKILL);
    REQUIRE(d.wait(5s) == 128 + SIGKILL);
    const std::string log = d.output();
    CHECK(log.find("map: the back end's estimate (0 fixes, 1 loop closures) kept with the map") != std::string::npos);
    CHECK(log.find("stopped") == std::string::npos);  // killed before its stop
    // Kept again only after a new closure (without fixes nothing else moves the estimate), not at
    // every save: once per closure count logged.
    std::ifstream in(map_dir / st::TileStore::kIndexName);
    std::stringstream text;
    text << in.rdbuf();
    std::smatch m;
    const std::string index = text.str();
    REQUIRE(std::regex_search(index, m, std::regex(R"(\npending (\d+) )")));
    std::set<std::string> closure_counts;
    const std::regex kept_re(R"(the back end's estimate \(\d+ fixes, (\d+) loop closures\) kept with the map)");
    for (auto it = std::sregex_iterator(log.begin(), log.end(), kept_re); it != std::sregex_iterator(); ++it) closure_counts.insert((*it)[1]);
    INFO(index);
    CHECK(std::stoul(m[1]) == closure_counts.size());
  }
  std::size_t kept_sweeps = 0;
  {
    const st::TileStore store = open_map(map_dir);
    REQUIRE(store.pending());
    kept_sweeps = store.pending()->target.size();
    CHECK(store.info().correction_revision == 0);
    CHECK(kept_sweeps > 500);
    CHECK(kept_sweeps <= store.info().sweeps);
  }
  check_consistent(map_dir);

  // Localising never writes the map: it says the estimate is not applied, and uses the map as it is.
  const auto before = file_hashes(map_dir);
  REQUIRE(run_daemon_on(second, map_dir, dir / "loc.tum", {"map.mode=localize", "pipeline.gps.fusion=false"}, dir / "loc.log") == 0);
  CHECK(file_hashes(map_dir) == before);
  {
    std::ifstream in(dir / "loc.log");
    std::stringstream text;
    text << in.rdbuf();
    CHECK(text.str().find("map: a run that did not stop left its back end's estimate of " + std::to_string(kept_sweeps) + " sweeps with the map, not applied yet") !=
          std::string::npos);
  }

  // The next start in map mode moves the map to it first, then continues the map in it.
  REQUIRE(run_daemon_on(second, map_dir, dir / "more.tum", {"pipeline.gps.fusion=false"}, dir / "more.log") == 0);
  std::ifstream in(dir / "more.log");
  std::stringstream text;
  text << in.rdbuf();
  const std::string log = text.str();
  INFO(log);
  std::smatch m;
  REQUIRE(std::regex_search(log, m, std::regex(R"(map: moved to the back end's estimate that a run which did not stop left \((\d+) sweeps kept\): (\d+) sweeps, (\d+) points moved \(at most ([0-9.]+) m\))")));
  CHECK(std::stoul(m[1]) == kept_sweeps);
  CHECK(std::stoi(m[3]) > 10000);
  CHECK(std::stod(m[4]) > 0.05);
  CHECK(std::stod(m[4]) < 2.0);
  CHECK(log.find("map: moved to the back end's estimate that") < log.find("ready"));  // before the pipeline starts
  {
    const st::TileStore store = open_map(map_dir);
    CHECK(!store.pending());
    CHECK(store.info().correction_revision == 1);
  }
  check_consistent(map_dir);
  // The second pass, continuing the moved map, is where the back end put the first (in the map
  // frame, the first pass's first pose, against the truth), not where its odometry drifted to.
  const ev::Trajectory mapped = ev::read_trajectory(dir / "map1.tum");
  const ev::Trajectory gt1 = ev::read_trajectory(dir / "pass1" / "groundtruth.tum");
  const ev::Trajectory gt2 = ev::read_trajectory(dir / "pass2" / "groundtruth.tum");
  REQUIRE(!mapped.empty());
  const auto origin = ev::interpolate(gt1, mapped.front().t);
  REQUIRE(origin);
  const Eigen::Isometry3d T_map_world = origin->inverse();
  const double odometry = map_frame_rmse(mapped, gt1, T_map_world);
  const double continued = map_frame_rmse(ev::read_trajectory(dir / "more.tum"), gt2, T_map_world);
  const double in_unmoved = map_frame_rmse(ev::read_trajectory(dir / "loc.tum"), gt2, T_map_world);
  INFO("map frame RMSE: the killed run's odometry " << odometry << " m, the next pass in the map as it was " << in_unmoved
                                                    << " m, continuing it moved " << continued << " m");
  CHECK(continued < 0.85 * odometry);
  CHECK(continued < 0.85 * in_unmoved);
}

TEST_CASE("a second pceslamd writing the same map does not start, and says which process holds it", "[daemon][integration][map]") {
  const auto dir = pceslam::test::scratch_dir("daemon-map-lock");
  const fs::path pcap = simulated_drive(dir / "sim", 10.0);
  const fs::path map_dir = dir / "map";
  const std::vector<std::string> sets{"source.type=pcap", "source.pcap.path=" + pcap.string(), "source.pcap.rate=1", "source.pcap.loop=true",
                                      "map.directory=" + map_dir.string(), "map.publish_tiles=false", "map.save_period_s=0.2"};
  NotifySocket notify(dir / "notify.sock");
  Child first(daemon_args(sets), {notify.env()}, dir / "first.log");
  std::vector<std::string> seen;
  REQUIRE(wait_ready(notify, seen, 15s));
  Child second(daemon_args(sets), dir / "second.log");
  REQUIRE(second.wait(30s) == 1);  // kExitStartFailed
  const std::string log = second.output();
  INFO(log);
  CHECK(log.find("cannot open the map: " + (map_dir / "lock").string() + " is locked by another writer (pid " + std::to_string(first.pid()) +
                 ")") != std::string::npos);
  // Localising in it meanwhile only reads: it starts (once there is a map to localise in).
  const auto until = std::chrono::steady_clock::now() + 20s;
  while (!fs::exists(map_dir / st::TileStore::kIndexName) && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(100ms);
  std::vector<std::string> reading = sets;
  reading.push_back("map.mode=localize");
  reading.push_back("dds.domain_id=71");
  NotifySocket notify2(dir / "notify2.sock");
  Child reader(daemon_args(reading), {notify2.env()}, dir / "reader.log");
  std::vector<std::string> seen2;
  CHECK(wait_ready(notify2, seen2, 15s));
  reader.signal(SIGTERM);
  CHECK(reader.wait(10s) == 0);
  first.signal(SIGTERM);
  CHECK(first.wait(10s) == 0);
}
