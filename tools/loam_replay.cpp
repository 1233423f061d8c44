#include "tools/loam_replay.hpp"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <variant>
#include <vector>

#include "repair/loam_localizer.hpp"
#include "repair/loam_settings_from_lidar.hpp"
#include "repair/ring_model.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/partial_output_file.hpp"
#include "tools/progress_reporter.hpp"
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
  s.gnss_lever_arm_base_m = meta.gnss_antenna_in_base_m;
  apply_lidar_description(lidar_description_from_metadata(meta), s.odometry);
  if (auto imu = meta.noise.find("imu"); imu != meta.noise.end()) {
    if (auto it = imu->second.find("gravity_mps2"); it != imu->second.end() && it->second > 0.0) {
      s.gravity_mps2 = it->second;
      s.odometry.gravity.gravity_mps2 = it->second;
    }
  }
  return s;
}

// Roll, pitch, yaw (Z-Y-X) in degrees.
Eigen::Vector3d rpy_deg(const Eigen::Matrix3d& R) {
  constexpr double kDeg = 180.0 / 3.14159265358979323846;
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  return Eigen::Vector3d(std::atan2(R(2, 1), R(2, 2)), pitch, std::atan2(R(1, 0), R(0, 0))) * kDeg;
}

void write_sweep_log_header(std::ofstream& log) {
  log << "stamp_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg,sharp,less_sharp,flat,less_flat,s2s_correspondences,"
         "s2s_iterations,s2m_correspondences,s2m_iterations,s2m_ground,ground_mean_residual_m,s2m_planes,s2m_lines,min_"
         "eigenvalue,weak_x,weak_y,weak_z,weak_rx,weak_ry,weak_rz,"
         "degenerate_directions,imu_used,"
         "gravity_applied,gravity_err_x_deg,gravity_err_y_deg,features_ms,s2s_ms,s2m_ms,total_ms,"
         "prior_used,prior_directions,prior_measured,prior_vx_mps,prior_vy_mps,prior_vz_mps,prior_bias_x_mps2,"
         "prior_bias_y_mps2,prior_bias_z_mps2\n";
}

