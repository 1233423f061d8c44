// IMU and wheel-speed datagrams (sensors/sensor_datagram.hpp, as `fleetmap
// play` sends them) -> the input queue. Their stamps are already in the
// robot's time base; the clock policy judges them. Malformed datagrams are
// counted and dropped.
//
// Thread safety: start() once, stop() from any thread.
#pragma once

#include <atomic>
#include <thread>

#include "tools/robot/input_counters.hpp"
#include "tools/robot/input_queue.hpp"
#include "tools/robot/sensor_clock.hpp"
#include "tools/robot/udp_socket.hpp"

namespace fleetmap::tools::robot {

class SensorDatagramReceiver {
 public:
  SensorDatagramReceiver(UdpSocket socket, SensorClock& clock, InputQueue& queue, InputCounters& counters);
  ~SensorDatagramReceiver();
  void start();
  void stop();

 private:
  void run();

  UdpSocket socket_;
  SensorClock& clock_;
  InputQueue& queue_;
  InputCounters& counters_;
  std::atomic<bool> stopping_{false};
  std::thread thread_;
};

}  // namespace fleetmap::tools::robot
