// LevelPlaces: which of a scan's unmapped returns lie on level ground, so
// that a survey viewpoint is credited with them only where one of its beams
// lands there (SurveyReach::face_normal pointing up).
//
// A ray that comes down onto level ground at a grazing angle returns one
// point, and nothing of the scan stands over or under it: the ring above
// flies on, the ring below landed metres nearer. On a face the rings stack
// at the same spot, one ring spacing apart (range-image ground labelling
// by the angle between returns of neighbouring rings: Moosmann et al. 2009,
// Bogoslavskyi & Stachniss 2016; here among the points judged, in columns).
// So a point whose ray descends and whose column (xy within radius_m) holds
// no other judged point between min_rise_m and max_rise_m above or below it
// is a level place. A face one ring tall (a kerb, a low wall far away) is
// taken for its top: what the survey's beams over a top already needed
// (SurveyReach::tops_need_a_descending_beam), now under it too.
//
// Allocation-free after the first scans (scratch reused). Thread safety:
// none.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <utility>
#include <vector>

namespace fleetmap {

struct LevelPlaceSettings {
  double radius_m = 0.5;    // a column: xy within this of the point
  double min_rise_m = 0.3;  // ...points nearer in height are the same surface (a lawn's roughness)
  double max_rise_m = 4.0;  // ...farther, not what stands there (a crown over a lawn)
};

class LevelPlaces {
 public:
  // normals[i] = (0, 0, 1) for every ask[i] point with a zero normal that
  // lies on level ground below sensor_m (as above); others unchanged.
  void compute(const Eigen::Vector3d& sensor_m, const std::vector<Eigen::Vector3d>& points_m,
               const std::vector<std::uint8_t>& ask, const LevelPlaceSettings& settings,
               std::vector<Eigen::Vector3f>& normals);

 private:
  std::vector<std::pair<std::uint64_t, std::uint32_t>> cells_;  // (xy cell key, point), sorted
};

}  // namespace fleetmap
