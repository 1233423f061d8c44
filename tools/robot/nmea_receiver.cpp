#include "tools/robot/nmea_receiver.hpp"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace fleetmap::tools::robot {

namespace {
constexpr std::size_t kMaxBurstBytes = 4096;
}  // namespace

NmeaReceiver::NmeaReceiver(UdpSocket socket, const NmeaFixSettings& fixes, SensorClock& clock, InputQueue& queue,
                           InputCounters& counters)
    : socket_(std::move(socket)), assembler_(fixes), clock_(clock), queue_(queue), counters_(counters) {}

NmeaReceiver::NmeaReceiver(std::string device, const NmeaFixSettings& fixes, SensorClock& clock, InputQueue& queue,
                           InputCounters& counters)
    : device_(std::move(device)), assembler_(fixes), clock_(clock), queue_(queue), counters_(counters) {}

NmeaReceiver::~NmeaReceiver() { stop(); }

Status NmeaReceiver::start() {
  if (device_.empty()) {
    thread_ = std::thread([this] { run_udp(); });
    return Status::Ok();
  }
  const int fd = ::open(device_.c_str(), O_RDONLY | O_NOCTTY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) return NotFound("cannot open NMEA device " + device_ + ": " + std::strerror(errno));
  thread_ = std::thread([this, fd] { run_device(fd); });
  return Status::Ok();
}

void NmeaReceiver::stop() {
  stopping_ = true;
  if (thread_.joinable()) thread_.join();
}

sensors::NmeaCounters NmeaReceiver::counters() const {
  std::lock_guard<std::mutex> lock(counters_mutex_);
  return parser_counters_;
}

void NmeaReceiver::handle_burst(const char* bytes, std::size_t size, SteadyTime arrival) {
  messages_.clear();
  parser_.feed(std::string_view(bytes, size), messages_);
  {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    parser_counters_ = parser_.counters();
  }
  const double sensor_time_s = clock_.estimate_s(arrival);
  fixes_.clear();
  for (const sensors::NmeaMessage& m : messages_) assembler_.add(m, sensor_time_s, fixes_);
  if (std::optional<GnssFix> last = assembler_.end_burst()) fixes_.push_back(*last);
  for (const GnssFix& fix : fixes_) {
    const ClockVerdict verdict = clock_.check(SensorStreamId::kGnss, fix.stamp_s, arrival);
    if (verdict == ClockVerdict::kStale || verdict == ClockVerdict::kOffset) {
      ++counters_.aux_clock_dropped;
      continue;
    }
    ++counters_.nmea_fixes;
    queue_.follow_timeline(clock_.reanchors());
    queue_.push_aux(fix);
  }
}

void NmeaReceiver::run_udp() {
  std::uint8_t buffer[kMaxBurstBytes + 1];
  while (!stopping_) {
    const long n = socket_.receive(buffer, kMaxBurstBytes);
    if (n <= 0) continue;
    const SteadyTime arrival = std::chrono::steady_clock::now();
    ++counters_.nmea_datagrams;
    if (static_cast<std::size_t>(n) > kMaxBurstBytes) {
      ++counters_.oversized;
      continue;
    }
    handle_burst(reinterpret_cast<const char*>(buffer), static_cast<std::size_t>(n), arrival);
  }
}

void NmeaReceiver::run_device(int fd) {
  char buffer[kMaxBurstBytes];
  while (!stopping_) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n == 0) break;  // end of a file (a serial line never ends)
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) continue;
      break;
    }
    ++counters_.nmea_datagrams;
    handle_burst(buffer, static_cast<std::size_t>(n), std::chrono::steady_clock::now());
  }
  ::close(fd);
}

}  // namespace fleetmap::tools::robot
