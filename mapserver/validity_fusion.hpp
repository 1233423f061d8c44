// Validity fusion: the rule that turns mismatch reports (storage/tile_store.hpp
// MismatchReport) from any number of robots into one tile's validity score and
// repair flag. Pure: reports in, score out; no store, no clock. The rule, its
// numbers and why are in docs/validity.md; in short:
//
//  1. Breakage b in [0, 1] per report: each cue (inlier deficit, unexplained
//     scan points, free-space violations, NDT-vs-GNSS/IMU disagreement) is
//     ramped linearly from its "healthy" to its "broken" value, scaled by the
//     cue's strength, and the cues are combined by noisy-OR,
//     b = 1 - prod_i (1 - s_i * r_i), so independent symptoms reinforce.
//     When the report carries the robot detector's verdict of the window
//     (detail_json "evidence"), that verdict replaces the three map cues.
//  2. Quality q in [0, 1]: q = 1 / (1 + (pose_std / pose_std_ref)^2)
//                             * n / (n + points_ref)
//     — a lost robot (large pose std) or a glimpse (few points) weighs little.
//  3. Age: weight w = q * 2^(-(t_newest - t) / half_life), t = observed time.
//     Ages are measured against the tile's newest counted report, never the
//     wall clock: a score only moves when evidence arrives, a replay of an
//     old recording scores exactly as it did live, and fresh evidence always
//     outweighs old. A report's time is judged against the server's clock
//     first: one observed more than max_clock_ahead_s after the store
//     received it counts as observed when it was received (a robot's clock
//     a year ahead would otherwise age every other report to nothing).
//  3a. A robot's own verdict supersedes its earlier windows of the pass: a
//     report with breakage >= condemn_breakage (the robot's detector judged
//     the tile broken) removes the same robot's weaker reports observed in
//     the supersede_s before it. The detector's sequential test has already
//     weighed those windows (they saw the part of the tile in view while
//     the robot approached), so they are not independent evidence against
//     it; other robots' reports, and the robot's own from other passes,
//     still count in full.
//  3b. The robot's condemning window (its sequential test crossed there,
//     detail_json "condemns": true) counts as condemning_report_weight
//     reports (v5): the test summed that much evidence, and 3a removes the
//     windows it summed. When the robot's per-observation test condemned
//     ("observations_condemn": true), on any window, judged by the window
//     test or too thin for it (v7, opt-in; the default v6 requires
//     "window_judged"), its
//     quality is its pose term alone, and min_points does not apply to it:
//     that test has weighed how much the robot saw, rays included, and a
//     tile condemned from afar on few points was otherwise flagged only
//     when a judged window arrived, 0.5-19 s later. A condemnation by the
//     window test alone is discounted for its points as any report
//     (docs/validity.md).
//  3c. Such a thin crossing (v7, opt-in) stands until its robot's next
//     judged window of the tile in the pass (v8): an ok one withdraws it (weighed as v6
//     weighs it from then on; a flag it raised stays only if the evidence
//     without it flags the tile), a broken one keeps it. The test assumes
//     the places it counts are static; a slow mover far off breaks that.
//  4. Score = (w0 * 1 + sum w (1 - b)) / (w0 + sum w): a weighted mean of
//     "intact" evidence with a prior pseudo-report of weight w0 for the
//     survey, so a single report can never push the score below 0.5.
//  5. Version: only reports against the tile's current head version count (a
//     repaired or rolled-back version starts fresh). Version 0 ("unknown") counts
//     when the report was received after the head was created. Reports received
//     before an operator's verdict on the tile do not count either.
//  6. Flag with hysteresis, evaluated after every report in observed order:
//     flag when score < flag_below and enough evidence (>= min_reports reports
//     of quality >= min_report_quality, >= min_points points); unflag when
//     score > unflag_above. The outcome depends only on the reports, never on
//     the order they were uploaded in or on what was stored before.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

// A cue's linear ramp: 0 at `healthy`, 1 at `broken` (either order), scaled
// by `strength`, the most this cue alone can say (noisy-OR weight).
struct BreakageCue {
  double healthy = 0.0;
  double broken = 1.0;
  double strength = 1.0;
  // Ramp value r in [0, 1] for a measured value.
  double ramp(double value) const;
};

