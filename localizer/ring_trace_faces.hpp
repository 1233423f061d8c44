// RingTraceFaces: which way the steep face a lidar ring traced looks, from
// the scan's own points, so that a survey viewpoint behind it is not taken
// for one that sampled it.
//
// A spinning lidar's ring is a cone of fixed elevation. On level ground it
// traces an arc around the sensor, square to the rays; on a steep face (a
// kerb, a wall) it traces a line that runs along the rays, the range growing
// along the face (tan of the trace's angle from square to the ray is the
// surface's slope along the trace over the ring's own tan(elevation): a
// -1 degree ring needs a slope of more than 1 degree to turn its trace 45
// degrees, and a face's is 90). So where the points around a place lie on
// one line within max_ray_angle_deg of the ray's horizontal direction, the
// place lies on a steep face containing that line, and its normal is
// horizontal, square to the line, on the sensor's side. One ring gives a
// line, never a plane, so the line's own thinnest axis says nothing of the
// face (session 17's s17-patch took it, and its normal pointed anywhere);
// the ray does.
//
// Why it matters: the survey vehicle drives the same streets at a level
// 1.9 m, and the detector credits it with a place where one of its beams
// passed within reach. A beam that reaches a kerb face from the sidewalk
// side (behind the face) has met the sidewalk's top at a grazing angle in
// its last metre or two and returned nothing there (below the lidar's
// detection threshold at 88 degrees of incidence), so the map's line looks
// clear though the beam never arrived (docs/results.md, session 18).
//
// Allocation-free after the first scans (scratch reused). Thread safety:
// none.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace fleetmap {

struct RingTraceFaceSettings {
  double radius_m = 1.5;            // neighbours of a point: the scan's asked points within this
  std::size_t min_points = 3;       // ...at least this many, the point included
  double max_line_spread = 0.1;     // a line: second spread (std) at most this share of the first
  double max_ray_angle_deg = 45.0;  // a steep face: the line within this of the ray, horizontally
};

class RingTraceFaces {
 public:
  // normals[i] for every ask[i] point on a steep face traced by the scan
  // (the horizontal unit normal toward sensor_m), zero elsewhere.
  void compute(const Eigen::Vector3d& sensor_m, const std::vector<Eigen::Vector3d>& points_m,
               const std::vector<std::uint8_t>& ask, const RingTraceFaceSettings& settings,
               std::vector<Eigen::Vector3f>& normals);

 private:
  std::vector<std::pair<std::uint64_t, std::uint32_t>> cells_;  // (cell key, point), sorted
};

}  // namespace fleetmap
