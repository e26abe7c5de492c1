// Publisher: one participant, six writers. A pose goes out twice: pceslam/pose (fixed-size,
// shared memory where possible) and rt/pceslam/odometry (ROS 2 nav_msgs/Odometry); the fused
// position on the Earth on rt/pceslam/fix (ROS 2 sensor_msgs/NavSatFix), the frames on rt/tf
// and rt/tf_static (tf2_msgs/TFMessage).
#include <stdexcept>

#include "convert.hpp"
#include "participant.hpp"
#include "pceslam/transport/dds.hpp"

namespace pceslam::transport {

struct Publisher::Impl {
  explicit Impl(const DdsConfig& cfg) : frames(cfg), participant(cfg) {
    const dds_entity_t publisher = participant.create_publisher();
    pose = participant.create_writer(publisher, Topic::pose, pceslam_Pose_desc);
    odometry = participant.create_writer(publisher, Topic::odometry, nav_msgs_msg_dds__Odometry__desc);
    status = participant.create_writer(publisher, Topic::status, pceslam_Status_desc);
    fix = participant.create_writer(publisher, Topic::fix, sensor_msgs_msg_dds__NavSatFix__desc);
    tf = participant.create_writer(publisher, Topic::tf, tf2_msgs_msg_dds__TFMessage__desc);
    tf_static = participant.create_writer(publisher, Topic::tf_static, tf2_msgs_msg_dds__TFMessage__desc);
    shared_memory = participant.shm_configured() && dds_is_shared_memory_available(pose);
    if (participant.shm_configured() && !shared_memory)
      participant.warn("shared memory is configured and RouDi runs, but Cyclone DDS does not use it for pceslam/pose.");
  }

  DdsConfig frames;  ///< frame_id and child_frame_id for odometry
  detail::Participant participant;
  dds_entity_t pose = 0, odometry = 0, status = 0, fix = 0, tf = 0, tf_static = 0;
  bool shared_memory = false;
  detail::StatusMsg status_msg;  ///< kept: its drop array is reused from one status to the next
};

Publisher::Publisher(const DdsConfig& cfg) : impl_(std::make_unique<Impl>(cfg)) {}
Publisher::~Publisher() = default;

void Publisher::publish(const PoseSample& pose) {
  const pceslam_Pose pose_msg = detail::to_pose_msg(pose);
  detail::check(dds_write(impl_->pose, &pose_msg), "cannot write pceslam/pose");
  const nav_msgs_msg_dds__Odometry_ odometry_msg = detail::to_odometry_msg(pose, impl_->frames);
  detail::check(dds_write(impl_->odometry, &odometry_msg), "cannot write rt/pceslam/odometry");
}

void Publisher::publish(const StatusSample& status) {
  detail::to_status_msg(status, impl_->status_msg);
  detail::check(dds_write(impl_->status, &impl_->status_msg.msg), "cannot write pceslam/status");
}

void Publisher::publish(const FixSample& fix) {
  const sensor_msgs_msg_dds__NavSatFix_ msg = detail::to_fix_msg(fix, impl_->frames.child_frame_id);
  detail::check(dds_write(impl_->fix, &msg), "cannot write rt/pceslam/fix");
}

void Publisher::publish(const TransformSample& transform, bool fixed) {
  geometry_msgs_msg_dds__TransformStamped_ storage{};
  const tf2_msgs_msg_dds__TFMessage_ msg = detail::to_tf_msg(transform, storage);
  detail::check(dds_write(fixed ? impl_->tf_static : impl_->tf, &msg), fixed ? "cannot write rt/tf_static" : "cannot write rt/tf");
}

bool Publisher::shared_memory() const noexcept { return impl_->shared_memory; }
const std::string& Publisher::warning() const noexcept { return impl_->participant.warning(); }

}  // namespace pceslam::transport
