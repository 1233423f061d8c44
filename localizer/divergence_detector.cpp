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
    if (!gnss_since_s_) gnss_since_s_ = e.stamp_s;
    gnss_window_.emplace_back(e.stamp_s, *e.gnss_disagreement_m);
    while (!gnss_window_.empty() && gnss_window_.front().first < e.stamp_s - settings_.gnss_window_s) {
      gnss_window_.pop_front();
    }
    median_scratch_.clear();
    for (const auto& [t, d] : gnss_window_) median_scratch_.push_back(d);
    const auto mid = median_scratch_.begin() + static_cast<std::ptrdiff_t>(median_scratch_.size() / 2);
    std::nth_element(median_scratch_.begin(), mid, median_scratch_.end());
    const double median = *mid;
    v.gnss_median_m = median;
    const double limit = std::max(settings_.min_gnss_disagreement_m, settings_.max_gnss_sigmas * e.gnss_std_m);
    if (median > settings_.immediate_gnss_disagreement_m && median > limit) {
      immediate = true;
      if (v.reason.empty()) {
        v.reason = "far from gnss";
        v.gnss_reason = true;
      }
    } else if (median > limit && v.reason.empty() &&
               e.stamp_s - *gnss_since_s_ >= settings_.min_gnss_window_fraction * settings_.gnss_window_s) {
      v.reason = "disagrees with gnss";
      v.gnss_reason = true;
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
  gnss_window_.clear();
  gnss_since_s_.reset();
}

}  // namespace fleetmap