struct ValidityFusionSettings {
  // Breakage cues (step 1). Defaults in docs/validity.md: the unexplained and
  // free-space ramps run from the mismatch detector's "suspect" to its
  // "broken" thresholds (localizer/tile_mismatch_monitor.hpp), so a window the
  // detector calls broken is strong evidence and a suspect one is weak.
  BreakageCue inlier{0.70, 0.35, 0.8};             // inlier_ratio: low is bad
  BreakageCue unexplained{0.12, 0.25, 0.9};        // unexplained_ratio: high is bad
  BreakageCue free_space{0.10, 0.25, 0.9};         // free_space_violation_ratio: high is bad
  BreakageCue pose_disagreement{0.30, 1.50, 0.5};  // pose_disagreement_m: a robot-level symptom, weaker

  // Step 1 from the robot's own verdict: a report whose detail_json carries
  // the detector's judgement of the window ("evidence": "ok" | "suspect" |
  // "broken", localizer/tile_mismatch_monitor.hpp) is judged by it instead
  // of by the three map cues above: the detector combines symptoms a ratio
  // does not carry (new static structure counted in points, violations
  // that need enough rays) with thresholds tuned on its own cues. The pose
  // disagreement cue still applies. Reports without a verdict (other
  // clients) fall back to the ratio cues. A suspect window on a tile the
  // detector has condemned ("judgement": "broken", its sequential test)
  // counts as broken (v4). Only details of at most 64 KB are read for a
  // verdict, and only their top-level members.
  bool use_detector_verdict = true;
  // Breakage of a suspect window: close to "no evidence either way". Any
  // number of them alone never flags (the mean stays above 0.55), and after
  // a verdict a run of them does not clear the tile as ok windows would: a
  // tile whose windows stay suspect is not shown to be intact (sim800c's
  // (-2,4), noise-corrupted, saw 6 broken then 57 suspect windows; at 0.3
  // they read as 70 % intact and unflagged it).
  double verdict_suspect = 0.45;
  double verdict_broken = 0.95;  // of a broken one: two flag a tile

  // Quality (step 2).
  double pose_std_ref_m = 0.25;  // pose std at which a report weighs half
  double points_ref = 50.0;      // points_in_tile at which a report weighs half

  // Age (step 3).
  double half_life_s = 2.0 * 86400.0;
  // How far a report's observed time may lie after its received time (the
  // store's clock) before it is taken as received then. A few minutes covers
  // unsynchronised robot clocks and upload delays; within it, a clock ahead
  // gains a report at most 2^(300 s / half_life_s), 0.1 %, of weight.
  double max_clock_ahead_s = 300.0;

  // Supersession (step 3a): a report this broken ends the same robot's
  // weaker reports of the last supersede_s (0 turns it off).
  double condemn_breakage = 0.9;
  double supersede_s = 60.0;

  // Step 3b (v5): the report of the window in which the robot's sequential
  // test condemned the tile ("condemns": true) counts as this many reports,
  // in weight and toward min_reports: the test crossed on at least two
  // broken windows' worth of evidence (TileMismatchSettings::
  // condemn_evidence), whose own reports step 3a removes.
  double condemning_report_weight = 2.0;
  // Step 3b (v7): a crossing of the per-observation test on a window too
  // thin for the window test ("window_judged" false) is weighed as one on a
  // judged window: pose term alone, not held by min_points. The test's
  // log-likelihood ratios weigh every window's rays and points, however
  // few, and a place it has counted adds nothing when seen again (session
  // 15). On (v8, with step 3c): the detector's level-place and
  // persistence rules leave slow movers far off no thin crossing, and
  // step 3c withdraws one the next judged window finds ok. false: the v6
  // rule (discounted for the thin window's points, held until a judged
  // window that is not ok arrives, 1.5-19 s later).
  bool observations_condemn_on_thin_windows = true;
  // Step 3c (v8): such a thin crossing stands until the same robot's next
  // judged window of the tile in the pass (supersede_s). If that window's
  // own evidence is ok, the crossing is withdrawn: weighed from then on as
  // v6 weighs it, and a flag it raised stays only if the evidence without
  // it flags the tile; if broken, the crossing stands; a suspect window
  // decides nothing. A thin crossing is a sequential test's verdict on
  // places seen over a few scans; the test assumes those places are static.
  // A slow car or pedestrian 40-55 m away stays in a fine voxel for the
  // few scans the detector's persistence check asks and then leaves it,
  // each new place new evidence: that is what condemned the intact tiles
  // of industrial-intact-s128 and sub-corrupt-s140 (docs/results.md,
  // session 20). The next judged window sees the tile on enough points to
  // tell (the window test), so it decides, as v6 waited for it to, but
  // the flag does not wait. false: v7 (the crossing stands whatever
  // follows).
  bool thin_crossings_withdrawn_by_ok_windows = true;

