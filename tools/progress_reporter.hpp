// A one-line progress display for long commands: done of total, the rate
// and the time left, redrawn at most 4 times a second on stderr, and only
// when stderr is a terminal: piped or written to a log, a command stays
// quiet (no carriage returns filling the file).
#pragma once

#include <chrono>
#include <string>

namespace fleetmap::tools {

class ProgressReporter {
 public:
  // `unit` names what is counted ("s of data", "tiles"); total <= 0 when
  // unknown (no percentage, no ETA). Drawn only when stderr is a terminal.
  ProgressReporter(std::string label, std::string unit, double total);
  ~ProgressReporter() { finish(); }
  ProgressReporter(const ProgressReporter&) = delete;
  ProgressReporter& operator=(const ProgressReporter&) = delete;

  // Cheap when quiet or called more often than the redraw interval.
  void update(double done);
  // Ends the line; nothing more is drawn.
  void finish();
  bool enabled() const { return enabled_; }

  // The line for `done` of `total` after `elapsed_s`, e.g. "localize: 120.0
  // of 800.0 s of data (15%), 8.1 s of data/s, 1m24s left".
  static std::string format(const std::string& label, const std::string& unit, double done, double total,
                            double elapsed_s);

 private:
  std::string label_, unit_;
  double total_;
  bool enabled_;
  bool drawn_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace fleetmap::tools
