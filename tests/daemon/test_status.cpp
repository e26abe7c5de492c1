// pceslam/status and the status line: the state's precedence, the drop counters by reason, the
// map's state and the GPS state, from the counters alone.
#include <catch2/catch.hpp>

#include "pceslam/daemon/status.hpp"

namespace drv = pceslam::drivers;
namespace tr = pceslam::transport;
using pceslam::daemon::gps_state;
using pceslam::daemon::MapService;
using pceslam::daemon::status_line;
using pceslam::daemon::status_sample;
using pceslam::daemon::StatusInputs;

TEST_CASE("the status's state: stopping, then finished, no data, lost, else running", "[daemon][status]") {
  StatusInputs in;
  CHECK(status_sample(in).state == "running");
  in.track_lost = true;
  CHECK(status_sample(in).state == "lost");
  in.silent_s = 2.0;
  CHECK(status_sample(in).state == "no_data");
  in.finished = true;
  CHECK(status_sample(in).state == "finished");
  in.stopping = true;
  CHECK(status_sample(in).state == "stopping");
}

TEST_CASE("the status counts every drop that happened, by reason, and no other", "[daemon][status]") {
  StatusInputs in;
  CHECK(status_sample(in).drops.empty());
  in.driver.drops.add(drv::DropReason::bad_flag, 3);
  in.pose_queue_full = 1;
  in.sweep_behind = 7;
  in.sweep_not_registered = 2;
  const tr::StatusSample st = status_sample(in);
  REQUIRE(st.drops.size() == 4);
  CHECK(st.drops[0].reason == "bad_flag");
  CHECK(st.drops[0].count == 3);
  CHECK(st.drops[1].reason == "pose_queue_full");
  CHECK(st.drops[2].reason == "sweep_not_registered");
  CHECK(st.drops[2].count == 2);
  CHECK(st.drops[3].reason == "sweep_behind");
  CHECK(st.drops[3].count == 7);
  CHECK(st.sensor_model == "unknown");
  CHECK(st.return_mode == "unknown");
  // The line lists them as reason=count.
  const std::string line = status_line(st, 0.0, "UDP 0.0.0.0:2368", false, std::nullopt);
  CHECK(line.find("drops bad_flag=3,pose_queue_full=1,sweep_not_registered=2,sweep_behind=7,") != std::string::npos);
  CHECK(line.find("NO DATA") == std::string::npos);
  CHECK(status_line(status_sample(StatusInputs{}), 0.0, "x", false, std::nullopt).find("drops none") != std::string::npos);
}

TEST_CASE("the map's state: in RAM, read-only, saving, or not saving with the tiles waiting", "[daemon][status]") {
  StatusInputs in;
  CHECK(status_sample(in).map_state == "ram");
  in.map = MapService::Stats{};
  in.map->tiles_pending = 4;
  CHECK(status_sample(in).map_state == "saving");
  CHECK(status_sample(in).map_unsaved_tiles == 4);
  in.map->not_saving = "No space left on device";
  CHECK(status_sample(in).map_state == "not_saving");
  in.map_read_only = true;
  CHECK(status_sample(in).map_state == "read_only");
  // The line says why the map is not saved, and when it is tried again.
  in.map_read_only = false;
  in.map->retry_in_s = 20.0;
  const std::string line = status_line(status_sample(in), 3.0, "the capture a.pcap", true, in.map);
  CHECK(line.find(", NO DATA for 3 s from the capture a.pcap") != std::string::npos);
  CHECK(line.find("SHARED MEMORY GONE") != std::string::npos);
  CHECK(line.find("(4 pending,") != std::string::npos);
  CHECK(line.find("MAP NOT SAVED: No space left on device (next try in 20 s)") != std::string::npos);
}

TEST_CASE("the GPS state: none before a fix, then fix, stale once older than gps.max_fix_age_s", "[daemon][status]") {
  std::uint32_t satellites = 0;
  CHECK(gps_state(std::nullopt, 0.0, 2.0, &satellites) == "none");
  drv::GpsFix f;
  f.satellites = 9;
  CHECK(gps_state(f, 1.0, 2.0, &satellites) == "fix");
  CHECK(satellites == 9);
  CHECK(gps_state(f, 2.5, 2.0, nullptr) == "stale");
}
