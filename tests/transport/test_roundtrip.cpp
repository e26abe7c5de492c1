// Round trips on loopback: pose -> pose, pose -> odometry, status (with a late joiner), partitions,
// and the type name ROS 2 nodes match on, read from Cyclone's own discovery data.
#include <catch2/catch.hpp>

#include "helpers.hpp"
#include "raw_dds.hpp"

namespace tr = pceslam::transport;
using namespace pceslam::test::transport;
using std::chrono::milliseconds;

namespace {

void require_same_pose(const tr::PoseSample& got, const tr::PoseSample& sent) {
  CHECK(got.stamp_ns == sent.stamp_ns);
  CHECK(got.sweep == sent.sweep);
  CHECK(got.position == sent.position);
  CHECK(got.orientation == sent.orientation);
  CHECK(got.covariance == sent.covariance);
  CHECK(got.linear_velocity == sent.linear_velocity);
  CHECK(got.angular_velocity == sent.angular_velocity);
  CHECK(got.flags == sent.flags);
}

/// Publishes sweeps 1..n one at a time and checks each arrives exactly at `sub`.
void check_pose_sequence(tr::Publisher& pub, tr::Subscriber& sub, bool odometry, std::uint64_t n = 20) {
  for (std::uint64_t sweep = 1; sweep <= n; ++sweep) {
    const tr::PoseSample sent = test_pose(sweep);
    pub.publish(sent);
    tr::PoseSample got;
    REQUIRE(sub.take(got, milliseconds(5000)));
    if (!odometry) {
      require_same_pose(got, sent);
      continue;
    }
    // nav_msgs/Odometry has no sweep index and no flags.
    tr::PoseSample expected = sent;
    expected.sweep = 0;
    expected.flags = 0;
    require_same_pose(got, expected);
  }
}

}  // namespace

TEST_CASE("pose round trip on loopback", "[transport]") {
  auto cfg = loopback_config("pose");
  SECTION("discovery on lo without peers") {}
  SECTION("unicast peer 127.0.0.1") { cfg.peers = {"127.0.0.1"}; }
  tr::Subscriber sub(cfg, tr::Topic::pose);
  tr::Publisher pub(cfg);
  CHECK(pub.warning().empty());
  CHECK_FALSE(pub.shared_memory());
  REQUIRE(wait_until_matched(pub, sub));
  check_pose_sequence(pub, sub, false);
}

TEST_CASE("pose published arrives as ROS 2 odometry", "[transport]") {
  const auto cfg = loopback_config("odometry");
  tr::Subscriber odometry(cfg, tr::Topic::odometry);
  tr::Subscriber pose(cfg, tr::Topic::pose);
  tr::Publisher pub(cfg);
  REQUIRE(wait_until_matched(pub, pose));
  tr::PoseSample drained;
  while (odometry.take(drained, milliseconds(300))) {
  }
  check_pose_sequence(pub, odometry, true);
}

TEST_CASE("odometry stamps before 1970 split into ROS sec and nanosec", "[transport]") {
  const auto cfg = loopback_config("odometry-stamp");
  tr::Subscriber odometry(cfg, tr::Topic::odometry);
  tr::Subscriber pose(cfg, tr::Topic::pose);
  tr::Publisher pub(cfg);
  REQUIRE(wait_until_matched(pub, pose));
  tr::PoseSample drained;
  while (odometry.take(drained, milliseconds(300))) {
  }
  tr::PoseSample sent = test_pose(3);
  sent.stamp_ns = -1'500'000'001;  // -2 s + 499999999 ns in ROS's representation
  pub.publish(sent);
  tr::PoseSample got;
  REQUIRE(odometry.take(got, milliseconds(5000)));
  CHECK(got.stamp_ns == sent.stamp_ns);
}

