#include "tools/sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "tools/sim/random.hpp"

namespace fleetmap::sim {
const char* surface_class_name(SurfaceClass c) {
  switch (c) {
    case SurfaceClass::kRoad: return "road";
    case SurfaceClass::kSidewalk: return "sidewalk";
    case SurfaceClass::kBuilding: return "building";
    case SurfaceClass::kFacadeDetail: return "facade_detail";
    case SurfaceClass::kWindow: return "window";
    case SurfaceClass::kPole: return "pole";
    case SurfaceClass::kTreeTrunk: return "tree_trunk";
    case SurfaceClass::kTreeCrown: return "tree_crown";
    case SurfaceClass::kParkedCar: return "parked_car";
    case SurfaceClass::kWall: return "wall";
    case SurfaceClass::kStreetFurniture: return "street_furniture";
    case SurfaceClass::kMovingCar: return "moving_car";
    case SurfaceClass::kPedestrian: return "pedestrian";
    case SurfaceClass::kNoise: return "noise";
    case SurfaceClass::kHedge: return "hedge";
    case SurfaceClass::kShrub: return "shrub";
    case SurfaceClass::kGrass: return "grass";
    case SurfaceClass::kContainer: return "container";
  }
  return "unknown";
}

const char* world_style_name(WorldStyle style) {
  switch (style) {
    case WorldStyle::kUrban: return "urban";
    case WorldStyle::kSuburban: return "suburban";
    case WorldStyle::kCampus: return "campus";
    case WorldStyle::kIndustrial: return "industrial";
  }
  return "unknown";
}

Result<WorldStyle> parse_world_style(const std::string& name) {
  for (WorldStyle s : {WorldStyle::kUrban, WorldStyle::kSuburban, WorldStyle::kCampus, WorldStyle::kIndustrial})
    if (name == world_style_name(s)) return s;
  return InvalidArgument("unknown world style '" + name + "' (urban, suburban, campus, industrial)");
}

WorldConfig world_config_for_style(WorldStyle style) {
  WorldConfig c;
  c.style = style;
  switch (style) {
    case WorldStyle::kUrban: break;
    case WorldStyle::kSuburban:
      c.with_uniform_street = false;
      c.floor_height_m = 2.8;
      c.building_height_min_m = 3.0;
      c.building_height_max_m = 7.5;
      c.building_depth_min_m = 8.0;
      c.building_depth_max_m = 12.0;
      c.lot_width_min_m = 15.0;
      c.lot_width_max_m = 24.0;
      c.tree_spacing_m = 12.0;
      c.tree_probability = 0.75;
      c.parked_car_probability = 0.25;
      c.front_hedge_probability = 0.7;
      c.grass_verge_probability = 0.8;
      break;
    case WorldStyle::kCampus:
      c.with_uniform_street = false;
      c.building_height_min_m = 9.0;
      c.building_height_max_m = 20.0;
      c.tree_spacing_m = 10.0;
      c.tree_probability = 0.9;
      c.parked_car_probability = 0.2;
      c.grass_verge_probability = 0.9;
      break;
    case WorldStyle::kIndustrial:
      c.with_uniform_street = false;
      c.floor_height_m = 3.5;
      c.building_height_min_m = 7.0;
      c.building_height_max_m = 12.0;
      c.building_depth_min_m = 18.0;
      c.building_depth_max_m = 30.0;
      c.lot_width_min_m = 30.0;
      c.lot_width_max_m = 55.0;
      c.tree_probability = 0.12;
      c.parked_car_probability = 0.35;
      c.grass_verge_probability = 0.05;
      c.hedge_probability = 0.05;
      break;
  }
  return c;
}

bool is_vegetation(SurfaceClass c) {
  return c == SurfaceClass::kTreeCrown || c == SurfaceClass::kHedge || c == SurfaceClass::kShrub ||
         c == SurfaceClass::kGrass;
}

Aabb primitive_bounds(const Primitive& p) {
  Aabb b;
  const Eigen::Vector3d& h = p.half_extent_m;
  double ex = h.x(), ey = h.y();
  if (p.shape == PrimitiveShape::kCylinder) {
    ex = ey = h.x();
  } else if (p.shape == PrimitiveShape::kBox) {
    const double c = std::abs(std::cos(p.yaw_rad)), s = std::abs(std::sin(p.yaw_rad));
    ex = c * h.x() + s * h.y();
    ey = s * h.x() + c * h.y();
  } else {
    // Ellipse rotated by yaw: exact extents of the rotated ellipse.
    const double c = std::cos(p.yaw_rad), s = std::sin(p.yaw_rad);
    ex = std::sqrt(c * c * h.x() * h.x() + s * s * h.y() * h.y());
    ey = std::sqrt(s * s * h.x() * h.x() + c * c * h.y() * h.y());
  }
  b.min_m = p.center_m - Eigen::Vector3d(ex, ey, h.z());
  b.max_m = p.center_m + Eigen::Vector3d(ex, ey, h.z());
  return b;
}

bool OrientedBox2d::contains_xy(const Eigen::Vector2d& p) const {
  const Eigen::Vector2d d = p - center_m;
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  const double u = c * d.x() + s * d.y();
  const double v = -s * d.x() + c * d.y();
  return std::abs(u) <= half_extent_m.x() && std::abs(v) <= half_extent_m.y();
}

bool OrientedBox2d::contains(const Eigen::Vector3d& p) const {
  return p.z() >= z_min_m && p.z() <= z_max_m && contains_xy(p.head<2>());
}

std::vector<Eigen::Vector2d> OrientedBox2d::corners() const {
  const Eigen::Vector2d u(std::cos(yaw_rad), std::sin(yaw_rad));
  const Eigen::Vector2d v(-u.y(), u.x());
  const double a = half_extent_m.x(), b = half_extent_m.y();
  return {center_m - a * u - b * v, center_m + a * u - b * v, center_m + a * u + b * v, center_m - a * u + b * v};
}

double TerrainModel::height(double x, double y) const {
  double h = 0.0;
  for (const Wave& w : waves) h += w.amplitude_m * std::sin(w.kx * x + w.ky * y + w.phase_rad);
  return h;
}

Eigen::Vector2d TerrainModel::gradient(double x, double y) const {
  Eigen::Vector2d g = Eigen::Vector2d::Zero();
  for (const Wave& w : waves) {
    const double c = w.amplitude_m * std::cos(w.kx * x + w.ky * y + w.phase_rad);
    g += Eigen::Vector2d(w.kx * c, w.ky * c);
  }
  return g;
}

Eigen::Vector3d World::terrain_normal(double x, double y) const {
  const Eigen::Vector2d g = terrain.gradient(x, y);
  return Eigen::Vector3d(-g.x(), -g.y(), 1.0).normalized();
}

double World::ground_height(double x, double y) const {
  for (std::size_t k = 0; k < blocks.size(); ++k) {
    const OrientedBox2d& b = blocks[k];
    if (b.contains_xy({x, y})) return b.z_max_m;
  }
  return terrain.height(x, y);
}

bool World::is_free_road(double x, double y, double clearance, double headroom) const {
  for (const OrientedBox2d& b : blocks) {
    OrientedBox2d grown = b;
    grown.half_extent_m += Eigen::Vector2d::Constant(clearance);
    if (grown.contains_xy({x, y})) return false;
  }
  const double ground = terrain.height(x, y);
  for (const Primitive& p : primitives) {
    const Aabb a = primitive_bounds(p);
    if (a.min_m.z() > ground + headroom) continue;  // overhead (tree crowns, balconies)
    if (x >= a.min_m.x() - clearance && x <= a.max_m.x() + clearance && y >= a.min_m.y() - clearance &&
        y <= a.max_m.y() + clearance)
      return false;
  }
  return true;
}

const Primitive* World::find_primitive(std::uint32_t id) const {
  // Ids are assigned in increasing order and edits keep the vector sorted.
  const auto it = std::lower_bound(primitives.begin(), primitives.end(), id,
                                   [](const Primitive& p, std::uint32_t v) { return p.id < v; });
  return it != primitives.end() && it->id == id ? &*it : nullptr;
}

std::uint32_t World::add_primitive(Primitive p) {
  p.id = next_primitive_id++;
  primitives.push_back(p);
  return p.id;
}

namespace {
// Index of the segment containing arc length s and the fraction along it.
void locate_on_route(const World& world, double s, std::size_t& index, double& fraction) {
  const std::size_t n = world.route.size();
  index = 0;
  fraction = 0.0;
  if (n < 2 || world.route_length_m <= 0.0) return;
  s = std::fmod(s, world.route_length_m);
  if (s < 0.0) s += world.route_length_m;
  for (std::size_t k = 0; k < n; ++k) {
    const double seg = (world.route[(k + 1) % n].position_m - world.route[k].position_m).norm();
    if (s <= seg || k + 1 == n) {
      index = k;
      fraction = seg > 0.0 ? std::min(1.0, s / seg) : 0.0;
      return;
    }
    s -= seg;
  }
}
}  // namespace

Eigen::Vector2d route_position_at(const World& world, double s_m) {
  if (world.route.empty()) return Eigen::Vector2d::Zero();
  std::size_t k;
  double f;
  locate_on_route(world, s_m, k, f);
  const std::size_t n = world.route.size();
  return world.route[k].position_m + (world.route[(k + 1) % n].position_m - world.route[k].position_m) * f;
}

double route_heading_at(const World& world, double s_m) {
  if (world.route.size() < 2) return 0.0;
  std::size_t k;
  double f;
  locate_on_route(world, s_m, k, f);
  const std::size_t n = world.route.size();
  const Eigen::Vector2d d = world.route[(k + 1) % n].position_m - world.route[k].position_m;
  return std::atan2(d.y(), d.x());
}

}  // namespace fleetmap::sim
