// Rays through the survey's foliage are a vegetation change, not a
// violation (issue 16; docs/results.md, "Session 19: the miss of
// industrial-corrupt-s117 and the false flag of sub-corrupt-s121").
//
// A crown the survey saw in leaf is, in the map, a shell of sparse voxels
// with a few dense (permeable, FreeSpaceSettings::volume_*) ones among
// them. Once the leaves are gone, rays enter the crown and return from its
// branches a metre or three inside, crossing the shell's sparse voxels on
// the way: violations by the free-space test, as a ray through a lost wall
// is, unless the voxel is permeable or in the fringe rule's 3x3x3 block.
// Transmission through a canopy is what foliage does (Beer-Lambert: the
// survey's beams passed or stopped by chance too), so a ray whose every
// violating crossing of a tile lies in a volume the survey saw as foliage
// is counted as a foliage ray. "Foliage" is the violated-places test's
// (TileMismatchSettings::place_foliage_*): of the occupied voxels within
// the radius, at least min_voxels and min_share permeable.
#pragma once

#include <cstdint>
#include <vector>

#include "localizer/free_space_checker.hpp"

namespace fleetmap {

struct SurveyFoliageTest {
  int radius_voxels = 2;  // 0: off
  std::uint32_t min_voxels = 2;
  double min_share = 0.25;
};

// Whether the voxel (ViolatedVoxel::voxel's packing) lies in the survey's foliage.
bool in_survey_foliage(const FreeSpaceChecker& checker, const SurveyFoliageTest& test, std::uint64_t packed_voxel);

// Moves the rays of `rays` (one entry per tile, as check() returns them)
// whose every crossing in `violated` lies in the survey's foliage from
// violating_rays to foliage_rays. Sorts `violated` by tile, ray and voxel;
// returns how many rays it moved. No allocation.
std::uint32_t count_survey_foliage_rays_as_foliage(const FreeSpaceChecker& checker, const SurveyFoliageTest& test,
                                                   std::vector<ViolatedVoxel>& violated,
                                                   std::vector<TileRayCounts>& rays);

}  // namespace fleetmap
