// MapFrame: conversions between WGS84, a map's metric frame and UTM.
//
// The map frame is a local east-north-up tangent plane at the map's fixed
// origin (GeographicLib::LocalCartesian). A UTM plane's scale error (up to
// 400 ppm) is too large for centimetre scan matching, so UTM is only used for
// import and export. All coordinates here are double; nothing passes through
// float.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

struct Wgs84 {
  double lat_deg = 0.0;
  double lon_deg = 0.0;
  double alt_m = 0.0;  // ellipsoidal height
};

struct UtmCoordinate {
  int zone = 0;        // 1..60
  bool northern = true;
  double easting_m = 0.0;
  double northing_m = 0.0;
  double alt_m = 0.0;
};

// Checks a WGS84 origin or position: finite, |lat| <= 90, |lon| <= 180.
Status validate_wgs84(const Wgs84& p);
// Parses "LAT,LON[,ALT]".
Result<Wgs84> parse_lat_lon(const std::string& text);
// Parses "33N", "33s", "33" (north by default).
Result<std::pair<int, bool>> parse_utm_zone(const std::string& text);

class MapFrame {
 public:
  // kInvalidArgument for a non-finite or out-of-range origin.
  static Result<MapFrame> create(const GeoOrigin& origin);

  MapFrame(const MapFrame&);
  MapFrame& operator=(const MapFrame&);
  MapFrame(MapFrame&&) noexcept;
  MapFrame& operator=(MapFrame&&) noexcept;
  ~MapFrame();

  const GeoOrigin& origin() const { return origin_; }

  Eigen::Vector3d to_map(const Wgs84& p) const;
  Wgs84 to_wgs84(const Eigen::Vector3d& p_map) const;

  // UTM in the zone given (or the standard zone of the point when nullopt).
  Result<UtmCoordinate> to_utm(const Eigen::Vector3d& p_map, std::optional<int> zone = std::nullopt) const;
  Result<Eigen::Vector3d> from_utm(const UtmCoordinate& utm) const;

  // Angle (rad) from grid north (UTM) to true north at a map-frame point: the
  // rotation to apply to a heading when crossing between the two frames.
  double utm_convergence_rad(const Eigen::Vector3d& p_map) const;

 private:
  struct Impl;
  explicit MapFrame(const GeoOrigin& origin);
  GeoOrigin origin_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fleetmap