  // Prior (step 4): the survey's weight, in units of full-quality reports.
  double prior_weight = 1.0;

  // Flags (step 6).
  double flag_below = 0.5;
  double unflag_above = 0.7;
  int min_reports = 2;               // counted reports needed before a flag
  double min_report_quality = 0.25;  // a report below this quality does not count toward min_reports
  std::uint64_t min_points = 100;    // total points_in_tile of counted reports needed before a flag

  // kInvalidArgument naming the field for anything out of range (ramps with
  // healthy == broken, strengths outside [0, 1], flag_below >= unflag_above ...).
  Status validate() const;
};

// The version of the tile that reports are judged against.
struct TileHeadRef {
  std::int64_t version = 0;          // 0: the tile has no head (not in the map)
  std::int64_t created_unix_ms = 0;  // when that version was created
  // Reports received before this (store clock) do not count: an operator's
  // verdict on the tile (PUT .../validity) superseded them. 0: none.
  std::int64_t reports_since_received_unix_ms = 0;
};

// Per-report terms of the rule (steps 1-2), for tests, logs and evidence.
struct ReportAssessment {
  double breakage = 0.0;
  double quality = 0.0;
  double reports = 1.0;   // how many reports this one counts as (step 3b)
  bool condemns = false;  // the robot's per-observation test condemned the tile in this window (3b, v6)
  bool counts_for_version = false;
  // 3c (v8): a crossing on a window too thin for the window test, weighed
  // as `condemns` (its quality when withdrawn is v6's, the points' discount
  // back: quality * n / (n + points_ref)).
  bool thin_crossing = false;
  // The window test's own verdict of the window ("evidence" before a
  // condemned tile's suspect window is read as broken), when it judged the
  // window ("window_judged" true): what decides a standing thin crossing.
  enum class JudgedEvidence : std::uint8_t { kNone, kOk, kSuspect, kBroken };
  JudgedEvidence judged = JudgedEvidence::kNone;
};

ReportAssessment assess_report(const MismatchReport& report, const TileHeadRef& head,
                               const ValidityFusionSettings& settings);
// Whether a report speaks about `head` (step 5).
bool report_is_for_head(const MismatchReport& report, const TileHeadRef& head);

// What the fusion of one tile's reports concluded.
struct TileFusionResult {
  double score = 1.0;
  bool flagged = false;
  std::size_t reports_total = 0;    // handed in
  std::size_t reports_counted = 0;  // for the head version
  std::size_t reports_other_version = 0;
  std::size_t reports_low_quality = 0;  // counted for the version, but below min_report_quality
  std::size_t reports_superseded = 0;   // for the version, but superseded by the robot's own later verdict (3a)
  std::size_t robots = 0;               // distinct robot_id among counted reports
  std::uint64_t points = 0;             // points_in_tile of counted reports of sufficient quality
  double weight = 0.0;                  // sum of decayed weights (excluding the prior)
  double mean_breakage = 0.0;           // weighted mean breakage of counted reports
  std::int64_t newest_observed_unix_ms = 0;
  std::int64_t last_report_id = 0;  // largest id among all reports handed in
  // The report whose evidence last switched the flag on (in observed order),
  // while the tile is flagged: when and by which report it crossed.
  std::optional<std::int64_t> flagged_at_observed_unix_ms;
  std::optional<std::int64_t> flagged_by_report_id;
};

// Incremental form of the rule: add reports one by one and read the state
// after each. The sums are kept decayed to the newest observation seen so
// far, so the score after a set of reports does not depend on the order they
// were added in; the flag's path (hysteresis) does, which is why
// fuse_tile_reports() feeds them in observed order (ties by id). The
// detection scorer uses it directly to time when a tile first crossed.
class TileValidityAccumulator {
 public:
  TileValidityAccumulator(TileHeadRef head, ValidityFusionSettings settings);

  // Folds one report in. Returns true when the flag changed.
  bool add(const MismatchReport& report);
  // The same for a report already assessed (assess_report against this
  // accumulator's head and settings) and timed (judged_observed_unix_ms).
  bool add_assessed(std::int64_t report_id, std::int64_t judged_observed_unix_ms, const std::string& robot_id,
                    std::uint64_t points_in_tile, const ReportAssessment& assessment);

  const TileFusionResult& result() const { return result_; }

