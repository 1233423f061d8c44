#include "tools/loam_replay.hpp"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "repair/loam_localizer.hpp"
#include "repair/loam_settings_from_lidar.hpp"
#include "repair/ring_model.hpp"
#include "tools/sensor_replay.hpp"

namespace fleetmap::tools {
namespace {

// User + system CPU time of this process so far.
double process_cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  auto seconds = [](const timeval& t) { return static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec); };
  return seconds(u.ru_utime) + seconds(u.ru_stime);
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::size_t>(p * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// The dataset's lidar description as LOAM's ring model.
Result<RingModel> ring_model_from_metadata(const dataset::LidarRingModel& lidar) {
  auto model = RingModel::create(lidar.elevations_deg, lidar.azimuth_resolution_deg);
  if (!model.ok()) return model.status().with_context("lidar ring model in the dataset metadata");
  return model;
}

// Extrinsics, sweep period, range limits and range noise of the lidar, gravity.
LoamLocalizerSettings loam_settings_from_metadata(const dataset::DatasetMetadata& meta) {
  LoamLocalizerSettings s;
  s.T_base_lidar = meta.lidar_to_base.as_isometry();
  s.T_base_imu = meta.imu_to_base.as_isometry();
  apply_lidar_description(lidar_description_from_metadata(meta), s.odometry);
  if (auto imu = meta.noise.find("imu"); imu != meta.noise.end()) {
    if (auto it = imu->second.find("gravity_mps2"); it != imu->second.end() && it->second > 0.0) {
      s.gravity_mps2 = it->second;
    }
  }
  return s;
}

}  // namespace

LidarDescription lidar_description_from_metadata(const dataset::DatasetMetadata& meta) {
  LidarDescription d;
  d.sweep_period_s = meta.lidar.sweep_period_s;
  d.min_range_m = meta.lidar.min_range_m;
  d.max_range_m = meta.lidar.max_range_m;
  if (auto lidar = meta.noise.find("lidar"); lidar != meta.noise.end()) {
    if (auto it = lidar->second.find("range_noise_std_m"); it != lidar->second.end()) d.range_noise_std_m = it->second;
  }
  return d;
}

Status run_loam_replay(const dataset::DatasetReader& reader, const MapFrame& frame, const LoamReplayOptions& o) {
  const dataset::DatasetMetadata& meta = reader.metadata();
  FLEETMAP_ASSIGN_OR_RETURN(RingModel ring_model, ring_model_from_metadata(meta.lidar));
  LoamLocalizerSettings settings = loam_settings_from_metadata(meta);
  settings.threads = o.threads;
  settings.odometry.use_imu = o.use_imu;
  if (o.heading_alignment_distance_m >= 0.0) settings.heading_alignment_distance_m = o.heading_alignment_distance_m;
  FLEETMAP_ASSIGN_OR_RETURN(auto localizer, LoamLocalizer::create(std::move(ring_model), settings, frame));

  std::ofstream out(o.out, std::ios::binary);
  if (!out) return InvalidArgument("cannot write " + o.out);
  write_trajectory_header(out, o.format, "loam");

  dataset::StreamOptions stream_options;
  stream_options.wheel = false;  // LOAM does not use the wheels
  stream_options.scans_at_sweep_end = !o.scans_at_start;
  auto stream = reader.stream(stream_options);
  const double t0 = reader.start_s();
  const ReplayWindow window{t0, o.duration_s > 0.0 ? t0 + o.duration_s : reader.end_s() + 1.0, o.gnss_outage,
                            o.scan_drop};
  std::vector<double> processing_ms;
  processing_ms.reserve(static_cast<std::size_t>(std::max(0.0, meta.duration_s) * meta.rates.lidar_hz) + 16);
  const auto wall_start = std::chrono::steady_clock::now();
  const double cpu_start = process_cpu_s();
  FLEETMAP_ASSIGN_OR_RETURN(const ReplayCounts counts,
                            replay_stream(*stream, window, *localizer, [&](const PoseEstimate& e) {
                              write_trajectory_row(out, o.format, e);
                              processing_ms.push_back(1e3 * e.processing_s);
                            }));
  out.flush();
  if (!out) return Internal("writing " + o.out + " failed");
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  const double cpu_s = process_cpu_s() - cpu_start;
  const double replayed_s = counts.last_stamp_s - t0;
  const LoamLocalizerStats& ls = localizer->stats();
  double sum_ms = 0.0;
  for (double v : processing_ms) sum_ms += v;
  const double mean_ms = processing_ms.empty() ? 0.0 : sum_ms / static_cast<double>(processing_ms.size());

  nlohmann::json statuses;
  for (int i = 0; i < 5; ++i) statuses[status_name(static_cast<LocalizerStatus>(i))] = counts.status_counts[i];
  const nlohmann::json summary = {
      {"method", "loam"},
      {"out", o.out},
      {"replayed_s", replayed_s},
      {"wall_s", wall_s},
      {"cpu_s", cpu_s},
      {"threads", o.threads},
      {"x_realtime", wall_s > 0.0 ? replayed_s / wall_s : 0.0},
      {"x_realtime_cpu", cpu_s > 0.0 ? replayed_s / cpu_s : 0.0},
      {"scans", counts.scans},
      {"outputs", counts.outputs},
      {"resets", ls.restarts},
      {"input_errors", counts.input_errors},
      {"hidden_gnss_fixes", counts.hidden_gnss},
      {"hidden_scans", counts.hidden_scans},
      {"mean_processing_ms", mean_ms},
      {"median_processing_ms", percentile(processing_ms, 0.5)},
      {"p95_processing_ms", percentile(processing_ms, 0.95)},
      {"max_processing_ms", processing_ms.empty() ? 0.0 : *std::max_element(processing_ms.begin(), processing_ms.end())},
      {"status_counts", statuses},
      {"loam",
       {{"sweeps", ls.sweeps},
        {"registered", ls.registered},
        {"failed", ls.failed},
        {"restarts", ls.restarts},
        {"distance_m", ls.distance_m},
        {"heading_aligned", ls.heading_aligned},
        {"alignment_fixes", ls.alignment_fixes},
        {"alignment_rms_m", ls.alignment_rms_m},
        {"alignment_yaw_change_deg", ls.alignment_yaw_change_rad * 180.0 / 3.14159265358979323846}}},
  };
  if (o.json) {
    std::printf("%s\n", summary.dump(2).c_str());
  } else {
    std::printf("loam: %zu outputs over %.1f s in %.2f s wall (%.1fx real time), %.2f s CPU (%.1fx), %d restarts, "
                "%.2f ms per sweep (median %.2f, p95 %.2f)\n",
                counts.outputs, replayed_s, wall_s, wall_s > 0.0 ? replayed_s / wall_s : 0.0, cpu_s,
                cpu_s > 0.0 ? replayed_s / cpu_s : 0.0, ls.restarts, mean_ms, percentile(processing_ms, 0.5),
                percentile(processing_ms, 0.95));
    std::printf("status:");
    for (int i = 0; i < 5; ++i) std::printf(" %s=%zu", status_name(static_cast<LocalizerStatus>(i)), counts.status_counts[i]);
    std::printf("\n");
    std::printf("odometry: %zu sweeps, %zu registered, %zu failed, %.1f m travelled; initial heading %s "
                "(%zu fixes, rms %.3f m, %+.3f deg from the receiver's)\n",
                ls.sweeps, ls.registered, ls.failed, ls.distance_m,
                settings.heading_alignment_distance_m > 0.0 ? "fitted to the GNSS track" : "from the receiver",
                ls.alignment_fixes, ls.alignment_rms_m, ls.alignment_yaw_change_rad * 180.0 / 3.14159265358979323846);
  }
  return Status::Ok();
}

}  // namespace fleetmap::tools
