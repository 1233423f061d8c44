// SeenSurfaces: the surfaces a run has seen standing where the map has
// none, kept as fine voxels, to stop the survey's lines of sight.
//
// Whether the survey could have seen a place is judged by drawing its lines
// of sight through the map (FreeSpaceChecker::hidden_from_survey). Where the
// map lost points (a corrupted or removed stretch) those lines look clear
// through what really stood there: a hedge removed from the map in front of
// a kerb makes the kerb look surveyed, and the kerb, which the survey never
// sampled, looks like new structure. The run's own scans see what stands
// there now; a static surface the map lacks stood there at survey time
// unless it is new, and a line through it says nothing of what lies behind
// (Removert's visibility argument, Kim & Kim 2020, with the run's scans as
// the occluders). A new object (a hoarding) blocks only lines into other
// tiles than its own, where it can hide places that were seen.
//
// A sorted set of VoxelKey::packed keys at the checker's resolution, at most
// kMaxVoxels; when full, the voxels farthest from the sensor go first.
// Thread safety: none (the localizer's thread).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace fleetmap {

class SeenSurfaces {
 public:
  // Enough for the surfaces of a few hundred metres of street around the
  // robot (a facade 40 m long and 10 m high is ~2,500 voxels of 0.4 m).
  static constexpr std::size_t kMaxVoxels = 1 << 17;

  explicit SeenSurfaces(double resolution_m) : resolution_m_(resolution_m) {}

  // Adds the keys in pending (any order, duplicates allowed; cleared). When
  // the set would exceed kMaxVoxels, voxels farther than keep_radius_m from
  // sensor_m are dropped first, then the newest keys are not added.
  void add(std::vector<std::uint64_t>& pending, const Eigen::Vector3d& sensor_m, double keep_radius_m);
  bool contains(std::uint64_t key) const;
  const std::vector<std::uint64_t>& keys() const { return keys_; }
  void clear() { keys_.clear(); }

 private:
  double resolution_m_;
  std::vector<std::uint64_t> keys_;    // sorted, unique
  std::vector<std::uint64_t> merged_;  // scratch
};

}  // namespace fleetmap
