#include "sensors/velodyne_sweep_decoder.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace fleetmap::sensors {

namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

// Clockwise distance from `from` to `to`, centidegrees in [0, 36000).
int clockwise_gap(int from, int to) { return ((to - from) % 36000 + 36000) % 36000; }

// The return the selection asks for, in a single-return packet: false when absent.
Status check_selection(VelodyneReturnSelection sel, std::uint8_t mode) {
  const auto m = static_cast<VelodyneReturnMode>(mode);
  if (m == VelodyneReturnMode::kDual || sel == VelodyneReturnSelection::kAuto) return Status::Ok();
  if ((sel == VelodyneReturnSelection::kStrongest && m == VelodyneReturnMode::kStrongest) ||
      (sel == VelodyneReturnSelection::kLast && m == VelodyneReturnMode::kLast))
    return Status::Ok();
  return FailedPrecondition(std::string("velodyne: the capture holds only ") +
                            (m == VelodyneReturnMode::kStrongest ? "strongest" : "last") +
                            " returns; the asked return is not in it");
}

}  // namespace

VelodyneSweepDecoder::VelodyneSweepDecoder(const VelodyneSweepDecoderOptions& options)
    : options_(options), spec_(velodyne_spec(options.model)) {
  for (int l = 0; l < spec_.lasers; ++l) {
    cos_el_[l] = std::cos(spec_.elevation_deg[static_cast<std::size_t>(l)] * kDegToRad);
    sin_el_[l] = std::sin(spec_.elevation_deg[static_cast<std::size_t>(l)] * kDegToRad);
  }
}

Status VelodyneSweepDecoder::add(const VelodyneDataPacket& packet, double hour_start_s,
                                 std::vector<LidarScan>& completed) {
  if (packet.product_id != 0 && packet.product_id != spec_.product_id && options_.model_overrides_product_id) {
    ++counters_.other_product_id;
  } else if (packet.product_id != 0 && packet.product_id != spec_.product_id) {
    const auto other = velodyne_model_from_product_id(packet.product_id);
    return InvalidArgument(std::string("velodyne: packet product ID ") + std::to_string(packet.product_id) + " (" +
                           (other ? velodyne_spec(*other).name : "unknown model") + ") but the model is " + spec_.name);
  }
  FLEETMAP_RETURN_IF_ERROR(check_selection(options_.returns, packet.return_mode));
  const double packet_time_s = hour_start_s + packet.timestamp_us * 1e-6;
  if (!(packet_time_s > last_packet_time_s_)) {
    ++counters_.reordered_packets;
    return Status::Ok();
  }
  last_packet_time_s_ = packet_time_s;
  ++counters_.packets;

  const bool dual = packet.return_mode == static_cast<std::uint8_t>(VelodyneReturnMode::kDual);
  const int step = dual ? 2 : 1;  // blocks per firing
  const double block_period_us = spec_.block_period_us();
  // Rotation over one firing: the packet's mean step (constant speed over a
  // packet, manuals §9.5), from its first and last block's azimuths, so the
  // 0.01 deg rounding of one azimuth is spread over all the packet's steps
  // instead of entering each step.
  const int firings = kVelodyneBlocksPerPacket / step;
  const double gap = clockwise_gap(packet.blocks[0].azimuth_centideg,
                                   packet.blocks[static_cast<std::size_t>((firings - 1) * step)].azimuth_centideg) /
                     static_cast<double>(firings - 1);
  for (int b = 0; b < kVelodyneBlocksPerPacket; b += step) {
    const VelodyneBlock& block = packet.blocks[static_cast<std::size_t>(b)];
    const int az = block.azimuth_centideg;

    const double t_block0_s = packet_time_s + velodyne_firing_offset_us(spec_, b, 0, dual) * 1e-6;
    if (previous_block_azimuth_ >= 0) {
      const int cut = static_cast<int>(std::lround(options_.cut_azimuth_deg * 100.0)) % 36000;
      const bool crossed = clockwise_gap(cut, az) < clockwise_gap(cut, previous_block_azimuth_);
      const bool too_long = current_started_ && t_block0_s - current_.stamp_s > options_.max_sweep_duration_s;
      if (too_long && !crossed) ++counters_.forced_cuts;
      if (crossed || too_long) close_sweep(completed);
    }
    if (previous_block_azimuth_ >= 0) {
      // Small steps only: a gap in the capture says nothing about the speed.
      const int step_centideg = clockwise_gap(previous_block_azimuth_, az);
      const double dt = t_block0_s - previous_block_time_s_;
      if (step_centideg < 1000 && dt > 0.0 && dt < 0.01) {
        rotation_deg_ += step_centideg * 0.01;
        rotation_time_s_ += dt;
      }
    }
    previous_block_azimuth_ = az;
    previous_block_time_s_ = t_block0_s;

    for (int c = 0; c < kVelodyneChannelsPerBlock; ++c) {
      const double offset_us = velodyne_firing_offset_us(spec_, b, c, dual);
      const double fraction = (offset_us - velodyne_firing_offset_us(spec_, b, 0, dual)) / block_period_us;
      const double azimuth_deg = az * 0.01 + gap * 0.01 * fraction;
      const double t_s = packet_time_s + offset_us * 1e-6;
      const auto ci = static_cast<std::size_t>(c);
      if (!dual) {
        add_point(t_s, azimuth_deg, c, block.distance[ci], block.intensity[ci]);
        continue;
      }
      const VelodyneBlock& second = packet.blocks[static_cast<std::size_t>(b + 1)];
      const std::uint16_t d_last = block.distance[ci], d_second = second.distance[ci];
      const std::uint8_t i_last = block.intensity[ci], i_second = second.intensity[ci];
      switch (options_.returns) {
        case VelodyneReturnSelection::kLast: add_point(t_s, azimuth_deg, c, d_last, i_last); break;
        case VelodyneReturnSelection::kDual:
          add_point(t_s, azimuth_deg, c, d_last, i_last);
          if (d_second == d_last && i_second == i_last) {
            if (d_second != 0) ++counters_.dual_duplicates;
          } else {
            add_point(t_s, azimuth_deg, c, d_second, i_second);
          }
          break;
        case VelodyneReturnSelection::kAuto:
        case VelodyneReturnSelection::kStrongest:
          // The brighter of the pair is the strongest (see the header).
          if (d_second != 0 && (d_last == 0 || i_second > i_last))
            add_point(t_s, azimuth_deg, c, d_second, i_second);
          else
            add_point(t_s, azimuth_deg, c, d_last, i_last);
          break;
      }
    }
  }
  return Status::Ok();
}

