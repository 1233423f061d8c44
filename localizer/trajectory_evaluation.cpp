#include "localizer/trajectory_evaluation.hpp"

#include <algorithm>
#include <cmath>

#include "localizer/nav_state.hpp"

namespace fleetmap {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  const std::size_t k = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size()))) - 1;
  const std::size_t idx = std::min(v.size() - 1, k);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(idx), v.end());
  return v[idx];
}

Status validate_truth(const std::vector<PoseStamped>& truth) {
  if (truth.size() < 2) return InvalidArgument("ground truth needs at least two poses");
  for (std::size_t i = 1; i < truth.size(); ++i) {
    if (!(truth[i].stamp_s > truth[i - 1].stamp_s)) {
      return InvalidArgument("ground truth times must increase (pose " + std::to_string(i) + ")");
    }
  }
  return Status::Ok();
}

Eigen::Isometry3d as_isometry(const Eigen::Vector3d& p, const Eigen::Quaterniond& q) {
  return Eigen::Translation3d(p) * q.normalized();
}

// KITTI-style drift (see TrajectoryMetrics::drift_percent) and the end-point
// drift, over the scored samples.
void compute_drift(const std::vector<const PoseEstimate*>& estimates, const std::vector<PoseStamped>& truth,
                   const std::vector<ErrorSample>& samples, const EvaluationSettings& settings, TrajectoryMetrics& m) {
  const std::size_t n = truth.size();
  if (n < 2) return;
  std::vector<double> along(n, 0.0);  // true path length from the first sample
  for (std::size_t i = 1; i < n; ++i) along[i] = along[i - 1] + (truth[i].position_m - truth[i - 1].position_m).norm();
  m.path_length_m = along[n - 1];
  if (m.path_length_m > 0.0) {
    const double dx = samples.back().ex_m - samples.front().ex_m, dy = samples.back().ey_m - samples.front().ey_m;
    m.endpoint_drift_percent = 100.0 * std::hypot(dx, dy) / m.path_length_m;
  }
  double sum_t = 0.0, sum_r = 0.0;
  double next_start_m = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (along[i] < next_start_m) continue;
    next_start_m = along[i] + settings.drift_segment_step_m;
    const Eigen::Isometry3d Gi = as_isometry(truth[i].position_m, truth[i].orientation);
    const Eigen::Isometry3d Ei = as_isometry(estimates[i]->position_m, estimates[i]->orientation);
    for (double length : settings.drift_segment_lengths_m) {
      const auto it = std::lower_bound(along.begin() + static_cast<std::ptrdiff_t>(i), along.end(), along[i] + length);
      if (it == along.end()) continue;
      const auto j = static_cast<std::size_t>(it - along.begin());
      const Eigen::Isometry3d Gj = as_isometry(truth[j].position_m, truth[j].orientation);
      const Eigen::Isometry3d Ej = as_isometry(estimates[j]->position_m, estimates[j]->orientation);
      const Eigen::Isometry3d E = (Gi.inverse() * Gj).inverse() * (Ei.inverse() * Ej);
      sum_t += E.translation().norm() / length;
      sum_r += Eigen::AngleAxisd(E.linear()).angle() * kRadToDeg / length;
      ++m.drift_segments;
    }
  }
  if (m.drift_segments > 0) {
    m.drift_percent = 100.0 * sum_t / static_cast<double>(m.drift_segments);
    m.drift_rotation_deg_per_100m = 100.0 * sum_r / static_cast<double>(m.drift_segments);
  }
}

}  // namespace

Status EvaluationSettings::validate() const {
  if (!(max_truth_gap_s > 0.0) || !(divergence_m > 0.0) || !(recovered_m > 0.0) || recovered_m > divergence_m ||
      !(alarm_window_s >= 0.0) || !(rpe_delta_s > 0.0) || !(skip_initial_s >= 0.0)) {
    return InvalidArgument("evaluation: gaps, thresholds and windows must be positive, recovered_m <= divergence_m");
  }
  if (!(drift_segment_step_m > 0.0) ||
      std::any_of(drift_segment_lengths_m.begin(), drift_segment_lengths_m.end(), [](double l) { return !(l > 0.0); })) {
    return InvalidArgument("evaluation: drift segment lengths and their step must be positive");
  }
  return Status::Ok();
}

AxisStats axis_stats(const std::vector<double>& values) {
  AxisStats s;
  if (values.empty()) return s;
  const double n = static_cast<double>(values.size());
  double sum = 0.0, sum2 = 0.0;
  std::vector<double> abs_values;
  abs_values.reserve(values.size());
  for (double v : values) {
    sum += v;
    sum2 += v * v;
    abs_values.push_back(std::abs(v));
    s.max_abs = std::max(s.max_abs, std::abs(v));
  }
  s.mean = sum / n;
  double var = 0.0;
  for (double v : values) var += (v - s.mean) * (v - s.mean);
  s.std = std::sqrt(var / n);
  s.rmse = std::sqrt(sum2 / n);
  s.p95_abs = percentile(abs_values, 0.95);
  return s;
}

