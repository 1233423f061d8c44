#include "mapserver/validity_fusion.hpp"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>

namespace fleetmap {
namespace {

double clamp01(double v) { return std::min(1.0, std::max(0.0, v)); }

Status check_cue(const BreakageCue& cue, const char* name) {
  if (!std::isfinite(cue.healthy) || !std::isfinite(cue.broken) || cue.healthy == cue.broken) {
    return InvalidArgument(std::string("validity cue '") + name + "' needs finite, distinct healthy and broken values");
  }
  if (!std::isfinite(cue.strength) || cue.strength < 0.0 || cue.strength > 1.0) {
    return InvalidArgument(std::string("validity cue '") + name + "' strength must lie in [0, 1]");
  }
  return Status::Ok();
}

Status check_positive(double v, const char* name) {
  if (!std::isfinite(v) || v <= 0.0) return InvalidArgument(std::string(name) + " must be finite and > 0");
  return Status::Ok();
}

// The detector's verdict of the window, when detail_json carries one. A
// window that is not ok on a tile the detector's sequential test has
// condemned ("judgement": "broken") is a broken window (v4): the test has
// already summed the run of suspect windows that condemned the tile, and a
// further suspect window adds to that sum rather than reading as "no
// evidence either way". `condemns`: the window in which the test crossed
// ("condemns": true, v5); `by_observations`: its per-observation test
// crossed there ("observations_condemn" true), on a window the window test
// judged too ("window_judged" true, v6) or, with
// `thin_windows` (v7), on any window: that test weighs its data whatever
// the window's size, and counts a stray patch seen again as one place.
struct DetectorVerdict {
  std::string evidence;
  bool condemns = false;
  bool by_observations = false;
  bool thin_crossing = false;  // by_observations on a window the window test did not judge (v7)
  ReportAssessment::JudgedEvidence judged = ReportAssessment::JudgedEvidence::kNone;
};

// The detector writes a flat object of about 600 bytes. Every fusion of a
// tile parses all its reports' details, so a stored detail beyond this (the
// store takes up to 1 MB) is not read for a verdict: it would multiply the
// cost of every later upload to the tile.
constexpr std::size_t kMaxVerdictDetailBytes = 64u << 10;

std::optional<DetectorVerdict> detector_verdict(const std::string& detail_json, bool thin_windows) {
  if (detail_json.empty() || detail_json.size() > kMaxVerdictDetailBytes) return std::nullopt;
  // Only top-level members are read: nested values are dropped as they are
  // parsed, so a deeply nested detail costs no DOM.
  const nlohmann::json::parser_callback_t top_level_only = [](int depth, nlohmann::json::parse_event_t event,
                                                              nlohmann::json&) {
    return depth <= 1 || (event != nlohmann::json::parse_event_t::object_start &&
                          event != nlohmann::json::parse_event_t::array_start);
  };
  const nlohmann::json j = nlohmann::json::parse(detail_json, top_level_only, /*allow_exceptions=*/false);
  if (!j.is_object()) return std::nullopt;
  const auto it = j.find("evidence");
  if (it == j.end() || !it->is_string()) return std::nullopt;
  DetectorVerdict v{it->get<std::string>()};
  if (v.evidence != "ok" && v.evidence != "suspect" && v.evidence != "broken") return std::nullopt;
  const auto judged = j.find("window_judged");
  const bool window_judged = judged != j.end() && judged->is_boolean() && judged->get<bool>();
  if (window_judged) {
    using E = ReportAssessment::JudgedEvidence;
    v.judged = v.evidence == "ok" ? E::kOk : v.evidence == "suspect" ? E::kSuspect : E::kBroken;
  }
  const auto judgement = j.find("judgement");
  if (v.evidence == "suspect" && judgement != j.end() && judgement->is_string() &&
      judgement->get_ref<const std::string&>() == "broken") {
    v.evidence = "broken";
  }
  const auto condemns = j.find("condemns");
  v.condemns = v.evidence == "broken" && condemns != j.end() && condemns->is_boolean() && condemns->get<bool>();
  const auto by_observations = j.find("observations_condemn");
  v.by_observations = v.condemns && by_observations != j.end() && by_observations->is_boolean() &&
                      by_observations->get<bool>() && (window_judged || thin_windows);
  v.thin_crossing = v.by_observations && !window_judged;
  return v;
}

}  // namespace

double BreakageCue::ramp(double value) const {
  if (!std::isfinite(value)) return 0.0;  // an absent measurement is no evidence
  return clamp01((value - healthy) / (broken - healthy));
}

Status ValidityFusionSettings::validate() const {
  FLEETMAP_RETURN_IF_ERROR(check_cue(inlier, "inlier"));
  FLEETMAP_RETURN_IF_ERROR(check_cue(unexplained, "unexplained"));
  FLEETMAP_RETURN_IF_ERROR(check_cue(free_space, "free_space"));
  FLEETMAP_RETURN_IF_ERROR(check_cue(pose_disagreement, "pose_disagreement"));
  for (const double v : {verdict_suspect, verdict_broken}) {
    if (!std::isfinite(v) || v < 0.0 || v > 1.0) return InvalidArgument("verdict breakages must lie in [0, 1]");
  }
  if (verdict_suspect > verdict_broken) return InvalidArgument("verdict_suspect must not exceed verdict_broken");
  FLEETMAP_RETURN_IF_ERROR(check_positive(pose_std_ref_m, "pose_std_ref_m"));
  FLEETMAP_RETURN_IF_ERROR(check_positive(points_ref, "points_ref"));
  FLEETMAP_RETURN_IF_ERROR(check_positive(half_life_s, "half_life_s"));
  if (!std::isfinite(max_clock_ahead_s) || max_clock_ahead_s < 0.0) {
    return InvalidArgument("max_clock_ahead_s must be finite and >= 0");
  }
  if (!std::isfinite(prior_weight) || prior_weight < 0.0) {
    return InvalidArgument("prior_weight must be finite and >= 0");
  }
  if (!(flag_below > 0.0 && flag_below < unflag_above && unflag_above < 1.0)) {
    return InvalidArgument("need 0 < flag_below < unflag_above < 1 (hysteresis band)");
  }
  if (min_reports < 1) return InvalidArgument("min_reports must be >= 1");
  if (!std::isfinite(condemning_report_weight) || condemning_report_weight < 1.0) {
    return InvalidArgument("condemning_report_weight must be finite and >= 1");
  }
  if (!std::isfinite(condemn_breakage) || condemn_breakage <= 0.0 || condemn_breakage > 1.0 ||
      !std::isfinite(supersede_s) || supersede_s < 0.0) {
    return InvalidArgument("condemn_breakage must lie in (0, 1] and supersede_s be finite and >= 0");
  }
  if (!std::isfinite(min_report_quality) || min_report_quality < 0.0 || min_report_quality > 1.0) {
    return InvalidArgument("min_report_quality must lie in [0, 1]");
  }
  return Status::Ok();
}

bool report_is_for_head(const MismatchReport& report, const TileHeadRef& head) {
  if (report.received_unix_ms < head.reports_since_received_unix_ms) return false;
  if (report.tile_version > 0) return report.tile_version == head.version;
  // Unknown version: it can only have been about the head if it reached the
  // store after the head existed. A tile without a head (version 0) takes
  // reports of unknown version only.
  if (head.version == 0) return true;
  return report.received_unix_ms >= head.created_unix_ms;
}

ReportAssessment assess_report(const MismatchReport& r, const TileHeadRef& head, const ValidityFusionSettings& s) {
  ReportAssessment a;
  a.counts_for_version = report_is_for_head(r, head);
  // Step 1: noisy-OR of the cues (each cue alone can say at most its strength).
  double intact = 1.0;
  const std::optional<DetectorVerdict> verdict =
      s.use_detector_verdict ? detector_verdict(r.detail_json, s.observations_condemn_on_thin_windows) : std::nullopt;
  if (verdict) {
    const std::string& e = verdict->evidence;
    intact *= 1.0 - (e == "broken" ? s.verdict_broken : e == "suspect" ? s.verdict_suspect : 0.0);
    if (verdict->condemns) a.reports = s.condemning_report_weight;
    a.condemns = verdict->by_observations;
    a.thin_crossing = verdict->thin_crossing;
    a.judged = verdict->judged;
  } else {
    intact *= 1.0 - s.inlier.strength * s.inlier.ramp(r.inlier_ratio);
    intact *= 1.0 - s.unexplained.strength * s.unexplained.ramp(r.unexplained_ratio);
    intact *= 1.0 - s.free_space.strength * s.free_space.ramp(r.free_space_violation_ratio);
  }
  intact *= 1.0 - s.pose_disagreement.strength * s.pose_disagreement.ramp(r.pose_disagreement_m);
  a.breakage = clamp01(1.0 - intact);
  // Step 2: quality. A Cauchy-like fall-off in pose std: a robot at the
  // reference std weighs 1/2, one lost by 4x the reference 1/17.
  const double std_ratio = std::isfinite(r.pose_std_m) ? r.pose_std_m / s.pose_std_ref_m : 1e9;
  const double pose_quality = 1.0 / (1.0 + std_ratio * std_ratio);
  const double n = static_cast<double>(r.points_in_tile);
  // A verdict of the per-observation test has already weighed how much the
  // robot saw (its ratios grow with the rays and points): its few points do
  // not discount it again (v6). The window test's verdict has not (ratios
  // of windows of any size above min_points): it is discounted as before.
  const double point_quality = a.condemns ? 1.0 : n / (n + s.points_ref);
  a.quality = clamp01(pose_quality * point_quality);
  return a;
}

TileValidityAccumulator::TileValidityAccumulator(TileHeadRef head, ValidityFusionSettings settings)
    : head_(head), settings_(std::move(settings)) {}

bool TileValidityAccumulator::superseded(const std::string& robot, std::int64_t t_ms, double breakage) const {
  if (!(settings_.supersede_s > 0.0) || breakage >= settings_.condemn_breakage) return false;
  const double window_ms = 1000.0 * settings_.supersede_s;
  return std::any_of(verdicts_.begin(), verdicts_.end(), [&](const auto& v) {
    return v.first == robot && t_ms < v.second && static_cast<double>(v.second - t_ms) <= window_ms;
  });
}

void TileValidityAccumulator::remove_contribution(const Contribution& c) {
  TileFusionResult& out = result_;
  const double dt_s =
      (static_cast<double>(out.newest_observed_unix_ms) - static_cast<double>(c.observed_unix_ms)) / 1000.0;
  const double w = c.quality * c.reports * std::exp2(-dt_s / settings_.half_life_s);
  sum_w_ = std::max(0.0, sum_w_ - w);
  sum_w_intact_ = std::max(0.0, sum_w_intact_ - w * (1.0 - c.breakage));
  sum_w_breakage_ = std::max(0.0, sum_w_breakage_ - w * c.breakage);
  if (c.strong) {
    strong_reports_ = std::max(0.0, strong_reports_ - c.reports);
    out.points -= std::min(out.points, c.points);
  } else {
    --out.reports_low_quality;
  }
  --out.reports_counted;
  ++out.reports_superseded;
}

void TileValidityAccumulator::withdraw(const StandingCrossing& c) {
  TileFusionResult& out = result_;
  const double dt_s =
      (static_cast<double>(out.newest_observed_unix_ms) - static_cast<double>(c.observed_unix_ms)) / 1000.0;
  const double decay = c.reports * std::exp2(-dt_s / settings_.half_life_s);
  const double dw = (c.withdrawn_quality - c.quality) * decay;  // <= 0: the points' discount comes back
  sum_w_ = std::max(0.0, sum_w_ + dw);
  sum_w_intact_ = std::max(0.0, sum_w_intact_ + dw * (1.0 - c.breakage));
  sum_w_breakage_ = std::max(0.0, sum_w_breakage_ + dw * c.breakage);
  if (c.quality >= settings_.min_report_quality) {
    --condemned_;
    if (c.withdrawn_quality < settings_.min_report_quality) {
      strong_reports_ = std::max(0.0, strong_reports_ - c.reports);
      out.points -= std::min(out.points, c.points);
      ++out.reports_low_quality;
    }
  }
}

bool TileValidityAccumulator::decide_standing(const std::string& robot, std::int64_t t_ms,
                                              ReportAssessment::JudgedEvidence judged) {
  using E = ReportAssessment::JudgedEvidence;
  if (standing_.empty() || (judged != E::kOk && judged != E::kBroken)) return false;
  const double window_ms = 1000.0 * settings_.supersede_s;
  bool withdrew = false;
  auto decided = [&](const StandingCrossing& c) {
    return c.robot_id == robot && c.observed_unix_ms < t_ms &&
           static_cast<double>(t_ms - c.observed_unix_ms) <= window_ms;
  };
  for (const StandingCrossing& c : standing_) {
    if (decided(c) && judged == E::kOk) {
      withdraw(c);
      withdrew = true;
    }
  }
  standing_.erase(std::remove_if(standing_.begin(), standing_.end(), decided), standing_.end());
  return withdrew;
}

void TileValidityAccumulator::update_score() {
  TileFusionResult& out = result_;
  // Step 4: weighted mean with the survey's prior as one intact pseudo-report.
  const double denominator = settings_.prior_weight + sum_w_;
  out.score = denominator > 0.0 ? clamp01((settings_.prior_weight + sum_w_intact_) / denominator) : 1.0;
  out.weight = sum_w_;
  out.mean_breakage = sum_w_ > 0.0 ? sum_w_breakage_ / sum_w_ : 0.0;
}

bool TileValidityAccumulator::add(const MismatchReport& report) {
  return add_assessed(report.id, judged_observed_unix_ms(report, settings_), report.robot_id, report.points_in_tile,
                      assess_report(report, head_, settings_));
}

bool TileValidityAccumulator::add_assessed(std::int64_t report_id, std::int64_t t_obs, const std::string& robot_id,
                                           std::uint64_t points_in_tile, const ReportAssessment& a) {
  TileFusionResult& out = result_;
  ++out.reports_total;
  out.last_report_id = std::max(out.last_report_id, report_id);
  if (!a.counts_for_version) {
    ++out.reports_other_version;
    return false;
  }
  // Step 3a: a window its own robot has since judged broken (it can only be
  // older than the newest counted report, so the decay below is unaffected).
  if (superseded(robot_id, t_obs, a.breakage)) {
    ++out.reports_superseded;
    return false;
  }
  ++out.reports_counted;

  // Step 3: keep the sums decayed to the newest observation so far. A newer
  // report ages everything before it; an older one enters with its own age.
  const double t_ms = static_cast<double>(t_obs);
  double age_factor = 1.0;
  if (!any_counted_) {
    out.newest_observed_unix_ms = t_obs;
    any_counted_ = true;
  } else if (t_obs > out.newest_observed_unix_ms) {
    const double dt_s = (t_ms - static_cast<double>(out.newest_observed_unix_ms)) / 1000.0;
    const double shrink = std::exp2(-dt_s / settings_.half_life_s);
    sum_w_ *= shrink;
    sum_w_intact_ *= shrink;
    sum_w_breakage_ *= shrink;
    out.newest_observed_unix_ms = t_obs;
  } else {
    const double dt_s = (static_cast<double>(out.newest_observed_unix_ms) - t_ms) / 1000.0;
    age_factor = std::exp2(-dt_s / settings_.half_life_s);
  }
  // Step 3c: this judged window decides its robot's standing thin
  // crossings (withdrawn at the age of the newest report, so before it is
  // folded in).
  const bool withdrew = settings_.thin_crossings_withdrawn_by_ok_windows && decide_standing(robot_id, t_obs, a.judged);
  const double w = a.quality * a.reports * age_factor;
  sum_w_ += w;
  sum_w_intact_ += w * (1.0 - a.breakage);
  sum_w_breakage_ += w * a.breakage;

  const bool strong = a.quality >= settings_.min_report_quality;
  if (strong) {
    strong_reports_ += a.reports;
    out.points += points_in_tile;
    if (a.condemns) ++condemned_;
  } else {
    ++out.reports_low_quality;
  }
  if (settings_.thin_crossings_withdrawn_by_ok_windows && a.thin_crossing) {
    const double n = static_cast<double>(points_in_tile);
    standing_.push_back({robot_id, t_obs, a.quality, a.quality * n / (n + settings_.points_ref), a.reports, a.breakage,
                         points_in_tile});
  }
  const auto robot = std::lower_bound(robots_.begin(), robots_.end(), robot_id);
  if (robot == robots_.end() || *robot != robot_id) robots_.insert(robot, robot_id);
  out.robots = robots_.size();

  if (settings_.supersede_s > 0.0) {
    if (a.breakage < settings_.condemn_breakage) {
      weak_.push_back({robot_id, t_obs, a.quality, a.reports, a.breakage, points_in_tile, strong});
    } else {
      // Step 3a: this verdict ends the robot's weaker windows of the pass.
      verdicts_.emplace_back(robot_id, t_obs);
      const double window_ms = 1000.0 * settings_.supersede_s;
      auto ends = [&](const Contribution& c) {
        return c.robot_id == robot_id && c.observed_unix_ms < t_obs &&
               static_cast<double>(t_obs - c.observed_unix_ms) <= window_ms;
      };
      for (const Contribution& c : weak_) {
        if (ends(c)) remove_contribution(c);
      }
      weak_.erase(std::remove_if(weak_.begin(), weak_.end(), ends), weak_.end());
    }
  }
  update_score();

  // Step 6: hysteresis.
  const bool enough = strong_reports_ >= static_cast<double>(settings_.min_reports) - 1e-9 &&
                      (out.points >= settings_.min_points || condemned_ > 0);
  const bool flags = enough && out.score < settings_.flag_below;
  // Step 3c: a flag raised while a thin crossing stood, once no crossing
  // stands, stays only if the evidence without it flags the tile.
  if (out.flagged && withdrew && flag_rests_on_standing_ && standing_.empty()) {
    flag_rests_on_standing_ = false;
    if (!flags) {
      out.flagged = false;
      out.flagged_at_observed_unix_ms.reset();
      out.flagged_by_report_id.reset();
      return true;
    }
  }
  if (!out.flagged && flags) {
    out.flagged = true;
    flag_rests_on_standing_ = !standing_.empty();
    out.flagged_at_observed_unix_ms = t_obs;
    out.flagged_by_report_id = report_id;
    return true;
  }
  if (out.flagged && out.score > settings_.unflag_above) {
    out.flagged = false;
    out.flagged_at_observed_unix_ms.reset();
    out.flagged_by_report_id.reset();
    return true;
  }
  return false;
}

std::int64_t judged_observed_unix_ms(const MismatchReport& report, const ValidityFusionSettings& settings) {
  if (report.received_unix_ms <= 0) return report.observed_unix_ms;  // not from a store: no server clock to judge by
  const double ahead_ms = static_cast<double>(report.observed_unix_ms) - static_cast<double>(report.received_unix_ms);
  return ahead_ms > 1000.0 * settings.max_clock_ahead_s ? report.received_unix_ms : report.observed_unix_ms;
}

TileReportFusion::TileReportFusion(TileHeadRef head, ValidityFusionSettings settings)
    : head_(head), settings_(std::move(settings)), accumulator_(head_, settings_) {}

void TileReportFusion::add(const MismatchReport& report) {
  const ReportAssessment a = assess_report(report, head_, settings_);
  const std::int64_t t_obs = judged_observed_unix_ms(report, settings_);
  // A report that does not count only moves counters, whatever its order.
  if (!a.counts_for_version) {
    accumulator_.add_assessed(report.id, t_obs, report.robot_id, report.points_in_tile, a);
    return;
  }
  const auto [it, inserted] = robot_index_.try_emplace(report.robot_id, static_cast<std::uint32_t>(robot_ids_.size()));
  if (inserted) robot_ids_.push_back(report.robot_id);
  held_.push_back(HeldReport{t_obs, report.id, report.points_in_tile, a, it->second});
}

TileFusionResult TileReportFusion::finish() && {
  // Step 6's hysteresis follows observed order; stable, so equal keys keep the order they came in.
  std::stable_sort(held_.begin(), held_.end(), [](const HeldReport& a, const HeldReport& b) {
    if (a.judged_observed_unix_ms != b.judged_observed_unix_ms) {
      return a.judged_observed_unix_ms < b.judged_observed_unix_ms;
    }
    return a.id < b.id;
  });
  for (const HeldReport& r : held_) {
    accumulator_.add_assessed(r.id, r.judged_observed_unix_ms, robot_ids_[r.robot], r.points_in_tile, r.assessment);
  }
  return accumulator_.result();
}

TileFusionResult fuse_tile_reports(const std::vector<MismatchReport>& reports, const TileHeadRef& head,
                                   const ValidityFusionSettings& settings) {
  TileReportFusion fusion(head, settings);
  for (const MismatchReport& r : reports) fusion.add(r);
  return std::move(fusion).finish();
}

}  // namespace fleetmap
