// Velodyne data packets on UDP -> complete sweeps in the input queue, with
// the decoder `dataset import-pcap` uses (sensors/velodyne_sweep_decoder.hpp)
// and the same rule for the first sweep: it is dropped unless the first
// packet starts at the cut azimuth. The packet's µs-past-the-hour stamp is
// placed on the hour nearest the robot's sensor time, then judged by the
// clock policy; a re-anchored clock restarts the decoder.
//
// Thread safety: start() once, stop() from any thread.
#pragma once

#include <atomic>
#include <thread>

#include "sensors/velodyne_sweep_decoder.hpp"
#include "tools/robot/input_counters.hpp"
#include "tools/robot/input_queue.hpp"
#include "tools/robot/sensor_clock.hpp"
#include "tools/robot/udp_socket.hpp"

namespace fleetmap::tools::robot {

class LidarReceiver {
 public:
  LidarReceiver(UdpSocket socket, const sensors::VelodyneSweepDecoderOptions& decoder, double epoch_unix_s,
                SensorClock& clock, InputQueue& queue, InputCounters& counters);
  ~LidarReceiver();
  void start();
  void stop();
  // The decoder's own counters (reordered packets, forced cuts), as of the last packet.
  sensors::VelodyneDecodeCounters decode_counters() const;

 private:
  void run();

  UdpSocket socket_;
  const sensors::VelodyneSweepDecoderOptions decoder_options_;
  const double epoch_unix_s_;
  SensorClock& clock_;
  InputQueue& queue_;
  InputCounters& counters_;
  std::atomic<bool> stopping_{false};
  std::atomic<std::uint64_t> reordered_{0}, forced_cuts_{0};
  std::thread thread_;
};

}  // namespace fleetmap::tools::robot
