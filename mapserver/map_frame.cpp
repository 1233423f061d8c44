#include "mapserver/map_frame.hpp"

#include <cmath>
#include <cstdlib>
#include <sstream>

#include <GeographicLib/LocalCartesian.hpp>
#include <GeographicLib/UTMUPS.hpp>

namespace fleetmap {

struct MapFrame::Impl {
  GeographicLib::LocalCartesian enu;
};

Status validate_wgs84(const Wgs84& p) {
  if (!std::isfinite(p.lat_deg) || !std::isfinite(p.lon_deg) || !std::isfinite(p.alt_m)) {
    return InvalidArgument("WGS84 coordinate is not finite");
  }
  if (std::abs(p.lat_deg) > 90.0) return InvalidArgument("latitude out of range [-90, 90]");
  if (std::abs(p.lon_deg) > 180.0) return InvalidArgument("longitude out of range [-180, 180]");
  if (std::abs(p.alt_m) > 1.0e5) return InvalidArgument("altitude out of range (|alt| > 100 km)");
  return Status::Ok();
}

Result<Wgs84> parse_lat_lon(const std::string& text) {
  std::stringstream ss(text);
  std::string item;
  double values[3] = {0.0, 0.0, 0.0};
  int n = 0;
  while (std::getline(ss, item, ',')) {
    if (n == 3) return InvalidArgument("expected LAT,LON[,ALT], got '" + text + "'");
    char* end = nullptr;
    values[n] = std::strtod(item.c_str(), &end);
    if (item.empty() || end == item.c_str() || *end != '\0') {
      return InvalidArgument("not a number: '" + item + "' in '" + text + "'");
    }
    ++n;
  }
  if (n < 2) return InvalidArgument("expected LAT,LON[,ALT], got '" + text + "'");
  Wgs84 p{values[0], values[1], values[2]};
  FLEETMAP_RETURN_IF_ERROR(validate_wgs84(p));
  return p;
}

Result<std::pair<int, bool>> parse_utm_zone(const std::string& text) {
  if (text.empty()) return InvalidArgument("empty UTM zone");
  std::string digits = text;
  bool northern = true;
  const char last = text.back();
  if (last == 'N' || last == 'n' || last == 'S' || last == 's') {
    northern = (last == 'N' || last == 'n');
    digits.pop_back();
  }
  char* end = nullptr;
  const long zone = std::strtol(digits.c_str(), &end, 10);
  if (digits.empty() || *end != '\0' || zone < 1 || zone > 60) {
    return InvalidArgument("UTM zone must be 1..60 with an optional N/S, got '" + text + "'");
  }
  return std::make_pair(static_cast<int>(zone), northern);
}

MapFrame::MapFrame(const GeoOrigin& origin)
    : origin_(origin), impl_(std::make_unique<Impl>(Impl{GeographicLib::LocalCartesian(
                           origin.lat_deg, origin.lon_deg, origin.alt_m)})) {}

Result<MapFrame> MapFrame::create(const GeoOrigin& origin) {
  FLEETMAP_RETURN_IF_ERROR(validate_wgs84({origin.lat_deg, origin.lon_deg, origin.alt_m}));
  return MapFrame(origin);
}

MapFrame::MapFrame(const MapFrame& other) : origin_(other.origin_), impl_(std::make_unique<Impl>(*other.impl_)) {}
MapFrame& MapFrame::operator=(const MapFrame& other) {
  if (this != &other) {
    origin_ = other.origin_;
    impl_ = std::make_unique<Impl>(*other.impl_);
  }
  return *this;
}
MapFrame::MapFrame(MapFrame&&) noexcept = default;
MapFrame& MapFrame::operator=(MapFrame&&) noexcept = default;
MapFrame::~MapFrame() = default;

Eigen::Vector3d MapFrame::to_map(const Wgs84& p) const {
  Eigen::Vector3d out;
  impl_->enu.Forward(p.lat_deg, p.lon_deg, p.alt_m, out.x(), out.y(), out.z());
  return out;
}

Wgs84 MapFrame::to_wgs84(const Eigen::Vector3d& p_map) const {
  Wgs84 out;
  impl_->enu.Reverse(p_map.x(), p_map.y(), p_map.z(), out.lat_deg, out.lon_deg, out.alt_m);
  return out;
}

Result<UtmCoordinate> MapFrame::to_utm(const Eigen::Vector3d& p_map, std::optional<int> zone) const {
  const Wgs84 geo = to_wgs84(p_map);
  UtmCoordinate utm;
  try {
    int z = zone.value_or(GeographicLib::UTMUPS::STANDARD);
    double gamma = 0.0, k = 0.0;
    GeographicLib::UTMUPS::Forward(geo.lat_deg, geo.lon_deg, utm.zone, utm.northern, utm.easting_m,
                                   utm.northing_m, gamma, k, z);
  } catch (const GeographicLib::GeographicErr& e) {
    return InvalidArgument(std::string("UTM conversion failed: ") + e.what());
  }
  if (utm.zone == 0) return InvalidArgument("point is in a polar (UPS) region, not UTM");
  utm.alt_m = geo.alt_m;
  return utm;
}

Result<Eigen::Vector3d> MapFrame::from_utm(const UtmCoordinate& utm) const {
  if (utm.zone < 1 || utm.zone > 60) return InvalidArgument("UTM zone must be 1..60");
  if (!std::isfinite(utm.easting_m) || !std::isfinite(utm.northing_m) || !std::isfinite(utm.alt_m)) {
    return InvalidArgument("UTM coordinate is not finite");
  }
  Wgs84 geo;
  try {
    GeographicLib::UTMUPS::Reverse(utm.zone, utm.northern, utm.easting_m, utm.northing_m, geo.lat_deg,
                                   geo.lon_deg);
  } catch (const GeographicLib::GeographicErr& e) {
    return InvalidArgument(std::string("UTM conversion failed: ") + e.what());
  }
  geo.alt_m = utm.alt_m;
  return to_map(geo);
}

double MapFrame::utm_convergence_rad(const Eigen::Vector3d& p_map) const {
  const Wgs84 geo = to_wgs84(p_map);
  int zone = 0;
  bool northp = true;
  double x = 0, y = 0, gamma_deg = 0, k = 0;
  GeographicLib::UTMUPS::Forward(geo.lat_deg, geo.lon_deg, zone, northp, x, y, gamma_deg, k);
  return gamma_deg * M_PI / 180.0;
}

}  // namespace fleetmap