TEST_CASE("partitions keep publishers apart", "[transport]") {
  const auto cfg = loopback_config("partition-a");
  auto other = cfg;
  other.partition += "-other";
  tr::Subscriber mine(cfg, tr::Topic::pose);
  tr::Subscriber theirs(other, tr::Topic::pose);
  tr::Publisher pub(cfg);
  REQUIRE(wait_until_matched(pub, mine));
  pub.publish(test_pose(1));
  tr::PoseSample got;
  REQUIRE(mine.take(got, milliseconds(5000)));
  CHECK_FALSE(theirs.take(got, milliseconds(1000)));
}

TEST_CASE("status round trip and a late joiner gets the last status", "[transport]") {
  const auto cfg = loopback_config("status");
  tr::Subscriber early(cfg, tr::Topic::status);
  tr::Publisher pub(cfg);
  // Discovery: publish until the early subscriber hears one.
  tr::StatusSample got;
  bool matched = false;
  for (int i = 0; i < 200 && !matched; ++i) {
    pub.publish(test_status(1));
    matched = early.take(got, milliseconds(100));
  }
  REQUIRE(matched);
  const tr::StatusSample last = test_status(42);
  pub.publish(last);
  // The early one may see more copies of status 1 first.
  bool found = false;
  while (!found && early.take(got, milliseconds(5000))) found = got.stamp_ns == last.stamp_ns;
  REQUIRE(found);

  // Created after the last write, and nothing is written any more: TRANSIENT_LOCAL delivers it.
  tr::Subscriber late(cfg, tr::Topic::status);
  REQUIRE(late.take(got, milliseconds(20000)));
  CHECK(got.stamp_ns == last.stamp_ns);
  CHECK(got.uptime_s == last.uptime_s);
  CHECK(got.sweeps == last.sweeps);
  CHECK(got.sweeps_per_s == last.sweeps_per_s);
  CHECK(got.latency_p50_ms == last.latency_p50_ms);
  CHECK(got.latency_p99_ms == last.latency_p99_ms);
  REQUIRE(got.drops.size() == 2);
  CHECK(got.drops[0].reason == "queue_full");
  CHECK(got.drops[0].count == 42);
  CHECK(got.drops[1].reason == "bad_packet");
  CHECK(got.drops[1].count == 85);
  CHECK(got.sensor_model == last.sensor_model);
  CHECK(got.return_mode == last.return_mode);
  CHECK(got.rpm == last.rpm);
  CHECK(got.gps_state == last.gps_state);
  CHECK(got.satellites == last.satellites);
  CHECK(got.state == "running 42");
  CHECK(got.map_state == "not_saving");
  CHECK(got.map_unsaved_tiles == 126);
  CHECK(got.shared_memory);
  // Depth 1: only the last one is kept for late joiners.
  CHECK_FALSE(late.take(got, milliseconds(500)));
}

TEST_CASE("take on the wrong kind of topic is a logic error", "[transport]") {
  const auto cfg = loopback_config("wrong-take");
  tr::Subscriber status(cfg, tr::Topic::status);
  tr::Subscriber pose(cfg, tr::Topic::pose);
  tr::PoseSample p;
  tr::StatusSample s;
  CHECK_THROWS_AS(status.take(p, milliseconds(1)), std::logic_error);
  CHECK_THROWS_AS(pose.take(s, milliseconds(1)), std::logic_error);
}

TEST_CASE("odometry goes out as nav_msgs::msg::dds_::Odometry_ on rt/pceslam/odometry", "[transport]") {
  const auto cfg = loopback_config("typename");
  tr::Publisher pub(cfg);
  // A plain Cyclone participant on the same wire domain reads the DCPSPublication discovery
  // data, i.e. what a ROS 2 node on rmw_cyclonedds sees of our writers.
  RawDomain raw(cfg);
  auto types = raw.writer_types(6, std::chrono::seconds(20));
  CHECK(types["rt/pceslam/odometry"] == "nav_msgs::msg::dds_::Odometry_");
  CHECK(types["rt/pceslam/fix"] == "sensor_msgs::msg::dds_::NavSatFix_");
  CHECK(types["rt/tf"] == "tf2_msgs::msg::dds_::TFMessage_");
  CHECK(types["rt/tf_static"] == "tf2_msgs::msg::dds_::TFMessage_");
  CHECK(types["pceslam/pose"] == "pceslam::Pose");
  CHECK(types["pceslam/status"] == "pceslam::Status");
  // The map's writers exist only with a MapPublisher.
  CHECK(types.size() == 6);
}

