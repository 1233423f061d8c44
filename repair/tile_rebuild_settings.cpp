// The rebuild's settings: the pose sources by name and the limits every
// TileRebuildSettings value must keep (rebuild_tiles is in tile_rebuild.cpp).
#include <cmath>
#include <string>

#include "repair/tile_rebuild.hpp"

namespace fleetmap {

const char* to_string(RepairPoseSource source) {
  switch (source) {
    case RepairPoseSource::kAuto: return "auto";
    case RepairPoseSource::kLoam: return "loam";
    case RepairPoseSource::kLocalizer: return "localizer";
    case RepairPoseSource::kTrajectory: return "trajectory";
  }
  return "?";
}

Result<RepairPoseSource> parse_repair_pose_source(const std::string& text) {
  for (RepairPoseSource s : {RepairPoseSource::kAuto, RepairPoseSource::kLoam, RepairPoseSource::kLocalizer,
                             RepairPoseSource::kTrajectory}) {
    if (text == to_string(s)) return s;
  }
  return InvalidArgument("unknown pose source '" + text + "' (auto, loam, localizer, trajectory)");
}

Status TileRebuildSettings::validate() const {
  // LOAM's settings only bind when LOAM is required; kAuto falls back to
  // the localizer when LOAM cannot be created (see rebuild_tiles).
  if (pose_source == RepairPoseSource::kLoam) FLEETMAP_RETURN_IF_ERROR(loam.validate());
  FLEETMAP_RETURN_IF_ERROR(fusion.validate());
  FLEETMAP_RETURN_IF_ERROR(ndt_voxel.validate());
  FLEETMAP_RETURN_IF_ERROR(ndt.validate());
  FLEETMAP_RETURN_IF_ERROR(graph.validate());
  if (!(loam_max_untrusted_fraction >= 0.0 && loam_max_untrusted_fraction <= 1.0)) {
    return InvalidArgument("rebuild: loam_max_untrusted_fraction must be in [0, 1]");
  }
  if (!(keep_unobserved_cell_m >= 0.0) || !std::isfinite(keep_unobserved_cell_m) ||
      !(keep_unobserved_min_agreement >= 0.0 && keep_unobserved_min_agreement <= 1.0)) {
    return InvalidArgument("rebuild: keep_unobserved_cell_m >= 0, keep_unobserved_min_agreement in [0, 1]");
  }
  if (anchor_every < 1 || fuse_every < 1 || heldout_every < 2) {
    return InvalidArgument("rebuild: anchor_every and fuse_every must be >= 1, heldout_every >= 2");
  }
  if (!(anchor_leaf_m > 0.0) || !(heldout_leaf_m > 0.0) || !(output_leaf_m >= 0.0)) {
    return InvalidArgument("rebuild: leaf sizes must be positive");
  }
  if (!(loam_std_m > 0.0) || !(loam_std_rad > 0.0) || !(localizer_min_std_m > 0.0) || !(localizer_min_std_rad > 0.0) ||
      !(anchor_min_std_m > 0.0) || !(anchor_min_std_rad > 0.0)) {
    return InvalidArgument("rebuild: standard deviations must be positive");
  }
  if (!(default_z_max_m > default_z_min_m)) return InvalidArgument("rebuild: default z range is empty");
  if (!(fill_vertical_gap_m >= 0.0) || !std::isfinite(fill_vertical_gap_m)) {
    return InvalidArgument("rebuild: fill_vertical_gap_m must be finite and >= 0");
  }
  return Status::Ok();
}

}  // namespace fleetmap