bool interpolate_truth(const std::vector<PoseStamped>& truth, double t, double max_gap_s, PoseStamped& out) {
  if (truth.empty() || t < truth.front().stamp_s || t > truth.back().stamp_s) return false;
  auto it = std::lower_bound(truth.begin(), truth.end(), t,
                             [](const PoseStamped& p, double s) { return p.stamp_s < s; });
  if (it == truth.end()) return false;
  if (it->stamp_s == t) {
    out = *it;
    return true;
  }
  const PoseStamped& b = *it;
  const PoseStamped& a = *(it - 1);
  if (b.stamp_s - a.stamp_s > max_gap_s) return false;
  const double u = (t - a.stamp_s) / (b.stamp_s - a.stamp_s);
  out.stamp_s = t;
  out.position_m = (1.0 - u) * a.position_m + u * b.position_m;
  out.orientation = a.orientation.slerp(u, b.orientation);
  return true;
}

Result<TrajectoryMetrics> evaluate_trajectory(const std::string& name, const std::vector<PoseEstimate>& estimates,
                                              const std::vector<PoseStamped>& truth,
                                              const EvaluationSettings& settings,
                                              std::vector<ErrorSample>* samples_out) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  FLEETMAP_RETURN_IF_ERROR(validate_truth(truth));
  TrajectoryMetrics m;
  m.name = name;
  std::vector<ErrorSample> samples;
  std::vector<PoseStamped> matched_truth;
  std::vector<const PoseEstimate*> matched_estimates;
  samples.reserve(estimates.size());
  const double t_first = estimates.empty() ? 0.0 : estimates.front().stamp_s;
  for (const PoseEstimate& e : estimates) {
    if (e.stamp_s < t_first + settings.skip_initial_s) continue;
    PoseStamped gt;
    if (!interpolate_truth(truth, e.stamp_s, settings.max_truth_gap_s, gt)) {
      ++m.unmatched;
      continue;
    }
    Eigen::Vector3d err = e.position_m - gt.position_m;
    if (settings.base_frame) err = gt.orientation.conjugate() * err;
    ErrorSample s;
    s.stamp_s = e.stamp_s;
    s.ex_m = err.x();
    s.ey_m = err.y();
    s.ez_m = err.z();
    s.eyaw_deg = wrap_angle_rad(yaw_of(e.orientation) - yaw_of(gt.orientation)) * kRadToDeg;
    s.horizontal_m = std::hypot(err.x(), err.y());
    s.x_m = e.position_m.x();
    s.y_m = e.position_m.y();
    s.truth_x_m = gt.position_m.x();
    s.truth_y_m = gt.position_m.y();
    s.status = e.status;
    s.alarm = e.divergence_alarm;
    samples.push_back(s);
    matched_truth.push_back(gt);
    matched_estimates.push_back(&e);
    ++m.status_counts[static_cast<int>(e.status)];
  }
  if (samples.empty()) return InvalidArgument(name + ": no estimate overlaps the ground truth in time");
  m.samples = samples.size();
  m.duration_s = samples.back().stamp_s - samples.front().stamp_s;

  std::vector<double> ex, ey, ez, eyaw, eh, et, latency;
  for (const auto& s : samples) {
    ex.push_back(s.ex_m);
    ey.push_back(s.ey_m);
    ez.push_back(s.ez_m);
    eyaw.push_back(s.eyaw_deg);
    eh.push_back(s.horizontal_m);
    et.push_back(std::sqrt(s.horizontal_m * s.horizontal_m + s.ez_m * s.ez_m));
  }
  for (const PoseEstimate* e : matched_estimates) {
    if (e->processing_s > 0.0) latency.push_back(e->processing_s * 1e3);
  }
  m.x_m = axis_stats(ex);
  m.y_m = axis_stats(ey);
  m.z_m = axis_stats(ez);
  m.yaw_deg = axis_stats(eyaw);
  m.horizontal_m = axis_stats(eh);
  m.translation_m = axis_stats(et);
  const double n = static_cast<double>(samples.size());
  m.within_0_1_m = static_cast<double>(std::count_if(eh.begin(), eh.end(), [](double v) { return v <= 0.1; })) / n;
  m.within_0_3_m = static_cast<double>(std::count_if(eh.begin(), eh.end(), [](double v) { return v <= 0.3; })) / n;
  if (!latency.empty()) {
    m.latency_median_ms = percentile(latency, 0.5);
    m.latency_p95_ms = percentile(latency, 0.95);
    m.latency_max_ms = *std::max_element(latency.begin(), latency.end());
  }

  // True divergence episodes, with hysteresis.
  struct Episode {
    double start, end;
  };
  std::vector<Episode> episodes;
  bool diverged = false;
  double diverged_time = 0.0;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const auto& s = samples[i];
    if (!diverged && s.horizontal_m > settings.divergence_m) {
      diverged = true;
      episodes.push_back({s.stamp_s, s.stamp_s});
    } else if (diverged && s.horizontal_m < settings.recovered_m) {
      diverged = false;
    }
    if (diverged) {
      episodes.back().end = s.stamp_s;
      if (i + 1 < samples.size()) diverged_time += samples[i + 1].stamp_s - s.stamp_s;
    }
  }
  m.diverged_fraction = m.duration_s > 0.0 ? diverged_time / m.duration_s : (diverged ? 1.0 : 0.0);

  // Alarm scoring: rising edges against the episodes.
  std::vector<double> alarm_times;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    if (samples[i].alarm && (i == 0 || !samples[i - 1].alarm)) alarm_times.push_back(samples[i].stamp_s);
  }
  AlarmScore& a = m.alarm;
  a.alarms = static_cast<int>(alarm_times.size());
  a.divergences = static_cast<int>(episodes.size());
  const double w = settings.alarm_window_s;
  for (double t : alarm_times) {
    const bool near = std::any_of(episodes.begin(), episodes.end(),
                                  [&](const Episode& ep) { return t >= ep.start - w && t <= ep.end + w; });
    near ? ++a.true_alarms : ++a.false_alarms;
  }
  for (const Episode& ep : episodes) {
    const bool detected = std::any_of(alarm_times.begin(), alarm_times.end(),
                                      [&](double t) { return t >= ep.start - w && t <= ep.end + w; });
    detected ? ++a.detected_divergences : ++a.missed_divergences;
  }
  a.precision = a.alarms > 0 ? static_cast<double>(a.true_alarms) / a.alarms : 1.0;
  a.recall = a.divergences > 0 ? static_cast<double>(a.detected_divergences) / a.divergences : 1.0;

  // Relative pose error over rpe_delta_s.
  double rpe_t2 = 0.0, rpe_r2 = 0.0;
  std::size_t j = 0;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    while (j < samples.size() && samples[j].stamp_s < samples[i].stamp_s + settings.rpe_delta_s) ++j;
    if (j >= samples.size()) break;
    if (samples[j].stamp_s - samples[i].stamp_s > 1.5 * settings.rpe_delta_s) continue;
    const PoseEstimate& ei = *matched_estimates[i];
    const PoseEstimate& ej = *matched_estimates[j];
    const Eigen::Isometry3d Ei = Eigen::Translation3d(ei.position_m) * ei.orientation;
    const Eigen::Isometry3d Ej = Eigen::Translation3d(ej.position_m) * ej.orientation;
    const Eigen::Isometry3d Gi = Eigen::Translation3d(matched_truth[i].position_m) * matched_truth[i].orientation;
    const Eigen::Isometry3d Gj = Eigen::Translation3d(matched_truth[j].position_m) * matched_truth[j].orientation;
    const Eigen::Isometry3d d = (Gi.inverse() * Gj).inverse() * (Ei.inverse() * Ej);
    rpe_t2 += d.translation().squaredNorm();
    const double angle = Eigen::AngleAxisd(d.linear()).angle() * kRadToDeg;
    rpe_r2 += angle * angle;
    ++m.rpe_pairs;
  }
  if (m.rpe_pairs > 0) {
    m.rpe_translation_rmse_m = std::sqrt(rpe_t2 / static_cast<double>(m.rpe_pairs));
    m.rpe_rotation_rmse_deg = std::sqrt(rpe_r2 / static_cast<double>(m.rpe_pairs));
  }
  compute_drift(matched_estimates, matched_truth, samples, settings, m);
  if (samples_out) *samples_out = std::move(samples);
  return m;
}

Result<GnssErrorReport> evaluate_gnss(const std::vector<PoseEstimate>& gnss, const std::vector<PoseStamped>& truth,
                                      const EvaluationSettings& settings, double bin_width_m, std::size_t bins) {
  if (!(bin_width_m > 0.0) || bins == 0) return InvalidArgument("gnss histogram: bin width and count must be positive");
  std::vector<ErrorSample> samples;
  FLEETMAP_ASSIGN_OR_RETURN(TrajectoryMetrics m, evaluate_trajectory("gnss", gnss, truth, settings, &samples));
  GnssErrorReport r;
  r.fixes = m.samples;
  r.x_m = m.x_m;
  r.y_m = m.y_m;
  r.horizontal_m = m.horizontal_m;
  r.heading_deg = m.yaw_deg;
  r.bin_width_m = bin_width_m;
  r.histogram.assign(bins, 0);
  for (const auto& s : samples) {
    const auto bin = std::min(bins - 1, static_cast<std::size_t>(s.horizontal_m / bin_width_m));
    ++r.histogram[bin];
  }
  return r;
}

}  // namespace fleetmap
