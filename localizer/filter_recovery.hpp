// FilterRecovery: the part of the filtered NDT methods (ndt++, ndt++w) that
// puts a running or starting filter back on the map: how wide to search
// around the filter's own pose, and how a search's winner replaces the
// filter's pose (whole at start-up; later only across the directions the
// winning match constrains, and only in heading, not roll and pitch).
#pragma once

#include "localizer/gnss_multipath_guard.hpp"
#include "localizer/localizer_settings.hpp"
#include "localizer/relocalizer.hpp"
#include "localizer/ukf.hpp"

namespace fleetmap {

class FilterRecovery {
 public:
  // `guard` (may be null): a GNSS guard whose reference follows the
  // filter's position, reset at start-up and shifted with each correction.
  FilterRecovery(const LocalizerSettings& settings, GnssMultipathGuard* guard) : settings_(settings), guard_(guard) {}

  // The filter was (re)initialized from GNSS: the next search is the
  // start-up one (configured yaw range, attitude taken whole).
  void restart();
  // Radius: lost_search_sigmas standard deviations of the filter's
  // horizontal position, between the configured radius and
  // lost_max_radius_m. Yaw: the configured range at start-up (GNSS
  // heading), else the filter's own yaw uncertainty.
  RelocalizationSettings search_around(const ErrorStateUkf& filter) const;
  // Puts the filter on a relocalized pose (position and attitude replaced,
  // their covariance and cross terms reset); false if the filter refused
  // it. keep_filter_along_weak_directions (searches around the filter):
  // once running, the position moves only across the directions the
  // winning match constrains.
  bool reset_filter_to(ErrorStateUkf& filter, const RelocalizationResult& reloc,
                       bool keep_filter_along_weak_directions);

 private:
  const LocalizerSettings& settings_;
  GnssMultipathGuard* guard_;
  bool initial_search_ = true;  // the first search, around a GNSS fix
};

}  // namespace fleetmap
