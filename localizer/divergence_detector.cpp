#include "localizer/divergence_detector.hpp"

#include <algorithm>

namespace fleetmap {

DivergenceVerdict DivergenceDetector::observe(const DivergenceEvidence& e) {
  DivergenceVerdict v;
  bool immediate = false;
  if (!e.converged) {
    v.reason = "not converged";
  } else if (e.inlier_fraction < settings_.min_inlier_fraction) {
    v.reason = "low inlier fraction";
  } else if (e.score_per_point < settings_.min_score_per_point) {
    v.reason = "low score";
  } else if (e.prediction_jump_m > settings_.max_prediction_jump_m ||
             e.prediction_jump_rad > settings_.max_prediction_jump_rad) {
    v.reason = "jump against prediction";
  } else if (e.prediction_mahalanobis && *e.prediction_mahalanobis > settings_.max_prediction_mahalanobis &&
             e.prediction_jump_m > settings_.min_prediction_disagreement_m) {
    v.reason = "disagrees with prediction";
  }
  if (e.gnss_disagreement_m) {
    const double limit = std::max(settings_.min_gnss_disagreement_m, settings_.max_gnss_sigmas * e.gnss_std_m);
    if (*e.gnss_disagreement_m > settings_.immediate_gnss_disagreement_m &&
        *e.gnss_disagreement_m > limit) {
      immediate = true;
      if (v.reason.empty()) v.reason = "far from gnss";
    } else if (*e.gnss_disagreement_m > limit && v.reason.empty()) {
      v.reason = "disagrees with gnss";
    }
  }
  v.suspect = !v.reason.empty();
  if (v.suspect) {
    ++consecutive_suspect_;
    consecutive_good_ = 0;
  } else {
    ++consecutive_good_;
    consecutive_suspect_ = 0;
  }
  if (!alarm_ && (immediate || consecutive_suspect_ >= settings_.raise_after)) {
    alarm_ = true;
    v.raised = true;
  } else if (alarm_ && consecutive_good_ >= settings_.clear_after) {
    alarm_ = false;
    v.cleared = true;
  }
  v.alarm = alarm_;
  return v;
}

void DivergenceDetector::reset() {
  alarm_ = false;
  consecutive_suspect_ = 0;
  consecutive_good_ = 0;
}

}  // namespace fleetmap
