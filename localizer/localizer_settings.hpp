// LocalizerSettings: everything a Localizer is configured with, one struct
// per shared part (filter, matcher, map window, GNSS guard, recovery,
// mismatch monitor) and the method-specific tuning as plain fields.
// localizer_pipeline.hpp includes this header.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>

#include "localizer/divergence_detector.hpp"
#include "localizer/gnss_measurement.hpp"
#include "localizer/gnss_multipath_guard.hpp"
#include "localizer/imu_sample_gate.hpp"
#include "localizer/localizer_method.hpp"
#include "localizer/map_target_manager.hpp"
#include "localizer/ndt_matcher.hpp"
#include "localizer/relocalizer.hpp"
#include "localizer/scan_preparation.hpp"
#include "localizer/tile_mismatch_monitor.hpp"
#include "localizer/ukf.hpp"

namespace fleetmap {

struct LocalizerSettings {
  LocalizerMethod method = LocalizerMethod::kNdtPlusPlus;
  Eigen::Isometry3d T_base_imu = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_base_lidar = Eigen::Isometry3d::Identity();
  Eigen::Vector3d gnss_lever_arm_base_m = Eigen::Vector3d::Zero();
  double sweep_period_s = 0.1;

  UkfSettings ukf;
  // IMU samples beyond physical limits or jumping from their neighbours are
  // dropped before they reach the filter (imu_sample_gate.hpp).
  ImuGateSettings imu_gate;
  GnssConversionSettings gnss;
  NdtMatcherSettings ndt;
  // 1 m cells with 5 m and 2 m levels composed from them: the coarse levels
  // widen the basin of convergence, the fine one gives the accuracy
  // (coarse-to-fine NDT, Magnusson 2009; basin and speed measured by
  // tools/bench/ndt_bench.cpp, docs/results.md).
  NdtVoxelSettings voxel = NdtVoxelSettings::with_coarse_factors(1.0, {5, 2});
  MapWindowSettings window;
  ScanFilterSettings scan;
  RelocalizationSettings relocalization;
  DivergenceSettings divergence;
  // NDT+ resets at once on a jump (the paper's rule), each GNSS fix judged
  // alone.
  DivergenceSettings ndt_plus_divergence{0.0, 0.3, 1e9, 0.25, 1.0, 0.15, 5.0, 3.0, 10.0, 0.0, 1, 1};
  // NDT+ resets: first one match from the GNSS pose, kept when it scores
  // at least this fraction of the recent tracking score per point (a full
  // search only when it does not). After a reset that GNSS asked for, GNSS
  // alone cannot ask again for ndt_plus_gnss_holdoff_s: in a multipath burst
  // the fix stays metres off for many seconds, and resetting onto the map
  // every scan only repeats the same search (hysteresis).
  double ndt_plus_quick_reset_score_ratio = 0.9;
  double ndt_plus_gnss_holdoff_s = 10.0;