 private:
  // One counted report's terms, kept so a later verdict of the same robot can take them out again (3a).
  struct Contribution {
    std::string robot_id;
    std::int64_t observed_unix_ms = 0;
    double quality = 0.0;
    double reports = 1.0;  // how many reports it counts as (ReportAssessment::reports)
    double breakage = 0.0;
    std::uint64_t points = 0;
    bool strong = false;  // quality >= min_report_quality
  };
  // A thin crossing not yet decided by its robot's next judged window (3c).
  struct StandingCrossing {
    std::string robot_id;
    std::int64_t observed_unix_ms = 0;
    double quality = 0.0;  // as weighed now (v7)
    double withdrawn_quality = 0.0;
    double reports = 1.0;
    double breakage = 0.0;
    std::uint64_t points = 0;
  };
  // Step 3c: decides the robot's standing thin crossings by its judged
  // window at t_ms; returns whether one was withdrawn.
  bool decide_standing(const std::string& robot, std::int64_t t_ms, ReportAssessment::JudgedEvidence judged);
  void withdraw(const StandingCrossing& c);
  // Whether a report of `robot` observed at t_ms falls in the supersede_s before one of its verdicts.
  bool superseded(const std::string& robot, std::int64_t t_ms, double breakage) const;
  void remove_contribution(const Contribution& c);
  void update_score();

  TileHeadRef head_;
  ValidityFusionSettings settings_;
  TileFusionResult result_;
  std::vector<Contribution> weak_;  // counted reports below condemn_breakage (candidates for 3a)
  std::vector<std::pair<std::string, std::int64_t>> verdicts_;  // (robot, observed ms) of condemning reports
  // Sums decayed to the newest counted observation time (steps 3-4).
  double sum_w_ = 0.0;
  double sum_w_intact_ = 0.0;
  double sum_w_breakage_ = 0.0;
  double strong_reports_ = 0.0;             // counted reports of sufficient quality, condemning ones as several
  int condemned_ = 0;                       // counted condemning reports of quality (3b: min_points does not apply)
  std::vector<StandingCrossing> standing_;  // 3c
  bool flag_rests_on_standing_ = false;     // the flag was raised while a crossing stood (3c)
  std::vector<std::string> robots_;         // sorted, distinct
  bool any_counted_ = false;
};

// The time step 3 ages a report by: its observed time, or its received time
// when the observed one is more than max_clock_ahead_s later (reports not
// from a store, received_unix_ms <= 0, keep their observed time).
std::int64_t judged_observed_unix_ms(const MismatchReport& report, const ValidityFusionSettings& settings);

// The rule over a tile's reports handed in page by page, in any order, with
// the same result as fuse_tile_reports(). Each report is assessed as it is
// added and only those that count for the head (step 5) are kept, reduced to
// their terms (kBytesPerHeldReport each: no strings, no detail) until
// finish() feeds them in observed order; the others only move counters. So a
// fusion's memory follows the head's counted reports, not the tile's whole
// history nor the size of the reports' details.
class TileReportFusion {
 public:
  TileReportFusion(TileHeadRef head, ValidityFusionSettings settings);

  void add(const MismatchReport& report);
  // Counted reports held so far, and distinct robots among them.
  std::size_t held_reports() const { return held_.size(); }
  std::size_t held_robots() const { return robot_ids_.size(); }
  // Sorts the held reports by judged observed time, then id (then the order
  // they were added in), and folds them in.
  TileFusionResult finish() &&;

 private:
  struct HeldReport {
    std::int64_t judged_observed_unix_ms = 0;
    std::int64_t id = 0;
    std::uint64_t points_in_tile = 0;
    ReportAssessment assessment;
    std::uint32_t robot = 0;  // index into robot_ids_
  };

 public:
  static constexpr std::size_t kBytesPerHeldReport = sizeof(HeldReport);

 private:
  TileHeadRef head_;
  ValidityFusionSettings settings_;
  TileValidityAccumulator accumulator_;  // has the uncounted reports already
  std::vector<HeldReport> held_;
  std::vector<std::string> robot_ids_;
  std::unordered_map<std::string, std::uint32_t> robot_index_;
};

// The rule over a tile's reports in any order (sorted by judged observed time, then id).
TileFusionResult fuse_tile_reports(const std::vector<MismatchReport>& reports, const TileHeadRef& head,
                                   const ValidityFusionSettings& settings);

// Version tag written into evidence_json ("rule") so stored scores say which
// rule produced them.
inline constexpr const char* kValidityRuleVersion = "validity-fusion-v8";

}  // namespace fleetmap
