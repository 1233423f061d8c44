// DivergenceDetector: decides, scan by scan, whether the scan matcher has
// lost the map, from evidence that does not depend on the matcher trusting
// itself (the paper resets NDT from GNSS "when a sudden change in position or
// orientation estimation is detected"; this makes the test explicit):
//
//  - the match itself: not converged, low score per point, low inlier ratio;
//  - disagreement with the motion prediction: the Mahalanobis distance between
//    the NDT pose and the filter's prediction (IMU since the last scan);
//  - disagreement with GNSS: horizontal distance to the (bias-corrected) GNSS
//    position in units of the GNSS std, with an absolute floor, taken as the
//    median over a window of gnss_window_s. A receiver in a street canyon
//    jumps by metres for seconds at a time (multipath: 2-5 m for 3-6 s on the
//    simulated loop); a matcher that slid off the map stays off. The median
//    ignores excursions shorter than half the window, so multipath no longer
//    reads as a divergence (it did: 104 of 138 alarms on the 800 s run were
//    GNSS jumps while the pose was right). The window restarts empty after a
//    reset, and a median of the first few fixes is no better than one fix:
//    GNSS is not judged until the window spans min_gnss_window_fraction of
//    gnss_window_s (after a reset in a multipath burst, the fixes 2.7 m off
//    asked for a reset onto themselves every third scan on the simulated
//    street, leaving the pose 2.5 m off).
//
// A scan is "suspect" when any test fails. Hysteresis (Schmitt trigger): the
// alarm rises after `raise_after` consecutive suspect scans — or at once on
// an overwhelming GNSS disagreement — and falls only after `clear_after`
// consecutive good scans, so a single bad match neither fires a reset nor
// ends one.
#pragma once

#include <deque>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace fleetmap {

struct DivergenceSettings {
  double min_score_per_point = 0.0;     // NDT score / matched points (score = −f ≥ 0)
  double min_inlier_fraction = 0.5;
  double max_prediction_mahalanobis = 6.0;  // sqrt of χ²(6); 99.99% quantile of χ²(6) is ~27.9 (5.3)
  // Below this the prediction test never fires: a filter that grew very
  // confident must not reject centimetre-level scan-to-scan jitter.
  double min_prediction_disagreement_m = 0.25;
  double max_prediction_jump_m = 1.0;       // absolute: a jump this large is never plausible at 10 Hz
  double max_prediction_jump_rad = 0.15;
  double max_gnss_sigmas = 5.0;
  double min_gnss_disagreement_m = 2.0;     // below this GNSS never complains (its bias and multipath)
  double immediate_gnss_disagreement_m = 8.0;
  // Window of the GNSS median (by evidence stamp); 0 judges each fix alone.
  double gnss_window_s = 20.0;
  int raise_after = 3;
  int clear_after = 10;
  // GNSS is judged only once its window spans this fraction of gnss_window_s
  // (an overwhelming disagreement is judged at once).
  double min_gnss_window_fraction = 0.5;
};

struct DivergenceEvidence {
  double stamp_s = 0.0;  // orders the GNSS window
  bool converged = true;
  double score_per_point = 0.0;
  double inlier_fraction = 1.0;
  std::optional<double> prediction_mahalanobis;  // absent when there is no prediction
  double prediction_jump_m = 0.0;
  double prediction_jump_rad = 0.0;
  std::optional<double> gnss_disagreement_m;     // absent during a GNSS outage
  double gnss_std_m = 1.0;
};

struct DivergenceVerdict {
  bool suspect = false;       // this scan failed a test
  bool alarm = false;         // the hysteretic state after this scan
  bool raised = false;        // the alarm rose on this scan
  bool cleared = false;       // the alarm fell on this scan
  std::string reason;         // which test failed first ("" when good)
  bool gnss_reason = false;   // the failed test was a GNSS one (the match itself looked fine)
  std::optional<double> gnss_median_m;  // the windowed GNSS disagreement used
};

class DivergenceDetector {
 public:
  explicit DivergenceDetector(const DivergenceSettings& settings = {}) : settings_(settings) {}

  DivergenceVerdict observe(const DivergenceEvidence& evidence);
  // After a reset the detector starts over in the no-alarm state, with an
  // empty GNSS window (the offsets were against the pose before the reset).
  void reset();

  bool alarm() const { return alarm_; }
  const DivergenceSettings& settings() const { return settings_; }

 private:
  DivergenceSettings settings_;
  bool alarm_ = false;
  int consecutive_suspect_ = 0;
  int consecutive_good_ = 0;
  std::deque<std::pair<double, double>> gnss_window_;  // (stamp, disagreement)
  std::optional<double> gnss_since_s_;                 // first fix since the last reset
  std::vector<double> median_scratch_;                 // reused: no allocation once warm
};

}  // namespace fleetmap
