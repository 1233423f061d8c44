// Rays through the survey's foliage counted as foliage rays
// (survey_foliage_rays.hpp).
#include "localizer/survey_foliage_rays.hpp"

#include <algorithm>
#include <tuple>

namespace fleetmap {

bool in_survey_foliage(const FreeSpaceChecker& checker, const SurveyFoliageTest& test, std::uint64_t packed_voxel) {
  if (test.radius_voxels <= 0) return false;
  const FreeSpaceChecker::VoxelContext c = checker.voxel_context(packed_voxel, test.radius_voxels);
  return c.permeable >= test.min_voxels &&
         static_cast<double>(c.permeable) >= test.min_share * static_cast<double>(c.occupied);
}

std::uint32_t count_survey_foliage_rays_as_foliage(const FreeSpaceChecker& checker, const SurveyFoliageTest& test,
                                                   std::vector<ViolatedVoxel>& violated,
                                                   std::vector<TileRayCounts>& rays) {
  if (test.radius_voxels <= 0 || violated.empty()) return 0;
  std::sort(violated.begin(), violated.end(), [](const ViolatedVoxel& a, const ViolatedVoxel& b) {
    return std::tie(a.tile, a.ray, a.voxel) < std::tie(b.tile, b.ray, b.voxel);
  });
  std::uint32_t moved = 0;
  TileRayCounts* counts = nullptr;
  const bool by_region = checker.settings().region_grid > 1;
  for (std::size_t b = 0; b < violated.size();) {
    std::size_t e = b;
    bool all_foliage = true;
    std::uint32_t regions = 0;  // the regions it violated (TileRayCounts::region_violating_rays)
    for (; e < violated.size() && violated[e].tile == violated[b].tile && violated[e].ray == violated[b].ray; ++e) {
      // One ray's crossings of one tile; a voxel crossed twice is judged once.
      if (all_foliage && (e == b || violated[e].voxel != violated[e - 1].voxel))
        all_foliage = in_survey_foliage(checker, test, violated[e].voxel);
      if (by_region) regions |= std::uint32_t{1} << checker.region_of(violated[e].voxel);
    }
    if (all_foliage) {
      if (!counts || !(counts->key == violated[b].tile)) {
        const auto it =
            std::find_if(rays.begin(), rays.end(), [&](const TileRayCounts& c) { return c.key == violated[b].tile; });
        counts = it == rays.end() ? nullptr : &*it;
      }
      if (counts && counts->violating_rays > 0) {
        --counts->violating_rays;
        ++counts->foliage_rays;
        for (int i = 0; i < kMaxTileRegions; ++i) {
          if ((regions >> i & 1u) && counts->region_violating_rays[i] > 0) --counts->region_violating_rays[i];
        }
        ++moved;
      }
    }
    b = e;
  }
  return moved;
}

}  // namespace fleetmap
