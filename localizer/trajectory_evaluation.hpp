// Trajectory evaluation against ground truth: the numbers of the paper's
// Table I (mean and standard deviation of yaw, x and y errors) and the ones
// a user of a localizer needs beyond it (ATE RMSE, maximum, 95th percentile,
// time within 0.1 / 0.3 m, divergences, relative pose error, latency), and
// the scoring of divergence alarms against the true error.
//
// Association: each estimate at time t is compared with the ground truth
// interpolated at t (linear in position, slerp in orientation) between the
// two truth poses around it; estimates outside the truth's time span or in a
// truth gap longer than max_truth_gap_s are not scored (counted as
// unmatched). No spatial alignment is fitted: the map frame is the truth's
// frame, and a localizer's constant offset is an error to report, not to
// remove (the paper's GNSS bias is exactly such an offset).
//
// Errors are estimate − truth, in the map frame (east, north) by default as
// in the paper, or in the truth's base frame (along-track, cross-track).
#pragma once

#include <string>
#include <vector>

#include "localizer/pose_estimate.hpp"
#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct EvaluationSettings {
  double max_truth_gap_s = 0.2;
  bool base_frame = false;
  // A divergence (ground truth): the horizontal error rises above
  // divergence_m and lasts until it falls below recovered_m.
  double divergence_m = 1.0;
  double recovered_m = 0.5;
  // An alarm within this long of a divergence (before its start, during it,
  // or after its end) counts as detecting it.
  double alarm_window_s = 3.0;
  double rpe_delta_s = 1.0;
  // Time after the first estimate not scored (start-up). 0 scores everything.
  double skip_initial_s = 0.0;
  // Drift as the KITTI odometry benchmark measures it (Geiger, Lenz &
  // Urtasun, CVPR 2012): segments of these lengths of the true path, starting
  // every drift_segment_step_m along it.
  std::vector<double> drift_segment_lengths_m = {100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0};
  double drift_segment_step_m = 10.0;

  Status validate() const;
};

struct AxisStats {
  double mean = 0.0, std = 0.0, rmse = 0.0, max_abs = 0.0, p95_abs = 0.0;
};

// Mean, population std, RMSE, max and 95th percentile of |v|.
AxisStats axis_stats(const std::vector<double>& values);

struct ErrorSample {
  double stamp_s = 0.0;
  double ex_m = 0.0, ey_m = 0.0, ez_m = 0.0;
  double eyaw_deg = 0.0;
  double horizontal_m = 0.0;
  // Where the estimate and the truth were (map frame), for plots.
  double x_m = 0.0, y_m = 0.0, truth_x_m = 0.0, truth_y_m = 0.0;
  LocalizerStatus status = LocalizerStatus::kTracking;
  bool alarm = false;
};

struct AlarmScore {
  int alarms = 0;              // rising edges of the alarm column
  int true_alarms = 0;         // within alarm_window_s of a true divergence
  int false_alarms = 0;        // fired while the pose was right
  int divergences = 0;         // true divergence episodes
  int detected_divergences = 0;
  int missed_divergences = 0;
  double precision = 1.0;      // true / alarms (1 when no alarms)
  double recall = 1.0;         // detected / divergences (1 when none)
};

struct TrajectoryMetrics {
  std::string name;
  std::size_t samples = 0;      // scored estimates
  std::size_t unmatched = 0;    // outside the truth or in a truth gap
  double duration_s = 0.0;      // of the scored part
  AxisStats yaw_deg, x_m, y_m, z_m;
  AxisStats horizontal_m;       // |(ex, ey)|: ATE (RMSE), max, p95
  AxisStats translation_m;      // |(ex, ey, ez)|
  double within_0_1_m = 0.0;    // fraction of scored samples with horizontal error <= 0.1 m
  double within_0_3_m = 0.0;
  double diverged_fraction = 0.0;  // of scored time in a true divergence
  AlarmScore alarm;
  // Relative pose error over rpe_delta_s (Sturm et al. 2012): RMSE of the
  // translation and rotation drift between pairs of estimates that far apart.
  double rpe_translation_rmse_m = 0.0;
  double rpe_rotation_rmse_deg = 0.0;
  std::size_t rpe_pairs = 0;
  // Drift, the figure of merit of odometry (LOAM): for every segment of the
  // true path of a length L in drift_segment_lengths_m, the relative pose
  // error E = (G_i^-1 G_j)^-1 (E_i^-1 E_j) between its ends; drift_percent is
  // the mean of |t(E)| / L (KITTI's translational error, in %), the rotation
  // the mean of angle(E) / L. No segment (drift_segments == 0) when the path
  // is shorter than the shortest length. An initial offset or heading error
  // does not count: only what accumulates along the way.
  double path_length_m = 0.0;  // of the truth over the scored samples
  double drift_percent = 0.0;
  double drift_rotation_deg_per_100m = 0.0;
  std::size_t drift_segments = 0;
  // The change of the horizontal error vector from the first to the last
  // scored sample over the path length, in %: the end-point drift of a run
  // (a closed loop's "return to start" error once the start offset is removed).
  double endpoint_drift_percent = 0.0;
  // Processing time per output (CSV trajectories; 0 for TUM).
  double latency_median_ms = 0.0, latency_p95_ms = 0.0, latency_max_ms = 0.0;
  // Count of outputs per status.
  std::size_t status_counts[5] = {0, 0, 0, 0, 0};
};

// kInvalidArgument for bad settings, an empty or unsorted truth, or no
// estimate that overlaps the truth.
Result<TrajectoryMetrics> evaluate_trajectory(const std::string& name, const std::vector<PoseEstimate>& estimates,
                                              const std::vector<PoseStamped>& truth,
                                              const EvaluationSettings& settings,
                                              std::vector<ErrorSample>* samples = nullptr);

// Ground truth interpolated at t; false outside its span or in a gap.
bool interpolate_truth(const std::vector<PoseStamped>& truth, double stamp_s, double max_gap_s, PoseStamped& out);

// GNSS fixes (antenna positions in the map frame) against the truth: error
// statistics and a histogram of the horizontal error, as the paper discusses.
struct GnssErrorReport {
  std::size_t fixes = 0;
  AxisStats x_m, y_m, horizontal_m, heading_deg;
  double bin_width_m = 0.1;
  std::vector<std::size_t> histogram;  // counts of horizontal error per bin; last bin is open
};
Result<GnssErrorReport> evaluate_gnss(const std::vector<PoseEstimate>& gnss_positions,
                                      const std::vector<PoseStamped>& truth, const EvaluationSettings& settings,
                                      double bin_width_m = 0.1, std::size_t bins = 30);

}  // namespace fleetmap
