// The replay loop shared by every localizer `fleetmap localize` drives (the
// NDT pipeline and LOAM): feeds a dataset's time-ordered stream to the
// localizer up to a time limit, hides GNSS fixes or scans in the
// fault-injection windows, skips and counts malformed messages, and hands
// each pose estimate to the caller.
#pragma once

#include <cstddef>
#include <cstdio>
#include <optional>
#include <type_traits>
#include <utility>
#include <variant>

#include "localizer/pose_estimate.hpp"
#include "localizer/sensor_data.hpp"
#include "tools/dataset/sensor_stream.hpp"

namespace fleetmap {

struct ReplayWindow {
  double t0_s = 0.0;     // the dataset's start
  double t_end_s = 0.0;  // messages after this are not replayed
  std::optional<std::pair<double, double>> gnss_outage, scan_drop;  // [from, to) in dataset time
};

struct ReplayCounts {
  std::size_t scans = 0, outputs = 0, input_errors = 0, hidden_gnss = 0, hidden_scans = 0;
  std::size_t status_counts[5] = {0, 0, 0, 0, 0};  // by LocalizerStatus
  double last_stamp_s = 0.0;
};

namespace replay_detail {
template <class L, class = void>
struct takes_wheel : std::false_type {};
template <class L>
struct takes_wheel<L, std::void_t<decltype(std::declval<L&>().on_wheel(std::declval<const WheelSpeed&>()))>>
    : std::true_type {};
}  // namespace replay_detail

// `on_estimate(const PoseEstimate&)` runs for every estimate, in order. Only
// a failing stream (I/O, corrupt file) ends the replay with an error.
template <class Localizer, class OnEstimate>
Result<ReplayCounts> replay_stream(dataset::SensorStream& stream, const ReplayWindow& window, Localizer& localizer,
                                   OnEstimate&& on_estimate) {
  auto inside = [](const std::optional<std::pair<double, double>>& w, double t) {
    return w && t >= w->first && t < w->second;
  };
  ReplayCounts c;
  c.last_stamp_s = window.t0_s;
  dataset::SensorMessage message;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(bool more, stream.next(&message));
    if (!more) break;
    const double stamp = dataset::stamp_of(message);
    if (stamp > window.t_end_s) break;
    c.last_stamp_s = stamp;
    Status st;
    if (auto* imu = std::get_if<ImuSample>(&message)) {
      st = localizer.on_imu(*imu);
    } else if (auto* gnss = std::get_if<GnssFix>(&message)) {
      if (inside(window.gnss_outage, stamp)) {
        ++c.hidden_gnss;
        continue;
      }
      st = localizer.on_gnss(*gnss);
    } else if (auto* wheel = std::get_if<WheelSpeed>(&message)) {
      if constexpr (replay_detail::takes_wheel<Localizer>::value) st = localizer.on_wheel(*wheel);
    } else if (auto* scan = std::get_if<LidarScan>(&message)) {
      if (inside(window.scan_drop, stamp)) {
        ++c.hidden_scans;
        continue;
      }
      ++c.scans;
      st = localizer.on_scan(*scan);
    }
    if (!st.ok()) {
      // A malformed message is skipped and counted; the run goes on.
      if (c.input_errors++ < 5) std::fprintf(stderr, "fleetmap localize: warning: %s\n", st.to_string().c_str());
    }
    for (const PoseEstimate& e : localizer.take_estimates()) {
      ++c.outputs;
      ++c.status_counts[static_cast<int>(e.status)];
      on_estimate(e);
    }
  }
  return c;
}

}  // namespace fleetmap