  // The Hessian covariance treats scan points as independent, which they are
  // not (neighbouring points see the same surface): it is scaled by this
  // factor and floored before it enters the filter.
  double ndt_covariance_scale = 50.0;
  double ndt_min_std_m = 0.01;
  double ndt_min_std_rad = 0.001;
  // Degeneracy-aware measurement noise (ndt_matcher.hpp,
  // ndt_translation_degeneracy; Zhang, Kaess & Singh 2016): translation
  // eigen-directions of the Hessian weaker than this fraction of the
  // strongest get at least ndt_degenerate_std_m of std along them, so the
  // filter carries its IMU and GNSS estimate along a featureless street
  // instead of a match pinned to its own prediction. ndt++: wide, because
  // the match says next to nothing there and GNSS must win. ndt++w:
  // narrow, because its wheel speed already carries the filter along the
  // street and the match only smooths it. A recovery search corrects the
  // pose only across such directions. (The figures behind both values:
  // docs/results.md, "History".)
  double ndt_degenerate_eigen_ratio = 0.05;
  double ndt_degenerate_std_m = 3.0;
  double ndt_wheel_degenerate_std_m = 0.2;
  double ndt_gate_nis = 200.0;  // χ²(6) gate against a single wild match; the detector handles the rest
  // Tracking from a confident prediction matches on the finest level only:
  // when the predicted position's std (the three axes together) is below
  // ndt_fine_only_max_std_m and the orientation's below
  // ndt_fine_only_max_std_rad. Three of these sigmas stay inside the
  // coarse levels' own early exit (NdtMatcherSettings::coarse_skip_*), so
  // the coarse levels would only confirm the guess; they are for widening
  // the basin (start-up, recovery, a filter that lost confidence). 0: never.
  double ndt_fine_only_max_std_m = 0.05;
  double ndt_fine_only_max_std_rad = 0.005;
  // Recovery (ndt++, ndt++w). Lost: this many scans in a row without a
  // usable match, then a search around the filter's own (IMU-propagated)
  // pose, lost_search_sigmas of its position std wide, at most
  // lost_max_radius_m, retried every lost_retry_scans until it succeeds.
  int lost_after_scans = 10;
  int lost_retry_scans = 5;
  double lost_search_sigmas = 3.0;
  double lost_max_radius_m = 6.0;
  // While the divergence alarm is up, a recovery search every this many scans.
  int recovery_retry_scans = 10;
  // A search winner replaces a usable current match only if it scores this
  // much better (prediction search), or at least this fraction of it (GNSS
  // search, when GNSS has disagreed for most of its window).
  double recovery_score_margin = 1.02;
  double gnss_reset_score_ratio = 0.95;
  // Wheel speed and the non-holonomic constraint (ndt++w).
  double wheel_std_mps = 0.05;
  double nonholonomic_std_mps = 0.05;
  // GNSS in the filter (ndt++, ndt++w): a position measurement with the
  // receiver's bias as a filter state, learnt wherever the map holds the
  // pose (the paper measured a steady −0.46 m). The reported std is
  // inflated because consecutive fixes are correlated (5 Hz, slow bias):
  // ndt++w, which has wheel speed, by gnss_std_inflation; ndt++, for which
  // GNSS is the only position along a featureless street, by
  // ndt_plus_plus_gnss_std_inflation (the paper's "GNSS data is still used
  // to avoid instabilities"; the "carry on with the rest of the
  // map, IMU and GNSS" where the map is broken). Height is left to the map.
  // In ndt++ a fix is skipped as multipath when its innovation steps away
  // or disagrees where the filter is sure (gnss_multipath_guard.hpp).
  double gnss_std_inflation = 3.0;
  double ndt_plus_plus_gnss_std_inflation = 1.5;
  double gnss_gate_nis = 16.0;
  GnssMultipathSettings gnss_multipath;
  // ndt++: fixes the guard takes but the gate refuses for this long widen
  // the filter's position variance (a filter sure of a wrong position).
  double gnss_lockout_s = 10.0;
  // Stationary detection (imu method): over the last window, gyro norm and
  // accelerometer spread below these bounds, for at least stationary_min_s.
  double stationary_window_s = 0.5;
  double stationary_gyro_radps = 0.02;
  double stationary_accel_std_mps2 = 0.05;
  double stationary_wheel_mps = 0.05;
  double stationary_min_s = 1.0;
  double gnss_outage_s = 1.0;
  double scan_gap_s = 0.25;
  std::size_t min_target_cells = 200;
  bool wait_for_tiles = true;  // replays: block on tile loads (deterministic output)
  // Map-mismatch detection (ndt++, ndt++w): tiles in view are judged after
  // each match (tile_mismatch_monitor.hpp); reports go to the report sink,
  // and tiles judged broken are left out of the match until they look
  // consistent again or a new version loads.
  bool detect_mismatch = false;
  bool exclude_broken_tiles = true;
  // Judge each scan on a worker thread while the next one is matched
  // (mismatch_hooks.hpp): the same outputs as in order, the pose out before
  // the judgement, both cores busy.
  bool overlap_mismatch = true;
  TileMismatchSettings mismatch;

  Status validate() const;
};

}  // namespace fleetmap
