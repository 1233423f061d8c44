#include "tools/progress_reporter.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>

namespace fleetmap::tools {
namespace {

constexpr std::chrono::milliseconds kRedrawInterval{250};
constexpr double kMinRateSeconds = 1.0;

std::string duration_text(double s) {
  const long total = std::lround(s);
  char buf[32];
  if (total >= 3600) {
    std::snprintf(buf, sizeof(buf), "%ldh%02ldm", total / 3600, (total / 60) % 60);
  } else if (total >= 60) {
    std::snprintf(buf, sizeof(buf), "%ldm%02lds", total / 60, total % 60);
  } else {
    std::snprintf(buf, sizeof(buf), "%lds", total);
  }
  return buf;
}

}  // namespace

ProgressReporter::ProgressReporter(std::string label, std::string unit, double total)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      enabled_(::isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()) {}

void ProgressReporter::update(double done) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (drawn_ && now - last_draw_ < kRedrawInterval) return;
  last_draw_ = now;
  drawn_ = true;
  const double elapsed_s = std::chrono::duration<double>(now - start_).count();
  // Padded so that a shorter line overwrites a longer one.
  std::fprintf(stderr, "\r%-78s", format(label_, unit_, done, total_, elapsed_s).c_str());
  std::fflush(stderr);
}

void ProgressReporter::finish() {
  if (drawn_) std::fputc('\n', stderr);
  drawn_ = false;
  enabled_ = false;
}

std::string ProgressReporter::format(const std::string& label, const std::string& unit, double done, double total,
                                     double elapsed_s) {
  char buf[256];
  std::string line = label + ": ";
  if (total > 0.0) {
    std::snprintf(buf, sizeof(buf), "%.1f of %.1f %s (%.0f%%)", done, total, unit.c_str(),
                  100.0 * std::min(done / total, 1.0));
  } else {
    std::snprintf(buf, sizeof(buf), "%.1f %s", done, unit.c_str());
  }
  line += buf;
  // A rate over less than a second is start-up noise (the first draw comes
  // at once), not a figure to plan by.
  if (elapsed_s >= kMinRateSeconds && done > 0.0) {
    const double rate = done / elapsed_s;
    std::snprintf(buf, sizeof(buf), ", %.1f %s/s", rate, unit.c_str());
    line += buf;
    if (total > done) line += ", " + duration_text((total - done) / rate) + " left";
  }
  return line;
}

}  // namespace fleetmap::tools
