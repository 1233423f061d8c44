#include "tools/robot/sensor_datagram_receiver.hpp"

#include "sensors/sensor_datagram.hpp"

namespace fleetmap::tools::robot {

SensorDatagramReceiver::SensorDatagramReceiver(UdpSocket socket, SensorClock& clock, InputQueue& queue,
                                               InputCounters& counters)
    : socket_(std::move(socket)), clock_(clock), queue_(queue), counters_(counters) {}

SensorDatagramReceiver::~SensorDatagramReceiver() { stop(); }

void SensorDatagramReceiver::start() {
  thread_ = std::thread([this] { run(); });
}

void SensorDatagramReceiver::stop() {
  stopping_ = true;
  if (thread_.joinable()) thread_.join();
}

void SensorDatagramReceiver::run() {
  std::uint8_t buffer[sensors::kImuDatagramBytes + 1];
  while (!stopping_) {
    const long n = socket_.receive(buffer, sizeof buffer);
    if (n <= 0) continue;
    const SteadyTime arrival = std::chrono::steady_clock::now();
    ++counters_.sensor_datagrams;
    Result<sensors::SensorDatagram> decoded = sensors::decode_sensor_datagram(buffer, static_cast<std::size_t>(n));
    if (!decoded.ok()) {
      ++counters_.sensor_malformed;
      continue;
    }
    const bool imu = std::holds_alternative<ImuSample>(*decoded);
    const double stamp_s = imu ? std::get<ImuSample>(*decoded).stamp_s : std::get<WheelSpeed>(*decoded).stamp_s;
    const ClockVerdict verdict = clock_.check(imu ? SensorStreamId::kImu : SensorStreamId::kWheel, stamp_s, arrival);
    if (verdict == ClockVerdict::kStale || verdict == ClockVerdict::kOffset) {
      ++counters_.aux_clock_dropped;
      continue;
    }
    queue_.follow_timeline(clock_.reanchors());
    if (imu) {
      ++counters_.imu_samples;
      queue_.push_aux(std::get<ImuSample>(*decoded));
    } else {
      ++counters_.wheel_samples;
      queue_.push_aux(std::get<WheelSpeed>(*decoded));
    }
  }
}

}  // namespace fleetmap::tools::robot
