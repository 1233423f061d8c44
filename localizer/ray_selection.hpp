// Which of a scan's hits the free-space test casts its rays to.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace fleetmap {

// How the free-space test spends its budget of rays a scan (FreeSpaceChecker::check).
struct RaySelectionSettings {
  std::size_t max_rays = 600;  // rays a scan at most
  // 0: every stride-th hit (hits 0, s, 2s, ...), the rays spent where the
  // hits are, next to the robot. > 0: hit i is chosen with probability
  // proportional to r_i^exponent (r: its range), exactly max_rays of them.
  // At 2 each ray stands for the same area of surface, since a lidar's
  // returns on a surface thin out as 1/r^2 (equal-area sampling).
  double range_exponent = 0.0;
  // Hits farther than this are never chosen (the test skips their rays).
  double max_ray_length_m = 50.0;
};

// The chosen hits: indices into hits_m, ascending, at most max_rays; all
// hits when there are no more than max_rays. With range_exponent > 0 the
// inclusion probabilities are p_i = min(1, c r_i^e) summing to max_rays
// (water-filling: the farthest hits may be certain), and the choice is a
// systematic sample along the scan order (error diffusion, as in Madow's
// systematic pps sampling): deterministic, spread over the whole scan.
// `weights` is scratch; no allocation once both vectors have the capacity.
void select_ray_hits(const RaySelectionSettings& settings, const Eigen::Vector3d& origin_m,
                     const std::vector<Eigen::Vector3d>& hits_m, std::vector<std::uint32_t>& chosen,
                     std::vector<float>& weights);

}  // namespace fleetmap
