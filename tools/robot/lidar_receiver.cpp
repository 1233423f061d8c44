#include "tools/robot/lidar_receiver.hpp"

#include <cmath>
#include <memory>
#include <vector>

namespace fleetmap::tools::robot {

LidarReceiver::LidarReceiver(UdpSocket socket, const sensors::VelodyneSweepDecoderOptions& decoder, double epoch_unix_s,
                             SensorClock& clock, InputQueue& queue, InputCounters& counters)
    : socket_(std::move(socket)),
      decoder_options_(decoder),
      epoch_unix_s_(epoch_unix_s),
      clock_(clock),
      queue_(queue),
      counters_(counters) {}

LidarReceiver::~LidarReceiver() { stop(); }

void LidarReceiver::start() {
  thread_ = std::thread([this] { run(); });
}

void LidarReceiver::stop() {
  stopping_ = true;
  if (thread_.joinable()) thread_.join();
}

sensors::VelodyneDecodeCounters LidarReceiver::decode_counters() const {
  sensors::VelodyneDecodeCounters c;
  c.reordered_packets = reordered_.load();
  c.forced_cuts = forced_cuts_.load();
  return c;
}

void LidarReceiver::run() {
  auto decoder = std::make_unique<sensors::VelodyneSweepDecoder>(decoder_options_);
  bool first_packet = true, first_sweep = true, leading_sweep_complete = false;
  std::uint64_t timeline = 0;
  const double cut_centideg = decoder_options_.cut_azimuth_deg * 100.0;
  std::uint8_t buffer[sensors::kVelodyneDataPacketBytes + 1];
  sensors::VelodyneDataPacket packet;
  std::vector<LidarScan> completed;
  while (!stopping_) {
    const long n = socket_.receive(buffer, sizeof buffer);
    if (n <= 0) continue;
    const SteadyTime arrival = std::chrono::steady_clock::now();
    if (static_cast<std::size_t>(n) != sensors::kVelodyneDataPacketBytes) {
      ++counters_.lidar_wrong_size;
      continue;
    }
    if (!sensors::decode_velodyne_data_packet(buffer, static_cast<std::size_t>(n), packet).ok()) {
      ++counters_.lidar_corrupt;
      continue;
    }
    const double in_hour_s = packet.timestamp_us * 1e-6;
    // The hour's start first, so that the stamp keeps the packet's µs exactly.
    const double hour_start_s =
        nearest_period_start_unix_s(in_hour_s, 3600.0, epoch_unix_s_ + clock_.estimate_s(arrival)) - epoch_unix_s_;
    const double stamp_s = hour_start_s + in_hour_s;
    const ClockVerdict verdict = clock_.check(SensorStreamId::kLidar, stamp_s, arrival);
    if (verdict == ClockVerdict::kStale || verdict == ClockVerdict::kOffset) {
      ++counters_.lidar_clock_dropped;
      continue;
    }
    // Whichever stream moved the clock to a new timeline, the sweep in
    // hand is of the old one.
    if (const std::uint64_t r = clock_.reanchors(); r != timeline) {
      timeline = r;
      decoder = std::make_unique<sensors::VelodyneSweepDecoder>(decoder_options_);
      first_packet = first_sweep = true;
      queue_.follow_timeline(r);
    }
    if (first_packet) {
      // The first sweep is whole only when the stream starts at the cut (as import-pcap judges it).
      const double gap = std::fmod(packet.blocks[0].azimuth_centideg - cut_centideg + 36000.0, 36000.0);
      leading_sweep_complete = gap < 100.0;
    }
    completed.clear();
    const Status added = decoder->add(packet, hour_start_s, completed);
    if (!added.ok()) {
      ++counters_.lidar_wrong_model;
      continue;
    }
    first_packet = false;
    ++counters_.lidar_packets;
    reordered_ = decoder->counters().reordered_packets;
    forced_cuts_ = decoder->counters().forced_cuts;
    for (LidarScan& scan : completed) {
      if (first_sweep) {
        first_sweep = false;
        if (!leading_sweep_complete) {
          ++counters_.partial_sweeps;
          continue;
        }
      }
      ++counters_.sweeps;
      queue_.push_sweep(TimedSweep{std::move(scan), arrival});
    }
  }
}

}  // namespace fleetmap::tools::robot
