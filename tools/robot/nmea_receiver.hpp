// NMEA 0183 text -> GNSS fixes in the input queue: one UDP datagram (or one
// read of a serial device) is one burst (tools/robot/nmea_fix_assembler.hpp).
// Checksum errors, malformed and unsupported sentences and bytes outside
// any sentence are counted by the stream parser and dropped.
//
// Thread safety: start() once, stop() from any thread; counters() from any.
#pragma once

#include <atomic>
#include <mutex>
#include <string>
#include <thread>

#include "sensors/nmea.hpp"
#include "tools/robot/input_counters.hpp"
#include "tools/robot/input_queue.hpp"
#include "tools/robot/nmea_fix_assembler.hpp"
#include "tools/robot/sensor_clock.hpp"
#include "tools/robot/udp_socket.hpp"

namespace fleetmap::tools::robot {

class NmeaReceiver {
 public:
  // From UDP datagrams.
  NmeaReceiver(UdpSocket socket, const NmeaFixSettings& fixes, SensorClock& clock, InputQueue& queue,
               InputCounters& counters);
  // From a serial device or a file, read as it comes (a file ends at its end).
  NmeaReceiver(std::string device, const NmeaFixSettings& fixes, SensorClock& clock, InputQueue& queue,
               InputCounters& counters);
  ~NmeaReceiver();
  Status start();
  void stop();
  sensors::NmeaCounters counters() const;

 private:
  void run_udp();
  void run_device(int fd);
  void handle_burst(const char* bytes, std::size_t size, SteadyTime arrival);

  UdpSocket socket_;
  const std::string device_;
  NmeaFixAssembler assembler_;
  SensorClock& clock_;
  InputQueue& queue_;
  InputCounters& counters_;
  sensors::NmeaStreamParser parser_;
  std::vector<sensors::NmeaMessage> messages_;
  std::vector<GnssFix> fixes_;
  mutable std::mutex counters_mutex_;
  sensors::NmeaCounters parser_counters_;
  std::atomic<bool> stopping_{false};
  std::thread thread_;
};

}  // namespace fleetmap::tools::robot
