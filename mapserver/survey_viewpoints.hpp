// SurveyViewpoints: where the prior map's survey sensor was, and how far it
// kept returns.
//
// A map says "nothing here" only where its survey could have seen: a place
// hidden from every survey viewpoint (under a hedge, inside a crown, behind
// a parked-over kerb) is unknown to the map, not empty. Change detection
// weighs an absence of map points only along lines of sight from these
// viewpoints: the visibility reasoning of Removert (Kim & Kim, IROS 2020)
// and OctoMap's ray model (Hornung et al., Auton. Robots 2013), run from
// the survey's viewpoints instead of the robot's.
//
// A spinning lidar samples a far place only where one of its beams passes:
// between two rings 1.3 deg apart, 35 m away, lies a band 0.8 m high that
// a level survey vehicle never sampled from there, however clear the line
// of sight (the top of a low wall or lawn seen from across the street).
// When a viewpoint knows its beams, a place counts as seen from it only if
// a beam passed within SurveyReach::sample_reach_m of it, unblocked.
//
// File (CSV, map frame, one line a survey sweep, in path order):
//   x_m,y_m,z_m,max_range_m[,min_elevation_deg,max_elevation_deg[,beams]]
// (without the elevation columns the field of view is unknown: +-90 deg;
// beams, spread evenly over it, 0 or absent when unknown or uneven).
// `fleetmap sim` writes it as prior_map_viewpoints.csv beside the map; a
// mapping run's own trajectory gives the same (docs/dataset-format.md).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "mapserver/tile_grid.hpp"
#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap {

struct SurveyViewpoint {
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  double max_range_m = 0.0;  // returns farther from the sensor were dropped
  // The sensor's vertical field of view (its lowest and highest beam,
  // above the horizontal): a spinning lidar sees nothing steeper, however
  // near (a facade's upper floors from the kerb, a crown overhead).
  double min_elevation_deg = -90.0;
  double max_elevation_deg = 90.0;
  int beams = 0;  // evenly spread from min to max elevation; 0: unknown
};

// How reaching() decides that a viewpoint could have sampled a place.
struct SurveyReach {
  // Viewpoints without beams: the place must lie in the field of view,
  // widened by kSurveyTiltMarginDeg (off: any elevation).
  bool field_of_view = false;
  // Viewpoints with beams: one beam of the (level) sensor must pass within
  // sample_reach_m of the place, vertically at its distance; its return
  // there would have put a map point in the place's support block.
  bool beam_pattern = true;
  double sample_reach_m = 0.2;
  // A beam passing over the place counts only where it comes down onto it:
  // the place may be the top of what stands there (a lawn, a kerb, a car's
  // roof, a fence's rail), and a beam that skims over a top says nothing of
  // it. It must meet the horizontal plane through the place within
  // sample_reach_m of it. A beam passing under the place meets whatever
  // stands there below its top, so it keeps the vertical reach.
  bool tops_need_a_descending_beam = true;
  // The normal of the steep face the place lies on, where the robot's scan
  // traced one (localizer/ring_trace_faces.hpp), else zero: a viewpoint
  // behind the face or in its plane did not sample it, since its beam met
  // what the face bounds (a kerb's sidewalk, grazed without a return) first.
  // Pointing up (z > 0.5): the place lies on level ground
  // (localizer/level_places.hpp), sampled only by a beam that lands on it
  // within sample_reach_m, over or under it, under attitude_deg of tilt
  // (mapserver/survey_level_landing.hpp).
  Eigen::Vector3d face_normal = Eigen::Vector3d::Zero();
  // The survey sensor's unknown tilt (pitch and roll with the road), for
  // landings on level places: +- this, uniform.
  double attitude_deg = 0.0;
};

// A line of sight to test: from a viewpoint to where its beam passed the
// place (the place itself when the beams are unknown).
struct SurveySight {
  Eigen::Vector3d from_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d to_m = Eigen::Vector3d::Zero();
  bool along_beam = false;  // to_m is where a known beam passed
};

// The beam count of a lidar whose elevations (ascending, degrees) are
// evenly spaced within 0.02 deg, else 0: the viewpoints' beam model.
int evenly_spaced_beams(const std::vector<double>& elevations_deg);

inline constexpr std::size_t kMaxSurveyViewpoints = 10'000'000;
inline constexpr double kMaxSurveyRangeM = 1000.0;
// Viewpoints a tile version keeps (TileCloud::viewpoints): spread along the
// path, a few hundred say where it was seen from as well as every sweep.
inline constexpr std::size_t kDefaultTileViewpoints = 256;
// A survey vehicle pitches and rolls with the street (kerbs, ramps, a few
// per cent of grade: 1-3 deg); its field of view tilts with it.
inline constexpr double kSurveyTiltMarginDeg = 3.0;

// Keeps at most max_count of `viewpoints`, evenly spread in their order
// (path order), always the first and the last.
void thin_viewpoints(std::vector<TileViewpoint>& viewpoints, std::size_t max_count);

class SurveyViewpoints {
 public:
  SurveyViewpoints() = default;
  // kInvalidArgument for a non-finite position, a range outside
  // (0, kMaxSurveyRangeM] or more than kMaxSurveyViewpoints viewpoints.
  static Result<SurveyViewpoints> create(std::vector<SurveyViewpoint> viewpoints);
  // kNotFound when the file is missing, kInvalidArgument (naming the line)
  // for a malformed one.
  static Result<SurveyViewpoints> load_csv(const std::string& path);
  static Status write_csv(const std::string& path, const std::vector<SurveyViewpoint>& viewpoints);

  std::size_t size() const { return viewpoints_.size(); }
  bool empty() const { return viewpoints_.empty(); }

  // Up to max_count sights from the viewpoints whose range reaches p and
  // that could have sampled it (SurveyReach), spread evenly over all that
  // do (in path order: a survey sees a place from along the street, before
  // and after passing it), into out (cleared first).
  void reaching(const Eigen::Vector3d& p_m, std::size_t max_count, std::vector<SurveySight>& out,
                const SurveyReach& reach = {}) const;

  // The viewpoints whose range reaches some part of the tile's footprint
  // (horizontally): every place the survey could have seen in the tile was
  // seen from among them. In path order, relative to the tile origin,
  // thinned to max_count (thin_viewpoints).
  std::vector<TileViewpoint> seeing_tile(const TileGrid& grid, TileKey key, std::size_t max_count) const;

 private:
  std::int64_t cell_of(double x_m, double y_m) const;

  std::vector<SurveyViewpoint> viewpoints_;
  double cell_m_ = 1.0;
  double max_range_m_ = 0.0;
  // xy grid of cell_m_ squares -> the viewpoints in it (sorted, path order).
  std::unordered_map<std::int64_t, std::vector<std::uint32_t>> cells_;
};

}  // namespace fleetmap
