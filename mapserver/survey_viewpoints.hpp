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
// File (CSV, map frame, one line a survey sweep, in path order):
//   x_m,y_m,z_m,max_range_m[,min_elevation_deg,max_elevation_deg]
// (without the elevation columns the field of view is unknown: +-90 deg).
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
};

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

  // Up to max_count of the viewpoints whose range reaches p and whose
  // field of view (widened by kSurveyTiltMarginDeg) holds it, spread evenly
  // over all that do (in path order: a survey sees a place from along the
  // street, before and after passing it), into out (cleared first).
  // The field of view is only applied when use_field_of_view is set.
  void reaching(const Eigen::Vector3d& p_m, std::size_t max_count, std::vector<Eigen::Vector3d>& out,
                bool use_field_of_view = true) const;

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
