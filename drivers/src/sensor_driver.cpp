#include "pceslam/drivers/sensor_driver.hpp"

#include <vector>

namespace pceslam::drivers {

SensorDriver::SensorDriver(std::unique_ptr<PacketSource> source, const SensorDriverConfig& config)
    : source_(std::move(source)),
      config_(config),
      datagrams_(config.datagram_queue, config.policy),
      sweeps_(config.sweep_queue, config.policy),
      fixes_(config.fix_queue, OverflowPolicy::drop_newest) {
  assembler_ = std::jthread([this](std::stop_token st) { assemble(st); });
  grabber_ = std::jthread([this](std::stop_token st) { grab(st); });
}

SensorDriver::~SensorDriver() { stop(); }

void SensorDriver::stop() {
  source_->stop();
  grabber_.request_stop();
  assembler_.request_stop();
  if (grabber_.joinable()) grabber_.join();
  if (assembler_.joinable()) assembler_.join();
}

void SensorDriver::grab(std::stop_token stop) {
  if (config_.on_grabber_start) config_.on_grabber_start();
  std::vector<Datagram> batch(64);
  const auto publish = [this] {
    const std::lock_guard lock(stats_mutex_);
    source_stats_ = source_->stats();
  };
  auto next_publish = std::chrono::steady_clock::now();
  while (!stop.stop_requested() && !source_->at_end()) {
    const std::size_t n = source_->read(batch);
    for (std::size_t i = 0; i < n; ++i) datagrams_.push(batch[i], stop);
    // Source drops reach stats() within 100 ms, not only at the end (a live source never ends).
    if (const auto now = std::chrono::steady_clock::now(); now >= next_publish) {
      publish();
      next_publish = now + std::chrono::milliseconds(100);
    }
  }
  publish();
  grab_done_ = true;
}

void SensorDriver::assemble(std::stop_token stop) {
  if (config_.on_assembler_start) config_.on_assembler_start();
  SweepAssembler assembler(
      config_.assembler, [&](Sweep&& s) { sweeps_.push(s, stop); },
      [&](const GpsFix& f) { fixes_.push(f); });
  const auto publish = [&] {
    const std::lock_guard lock(stats_mutex_);
    stats_ = assembler.stats();
    stats_.drops.add(DropReason::queue_full, datagrams_.dropped() + sweeps_.dropped() + fixes_.dropped());
  };
  Datagram d;
  std::uint64_t seen_sweeps = 0;
  bool held = false;  // packets may be held in the reorder window
  // The counters reach stats() with every sweep and at least every 100 ms: drops of a stream
  // that never completes a sweep (all bad packets, a sensor that stopped) are seen too.
  auto next_publish = std::chrono::steady_clock::now();
  const auto publish_due = [&] {
    const auto now = std::chrono::steady_clock::now();
    if (now < next_publish) return;
    publish();
    next_publish = now + std::chrono::milliseconds(100);
  };
  while (!stop.stop_requested()) {
    publish_due();
    if (!datagrams_.pop_wait(d, std::chrono::milliseconds(50), stop)) {
      if (grab_done_ && datagrams_.size() == 0) break;
      // 50 ms without a datagram (the VLP-16 sends one every 1.3 ms): the sensor stopped or the
      // link dropped; what the reorder window holds can go, and the sweep it completes with it.
      if (held) {
        assembler.flush_pending();
        held = false;
        if (assembler.stats().sweeps != seen_sweeps) {
          seen_sweeps = assembler.stats().sweeps;
          publish();
        }
      }
      continue;
    }
    held = true;
    switch (d.stream) {
      case Stream::data: assembler.push_data(d.payload(), d.receive_ns); break;
      case Stream::position: assembler.push_position(d.payload(), d.receive_ns); break;
      case Stream::other: assembler.count_drop(DropReason::unknown_port); break;
    }
    if (assembler.stats().sweeps != seen_sweeps) {
      seen_sweeps = assembler.stats().sweeps;
      publish();
    }
  }
  assembler.finish();
  publish();
  finished_ = true;
}

DriverStats SensorDriver::stats() const {
  const std::lock_guard lock(stats_mutex_);
  DriverStats s = stats_;
  s.drops += source_stats_.drops;
  return s;
}

SourceStats SensorDriver::source_stats() const {
  const std::lock_guard lock(stats_mutex_);
  return source_stats_;
}

}  // namespace pceslam::drivers
