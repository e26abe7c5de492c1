#include "pceslam/drivers/sweep_assembler.hpp"

#include <algorithm>
#include <cmath>
#include <type_traits>

#include "pceslam/drivers/position_packet.hpp"

namespace pceslam::drivers {
namespace {

constexpr std::size_t kMaxUnresolved = 64;  ///< packets held while the model is not known
constexpr std::int64_t kNsPerDay = 86'400'000'000'000LL;

/// The model whose packet period (or a small multiple, for lost packets) fits `step_us`.
std::optional<SensorModel> model_from_period(double step_us, ReturnMode mode) {
  std::optional<SensorModel> best;
  double best_k = 1e9;
  for (SensorModel m : {SensorModel::vlp16, SensorModel::hdl32e}) {
    const double period = laser_table(m).packet_period_us(mode);
    for (int k = 1; k <= 3; ++k) {
      if (std::abs(step_us - period * k) < 0.02 * period && k < best_k) {
        best = m;
        best_k = k;
      }
    }
  }
  return best;
}

}  // namespace

SweepAssembler::SweepAssembler(const AssemblerConfig& config, SweepSink on_sweep, FixSink on_fix)
    : config_(config), on_sweep_(std::move(on_sweep)), on_fix_(std::move(on_fix)) {
  double cut = std::fmod(config.cut_azimuth_deg, 360.0);
  if (cut < 0) cut += 360.0;
  cut_cdeg_ = static_cast<std::uint16_t>(std::lround(cut * 100.0) % kAzimuthLimit);
  if (config_.model) {
    decoder_.emplace(*config_.model, config_.decoder);
    stats_.model = config_.model;
  }
}

bool SweepAssembler::accept_stamp(std::int64_t t_ns) {
  const auto max_jump = static_cast<std::int64_t>(config_.max_time_jump_s * 1e9);
  if (!newest_seen_ns_ || std::llabs(t_ns - *newest_seen_ns_) <= max_jump) {
    jump_candidate_ns_.reset();
    jump_count_ = 0;
    return true;
  }
  // Far from the stream: a corrupt stamp, or the sensor clock really jumped (restart, new
  // GPS hour). Believe it only when enough consecutive packets agree.
  if (jump_candidate_ns_ && t_ns >= *jump_candidate_ns_ && t_ns - *jump_candidate_ns_ < 100'000'000) {
    ++jump_count_;
  } else {
    jump_count_ = 1;
  }
  jump_candidate_ns_ = t_ns;
  if (jump_count_ < config_.jump_confirmations) return false;
  // Confirmed: hand on what is held, end the sweep, and follow the new clock.
  while (!pending_.empty()) emit_oldest();
  if (sweep_open_) close_sweep(last_emitted_ns_.value_or(current_.start_ns), true);
  newest_seen_ns_.reset();
  last_emitted_ns_.reset();
  last_azimuth_.reset();
  recent_count_ = 0;
  jump_candidate_ns_.reset();
  jump_count_ = 0;
  ++stats_.time_jumps;
  return true;
}

void SweepAssembler::push_data(Bytes payload, std::int64_t receive_ns) {
  last_receive_ns_ = receive_ns;
  auto parsed = parse_data_packet(payload);
  if (!parsed) {
    stats_.drops.add(parsed.error());
    return;
  }
  const DataPacketHeader& h = parsed.value();
  const std::int64_t t = clock_.resolve(h.stamp_us, receive_ns);
  if (!accept_stamp(t)) {
    stats_.drops.add(DropReason::bad_timestamp);
    return;
  }
  // Duplicates (held in the window, or recently handed on) and late arrivals.
  const auto drop_duplicate = [this] {
    ++stats_.duplicates;
    ++current_.stats.duplicates;
    stats_.drops.add(DropReason::duplicate);
  };
  if (std::any_of(pending_.begin(), pending_.end(), [t](const Pending& q) { return q.stamp_ns == t; })) {
    drop_duplicate();
    return;
  }
  if (last_emitted_ns_ && t <= *last_emitted_ns_) {
    const std::size_t n = std::min(recent_count_, recent_.size());
    const bool seen = std::find(recent_.begin(), recent_.begin() + static_cast<std::ptrdiff_t>(n), t) !=
                      recent_.begin() + static_cast<std::ptrdiff_t>(n);
    if (seen) {
      drop_duplicate();
    } else {
      ++stats_.late;
      ++current_.stats.late;
      stats_.drops.add(DropReason::late);
    }
    return;
  }
  clock_.accept(t);
  ++stats_.data_packets;
  if (newest_seen_ns_ && t < *newest_seen_ns_) {
    ++stats_.out_of_order;
    ++current_.stats.out_of_order;
  }
  if (!newest_seen_ns_ || t > *newest_seen_ns_) newest_seen_ns_ = t;
  if (stats_.data_packets == 1) stats_.product_byte = h.product_byte;

  // Usually the newest: appended; a reordered one goes back to its place.
  auto at = pending_.end();
  if (!pending_.empty() && t < pending_.back().stamp_ns) {
    at = std::upper_bound(pending_.begin(), pending_.end(), t,
                          [](std::int64_t v, const Pending& q) { return v < q.stamp_ns; });
  }
  Pending& p = *pending_.emplace(at);
  std::copy(payload.begin(), payload.end(), p.bytes.begin());
  p.header = h;
  p.stamp_ns = t;

  if (!decoder_ && !resolve_model()) {
    if (pending_.size() > kMaxUnresolved) {
      pending_.pop_front();
      stats_.drops.add(DropReason::model_unresolved);
    }
    return;
  }
  while (pending_.size() > config_.reorder_window) emit_oldest();
}

bool SweepAssembler::resolve_model() {
  const std::uint8_t product = pending_.front().header.product_byte;
  const ReturnMode mode = pending_.front().header.return_mode;
  std::optional<SensorModel> model;
  const auto named = model_from_product(product);
  if (named && *named != SensorModel::hdl32e) {
    model = named;  // 0x22 and 0x24 are unambiguous
  } else {
    // 0x21: HDL-32E, or a VLP-16 with early firmware. The packet period tells them apart.
    for (std::size_t i = 1; i < pending_.size() && !model; ++i) {
      const double step_us = static_cast<double>(pending_[i].stamp_ns - pending_[i - 1].stamp_ns) / 1e3;
      model = model_from_period(step_us, mode);
    }
    if (!model && pending_.size() >= kMaxUnresolved && named) model = named;
  }
  if (!model) return false;
  decoder_.emplace(*model, config_.decoder);
  stats_.model = model;
  return true;
}

void SweepAssembler::update_rpm_estimate(const DataPacketHeader& h) {
  const std::size_t last = h.return_mode == ReturnMode::dual ? kBlocksPerPacket - 2 : kBlocksPerPacket - 1;
  const int d = (static_cast<int>(h.azimuth_cdeg[last]) - static_cast<int>(h.azimuth_cdeg[0]) +
                 static_cast<int>(kAzimuthLimit)) % static_cast<int>(kAzimuthLimit);
  const double dt_s = static_cast<double>(decoder_->block_offset_ns(h.return_mode, last)) * 1e-9;
  if (d <= 0 || dt_s <= 0.0) return;
  const double rpm = static_cast<double>(d) / 36000.0 / dt_s * 60.0;
  if (rpm < 100.0 || rpm > 2000.0) return;  // not a rotation the sensor makes: a corrupt azimuth
  rpm_estimate_ = rpm_estimate_ == 0.0 ? rpm : 0.9 * rpm_estimate_ + 0.1 * rpm;
}

void SweepAssembler::rebase(std::int64_t shift_ns) {
  ++stats_.time_rebases;
  for (auto* t : {&newest_seen_ns_, &last_emitted_ns_, &jump_candidate_ns_}) {
    if (*t) **t += shift_ns;
  }
  for (auto& q : pending_) q.stamp_ns += shift_ns;
  for (auto& r : recent_) r += shift_ns;
  if (sweep_open_) {
    current_.start_ns += shift_ns;
    for (auto& p : current_.points) p.stamp_ns += shift_ns;
  }
}

void SweepAssembler::flush_pending() {
  while (!pending_.empty()) emit_oldest();
}

void SweepAssembler::emit_oldest() {
  if (pending_.empty()) return;
  const std::int64_t t = pending_.front().stamp_ns;
  if (decoder_) {
    process(pending_.front());
  } else {
    stats_.drops.add(DropReason::model_unresolved);
  }
  pending_.pop_front();
  recent_[recent_count_ % recent_.size()] = t;
  ++recent_count_;
  last_emitted_ns_ = t;
}

bool crosses_azimuth(std::uint16_t from_cdeg, std::uint16_t to_cdeg, std::uint16_t cut_cdeg) noexcept {
  const int lim = static_cast<int>(kAzimuthLimit);
  const int step = (static_cast<int>(to_cdeg) - static_cast<int>(from_cdeg) + lim) % lim;
  const int to_cut = (static_cast<int>(cut_cdeg) - static_cast<int>(from_cdeg) + lim) % lim;
  return to_cut > 0 && to_cut <= step;
}

void SweepAssembler::start_sweep(std::int64_t start_ns, bool partial) {
  const SweepStats before = current_.stats;  // counted while no sweep was open
  current_ = Sweep{};
  current_.stats = before;
  current_.index = next_index_++;
  current_.start_ns = start_ns;
  current_.partial = partial;
  current_.model = decoder_->model();
  current_.return_mode = mode_.value_or(ReturnMode::strongest);
  current_.points.reserve(mode_ == ReturnMode::dual ? 60000 : 32000);
  sweep_open_ = true;
}

void SweepAssembler::close_sweep(std::int64_t end_ns, bool partial) {
  if (!sweep_open_) return;
  sweep_open_ = false;
  Sweep s = std::move(current_);
  current_ = Sweep{};
  s.end_ns = end_ns;
  s.completed_receive_ns = last_receive_ns_;
  s.partial = s.partial || partial;
  const double duration_ns = static_cast<double>(end_ns - s.start_ns);
  const double period_ns = decoder_->table().packet_period_us(s.return_mode) * 1e3;
  s.stats.expected_packets = duration_ns > 0 ? duration_ns / period_ns : 0.0;
  s.rpm = (!s.partial && duration_ns > 0) ? 60e9 / duration_ns : rpm_estimate_;
  if (s.partial) {
    ++stats_.partial_sweeps;
    if (!config_.emit_partial) {
      stats_.drops.add(DropReason::partial_sweep);
      return;
    }
  } else {
    ++stats_.sweeps;
    stats_.rpm = s.rpm;
  }
  stats_.points += s.points.size();
  if (on_sweep_) on_sweep_(std::move(s));
}

void SweepAssembler::process(const Pending& p) {
  const DataPacketHeader& h = p.header;
  const Bytes bytes(p.bytes.data(), p.bytes.size());
  if (mode_ != h.return_mode) {
    // A change of return mode changes the packet layout: end the sweep there.
    if (sweep_open_ && mode_) close_sweep(p.stamp_ns, true);
    mode_ = h.return_mode;
    stats_.return_mode = mode_;
  }
  update_rpm_estimate(h);
  const double period_ns = decoder_->table().packet_period_us(h.return_mode) * 1e3;
  if (last_emitted_ns_) {
    const auto dt_ns = static_cast<double>(p.stamp_ns - *last_emitted_ns_);
    const auto slots = std::llround(dt_ns / period_ns);
    if (slots >= 2) {
      ++stats_.gaps;
      stats_.missing_packets += static_cast<std::uint64_t>(slots - 1);
      ++current_.stats.gaps;
      current_.stats.missing_packets += static_cast<std::uint64_t>(slots - 1);
    }
    // More than half a rotation lost: the sweep cannot be whole, nor can the cut be trusted.
    const double rotation_ns = rpm_estimate_ > 0 ? 60e9 / rpm_estimate_ : 0.2e9;
    if (dt_ns > 0.5 * rotation_ns && sweep_open_) {
      close_sweep(*last_emitted_ns_ + static_cast<std::int64_t>(period_ns), true);
      last_azimuth_.reset();
    }
  }
  if (!sweep_open_) start_sweep(p.stamp_ns, true);

  const std::size_t step = h.return_mode == ReturnMode::dual ? 2 : 1;
  std::size_t begin = 0;
  for (std::size_t b = 0; b < kBlocksPerPacket; b += step) {
    const std::uint16_t az = h.azimuth_cdeg[b];
    if (last_azimuth_ && crosses_azimuth(*last_azimuth_, az, cut_cdeg_)) {
      decoder_->decode(h, bytes, p.stamp_ns, begin, b, current_.points, stats_.drops);
      const std::int64_t cut_ns = p.stamp_ns + decoder_->block_offset_ns(h.return_mode, b);
      close_sweep(cut_ns, false);
      start_sweep(cut_ns, false);
      begin = b;
    }
    last_azimuth_ = az;
    if (b == 0) ++current_.stats.packets;
  }
  decoder_->decode(h, bytes, p.stamp_ns, begin, kBlocksPerPacket, current_.points, stats_.drops);
}

void SweepAssembler::push_position(Bytes payload, std::int64_t receive_ns) {
  auto parsed = parse_position_packet(payload);
  if (!parsed) {
    stats_.drops.add(parsed.error());
    return;
  }
  const PositionPacket& pos = parsed.value();
  ++stats_.position_packets;
  stats_.pps = pos.pps;
  auto sentence = parse_nmea(pos.nmea);
  if (!sentence) {
    stats_.drops.add(sentence.error());
    return;
  }
  GpsFix fix;
  fix.pps = pos.pps;
  bool valid = false;
  std::optional<std::int64_t> utc;
  if (const auto* rmc = std::get_if<RmcSentence>(&sentence.value())) {
    ++stats_.rmc_sentences;
    valid = rmc->valid;
    fix.sentence = NmeaType::rmc;
    fix.latitude_deg = rmc->latitude_deg.value_or(0.0);
    fix.longitude_deg = rmc->longitude_deg.value_or(0.0);
    fix.speed_mps = rmc->speed_mps;
    fix.course_deg = rmc->course_deg;
    fix.quality = FixQuality::gps;
    utc = rmc->utc_ns;
    if (valid && utc) {
      // Live, the clock was read against the host's hour until now; GPS may put it in another
      // (a host clock off by hours, or days). Not a jump of the sensor: rebase what is held.
      const std::int64_t before = clock_.resolve(pos.stamp_us, receive_ns);
      clock_.anchor_gps(pos.stamp_us, *utc);
      const std::int64_t shift = clock_.resolve(pos.stamp_us, receive_ns) - before;
      if (shift != 0 && newest_seen_ns_) rebase(shift);
      stats_.gps_time = true;
    }
  } else {
    const auto& gga = std::get<GgaSentence>(sentence.value());
    ++stats_.gga_sentences;
    valid = gga.quality != FixQuality::invalid;
    fix.sentence = NmeaType::gga;
    fix.latitude_deg = gga.latitude_deg.value_or(0.0);
    fix.longitude_deg = gga.longitude_deg.value_or(0.0);
    fix.altitude_m = gga.ellipsoid_height_m();
    fix.hdop = gga.hdop;
    fix.satellites = gga.satellites;
    fix.quality = gga.quality;
    if (gga.time_of_day_ns) {
      // GGA has no date: take the day that puts the time nearest the sensor clock.
      const std::int64_t ref = clock_.resolve(pos.stamp_us, receive_ns);
      std::int64_t day = ref / kNsPerDay;
      std::int64_t best = day * kNsPerDay + *gga.time_of_day_ns;
      for (std::int64_t d : {day - 1, day + 1}) {
        const std::int64_t c = d * kNsPerDay + *gga.time_of_day_ns;
        if (std::llabs(c - ref) < std::llabs(best - ref)) best = c;
      }
      utc = best;
    }
  }
  fix.stamp_ns = clock_.resolve(pos.stamp_us, receive_ns);
  fix.utc_ns = utc;
  if (!valid) return;
  ++stats_.valid_fixes;
  if (on_fix_) on_fix_(fix);
}

void SweepAssembler::finish() {
  if (!decoder_ && !pending_.empty()) {
    // Too few packets to time them: trust the product byte.
    if (const auto named = model_from_product(pending_.front().header.product_byte)) {
      decoder_.emplace(*named, config_.decoder);
      stats_.model = named;
    }
  }
  while (!pending_.empty()) emit_oldest();
  if (sweep_open_ && last_emitted_ns_) {
    const double period_ns = decoder_->table().packet_period_us(current_.return_mode) * 1e3;
    close_sweep(*last_emitted_ns_ + static_cast<std::int64_t>(period_ns), true);
  }
}

}  // namespace pceslam::drivers