TEST_CASE("the fused position goes out as sensor_msgs/NavSatFix on rt/pceslam/fix and reads back", "[transport]") {
  auto cfg = loopback_config("fix");
  cfg.child_frame_id = "base_link";
  tr::Subscriber sub(cfg, tr::Topic::fix);
  tr::Publisher pub(cfg);
  tr::FixSample sent;
  sent.stamp_ns = 1'780'308'021'194'958'920;
  sent.latitude_deg = 48.137614464;
  sent.longitude_deg = 11.577241454;
  sent.altitude_m = 523.132;
  sent.covariance = {1.8, 0.1, 0, 0.1, 1.7, 0, 0, 0, 7.2};
  sent.covariance_type = 1;
  sent.status = -1;  // int8 in ROS, an octet on the wire: the sign must survive
  sent.service = 9;
  tr::FixSample got;
  bool received = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (!received && std::chrono::steady_clock::now() < deadline) {  // VOLATILE: written until the reader matched
    pub.publish(sent);
    received = sub.take(got, milliseconds(100));
  }
  REQUIRE(received);
  CHECK(got.stamp_ns == sent.stamp_ns);
  CHECK(got.latitude_deg == sent.latitude_deg);
  CHECK(got.longitude_deg == sent.longitude_deg);
  CHECK(got.altitude_m == sent.altitude_m);
  CHECK(got.covariance == sent.covariance);
  CHECK(got.covariance_type == 1);
  CHECK(got.status == -1);
  CHECK(got.service == 9);
  tr::PoseSample p;
  CHECK_THROWS_AS(sub.take(p, milliseconds(1)), std::logic_error);
}

TEST_CASE("frames go out as tf2_msgs/TFMessage on rt/tf, and rt/tf_static reaches a late subscriber", "[transport]") {
  const auto cfg = loopback_config("tf");
  tr::Publisher pub(cfg);
  tr::TransformSample mount;
  mount.stamp_ns = 1'780'308'000'000'000'000;
  mount.frame_id = "base_link";
  mount.child_frame_id = "velodyne";
  mount.translation = {0.6, 0.2, 1.9};
  mount.rotation = {0.0087, -0.0131, 0.0174, 0.9997};
  pub.publish(mount, true);  // before any subscriber: TRANSIENT_LOCAL keeps it
  tr::Subscriber late(cfg, tr::Topic::tf_static);
  tr::TransformSample got;
  REQUIRE(late.take(got, milliseconds(20000)));
  CHECK(got.stamp_ns == mount.stamp_ns);
  CHECK(got.frame_id == "base_link");
  CHECK(got.child_frame_id == "velodyne");
  CHECK(got.translation == mount.translation);
  CHECK(got.rotation == mount.rotation);

  tr::Subscriber sub(cfg, tr::Topic::tf);
  tr::TransformSample pose = mount;
  pose.frame_id = "map";
  pose.child_frame_id = "base_link";
  pose.translation = {120.5, -3.25, 0.125};
  bool received = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (!received && std::chrono::steady_clock::now() < deadline) {  // VOLATILE: written until the reader matched
    pub.publish(pose, false);
    received = sub.take(got, milliseconds(100));
  }
  REQUIRE(received);
  CHECK(got.frame_id == "map");
  CHECK(got.child_frame_id == "base_link");
  CHECK(got.translation == pose.translation);
  tr::FixSample f;
  CHECK_THROWS_AS(sub.take(f, milliseconds(1)), std::logic_error);
}