void write_sweep_log_row(std::ofstream& log, const LoamResult& r) {
  const Eigen::Vector3d p = r.T_odom_lidar.translation();
  const Eigen::Vector3d a = rpy_deg(r.T_odom_lidar.linear());
  char line[768];
  std::snprintf(line, sizeof(line),
                "%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%zu,%zu,%zu,%zu,%d,%d,%d,%d,%d,%.4f,%d,%d,%.5f,%.3f,%.3f,%.3f,%.3f,"
                "%.3f,%.3f,%d,%d,%d,%.4f,%.4f,%.2f,%.2f,%.2f,%.2f,%d,%d,%d,%.4f,%.4f,%.4f,%.5f,%.5f,%.5f\n",
                r.stamp_s, p.x(), p.y(), p.z(), a.x(), a.y(), a.z(), r.sharp, r.less_sharp, r.flat, r.less_flat,
                r.scan_to_scan_correspondences, r.scan_to_scan_iterations, r.scan_to_map_correspondences,
                r.scan_to_map_iterations, r.scan_to_map_ground, r.ground_mean_residual_m, r.scan_to_map_planes,
                r.scan_to_map_lines, r.min_eigenvalue, r.weakest_direction(0), r.weakest_direction(1),
                r.weakest_direction(2), r.weakest_direction(3), r.weakest_direction(4), r.weakest_direction(5),
                r.degenerate_directions, r.imu_used ? 1 : 0, r.gravity_applied ? 1 : 0,
                -r.gravity_tilt_rad.x() * 180.0 / 3.14159265358979323846,
                -r.gravity_tilt_rad.y() * 180.0 / 3.14159265358979323846, r.features_ms, r.scan_to_scan_ms,
                r.scan_to_map_ms, r.total_ms, r.prior_used ? 1 : 0, r.prior_directions, r.prior_measured_directions,
                r.prior_velocity_mps.x(), r.prior_velocity_mps.y(), r.prior_velocity_mps.z(),
                r.prior_accel_bias_mps2.x(), r.prior_accel_bias_mps2.y(), r.prior_accel_bias_mps2.z());
  log << line;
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

Result<std::string> dump_loam_settings(const dataset::DatasetMetadata* meta, const SettingsFile* file) {
  LoamLocalizerSettings settings = meta != nullptr ? loam_settings_from_metadata(*meta) : LoamLocalizerSettings{};
  if (file != nullptr) FLEETMAP_RETURN_IF_ERROR(file->apply_to(settings));
  return dump_settings(settings);
}

Status run_loam_replay(const dataset::DatasetReader& reader, const MapFrame& frame, const LoamReplayOptions& o) {
  const dataset::DatasetMetadata& meta = reader.metadata();
  FLEETMAP_ASSIGN_OR_RETURN(RingModel ring_model, ring_model_from_metadata(meta.lidar));
  // What the dataset states < the settings file < the flags given.
  LoamLocalizerSettings settings = loam_settings_from_metadata(meta);
  if (o.settings_file != nullptr) FLEETMAP_RETURN_IF_ERROR(o.settings_file->apply_to(settings));
  settings.threads = o.threads;
  if (!o.use_imu) settings.odometry.use_imu = false;
  if (!o.motion_prior) settings.imu_motion_prior = false;
  if (o.heading_alignment_distance_m >= 0.0) settings.heading_alignment_distance_m = o.heading_alignment_distance_m;
  FLEETMAP_ASSIGN_OR_RETURN(auto localizer, LoamLocalizer::create(std::move(ring_model), settings, frame));

  PartialOutputFile out_file(o.out);
  FLEETMAP_RETURN_IF_ERROR(out_file.status());
  std::ofstream& out = out_file.stream();
  write_trajectory_header(out, o.format, "loam");
  const std::string& sweep_log_path = o.sweep_log;
  std::ofstream sweep_log;
  if (!sweep_log_path.empty()) {
    sweep_log.open(sweep_log_path, std::ios::binary);
    if (!sweep_log) return InvalidArgument("cannot write the sweep log " + sweep_log_path);
    write_sweep_log_header(sweep_log);
  }
  double last_logged_stamp_s = -1.0;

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
  ProgressReporter progress("localize", "s of data",
                            (o.duration_s > 0.0 ? std::min(t0 + o.duration_s, reader.end_s()) : reader.end_s()) - t0);
  FLEETMAP_ASSIGN_OR_RETURN(const ReplayCounts counts,
                            replay_stream(*stream, window, *localizer, [&](const PoseEstimate& e) {
                              progress.update(e.stamp_s - t0);
                              write_trajectory_row(out, o.format, e);
                              const LoamResult& r = localizer->last_odometry_result();
                              if (sweep_log.is_open() && r.stamp_s > last_logged_stamp_s) {
                                write_sweep_log_row(sweep_log, r);
                                last_logged_stamp_s = r.stamp_s;
                              }
                              processing_ms.push_back(1e3 * e.processing_s);
                            }));
  progress.finish();
  if (counts.outputs == 0) {
    return FailedPrecondition("loam estimated no pose over " + std::to_string(counts.last_stamp_s - t0) + " s (" +
                              std::to_string(counts.scans) + " scans); " + o.out + " not written");
  }
  FLEETMAP_RETURN_IF_ERROR(out_file.commit());
  if (const ImuGateCounts& gate = localizer->imu_gate_counts(); gate.rejected() > 0) {
    std::fprintf(stderr,
                 "fleetmap localize: warning: %zu IMU samples refused (%zu beyond the physical limits, %zu "
                 "single-sample spikes)\n",
                 gate.rejected(), gate.beyond_limits, gate.spikes);
  }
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
      {"max_processing_ms",
       processing_ms.empty() ? 0.0 : *std::max_element(processing_ms.begin(), processing_ms.end())},
      {"status_counts", statuses},
      {"imu_gate",
       {{"accepted", localizer->imu_gate_counts().accepted},
        {"rejected", localizer->imu_gate_counts().rejected()},
        {"rejected_beyond_limits", localizer->imu_gate_counts().beyond_limits},
        {"rejected_spikes", localizer->imu_gate_counts().spikes}}},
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
    std::printf(
        "loam: %zu outputs over %.1f s in %.2f s wall (%.1fx real time), %.2f s CPU (%.1fx), %d restarts, "
        "%.2f ms per sweep (median %.2f, p95 %.2f)\n",
        counts.outputs, replayed_s, wall_s, wall_s > 0.0 ? replayed_s / wall_s : 0.0, cpu_s,
        cpu_s > 0.0 ? replayed_s / cpu_s : 0.0, ls.restarts, mean_ms, percentile(processing_ms, 0.5),
        percentile(processing_ms, 0.95));
    std::printf("status:");
    for (int i = 0; i < 5; ++i)
      std::printf(" %s=%zu", status_name(static_cast<LocalizerStatus>(i)), counts.status_counts[i]);
    std::printf("\n");
    std::printf(
        "odometry: %zu sweeps, %zu registered, %zu failed, %.1f m travelled; initial heading %s "
        "(%zu fixes, rms %.3f m, %+.3f deg from the receiver's)\n",
        ls.sweeps, ls.registered, ls.failed, ls.distance_m,
        settings.heading_alignment_distance_m > 0.0 ? "fitted to the GNSS track" : "from the receiver",
        ls.alignment_fixes, ls.alignment_rms_m, ls.alignment_yaw_change_rad * 180.0 / 3.14159265358979323846);
  }
  return Status::Ok();
}

}  // namespace fleetmap::tools