void VelodyneSweepDecoder::add_point(double t_s, double azimuth_deg, int channel, std::uint16_t distance,
                                     std::uint8_t intensity) {
  if (distance == 0) {
    ++counters_.no_return;
    return;
  }
  const double r = distance * spec_.distance_step_m;
  if (r < options_.min_range_m || r > options_.max_range_m) {
    ++counters_.out_of_range;
    return;
  }
  const int laser = velodyne_laser_of_channel(spec_, channel);
  const auto li = static_cast<std::size_t>(laser);
  const double az = (azimuth_deg + spec_.azimuth_offset_deg[li]) * kDegToRad;
  if (!current_started_) {
    current_started_ = true;
    current_.stamp_s = t_s;
    current_.points.clear();
  }
  LidarPoint p;
  const double horizontal = r * cos_el_[li];
  p.x_m = static_cast<float>(horizontal * std::cos(az));
  p.y_m = static_cast<float>(-horizontal * std::sin(az));
  p.z_m = static_cast<float>(r * sin_el_[li]);
  p.intensity = static_cast<float>(intensity);
  p.ring = spec_.ring[li];
  p.time_offset_s = static_cast<float>(std::max(0.0, t_s - current_.stamp_s));
  current_.points.push_back(p);
  ++counters_.points;
}

void VelodyneSweepDecoder::close_sweep(std::vector<LidarScan>& completed) {
  if (!current_started_) return;
  completed.push_back(std::move(current_));
  current_ = LidarScan{};
  current_started_ = false;
  ++counters_.sweeps;
}

bool VelodyneSweepDecoder::flush(LidarScan& out) {
  if (!current_started_ || current_.points.empty()) return false;
  out = std::move(current_);
  current_ = LidarScan{};
  current_started_ = false;
  ++counters_.sweeps;
  return true;
}

}  // namespace fleetmap::sensors
