#include "tools/sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "tools/sim/random.hpp"

namespace fleetmap::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

// How a block is used; decides what is built on it.
enum class BlockUse { kBuildings, kPlaza, kParkingLot };

// A block rectangle with the edges that face the uniform street marked.
struct BlockPlan {
  double x0, y0, x1, y1;  // slab footprint (curb to curb)
  BlockUse use = BlockUse::kBuildings;
  bool uniform_edge[4] = {false, false, false, false};  // south, east, north, west
};

// An edge of a block, walked with the block on the left: origin at the start
// corner, `along` the unit edge direction, `inward` into the block.
struct Edge {
  Eigen::Vector2d start;
  Eigen::Vector2d along;
  Eigen::Vector2d inward;
  double length = 0.0;
};

Edge block_edge(const BlockPlan& b, int side) {
  Edge e;
  switch (side) {
    case 0:
      e.start = {b.x0, b.y0};
      e.along = {1, 0};
      e.inward = {0, 1};
      e.length = b.x1 - b.x0;
      break;
    case 1:
      e.start = {b.x1, b.y0};
      e.along = {0, 1};
      e.inward = {-1, 0};
      e.length = b.y1 - b.y0;
      break;
    case 2:
      e.start = {b.x1, b.y1};
      e.along = {-1, 0};
      e.inward = {0, -1};
      e.length = b.x1 - b.x0;
      break;
    default:
      e.start = {b.x0, b.y1};
      e.along = {0, -1};
      e.inward = {1, 0};
      e.length = b.y1 - b.y0;
      break;
  }
  return e;
}

double yaw_of(const Eigen::Vector2d& dir) { return std::atan2(dir.y(), dir.x()); }

// Optical material of a primitive (see Primitive).
struct Material {
  double extinction_per_m = 0.0;
  double transmittance = 0.0;
};

// Collects primitives with consecutive ids. `rng` draws the layout,
// `vegetation_rng` the vegetation and glass (so adding those kept the layout).
class SceneBuilder {
 public:
  SceneBuilder(World& world, Rng& rng, Rng& vegetation_rng) : world_(world), rng_(rng), veg_(vegetation_rng) {}

  void box(SurfaceClass s, const Eigen::Vector2d& center_xy, double z0, double z1, double half_along,
           double half_across, double yaw, float reflectivity, const Material& material = {}) {
    Primitive p;
    set_material(p, material);
    p.shape = PrimitiveShape::kBox;
    p.surface = s;
    p.center_m = {center_xy.x(), center_xy.y(), 0.5 * (z0 + z1)};
    p.half_extent_m = {half_along, half_across, 0.5 * (z1 - z0)};
    p.yaw_rad = yaw;
    p.reflectivity = reflectivity;
    world_.add_primitive(p);
  }
  void cylinder(SurfaceClass s, const Eigen::Vector2d& xy, double z0, double z1, double radius, float refl) {
    Primitive p;
    p.shape = PrimitiveShape::kCylinder;
    p.surface = s;
    p.center_m = {xy.x(), xy.y(), 0.5 * (z0 + z1)};
    p.half_extent_m = {radius, radius, 0.5 * (z1 - z0)};
    p.reflectivity = refl;
    world_.add_primitive(p);
  }
  void ellipsoid(SurfaceClass s, const Eigen::Vector3d& c, const Eigen::Vector3d& semi, double yaw, float refl,
                 const Material& material = {}) {
    Primitive p;
    set_material(p, material);
    p.shape = PrimitiveShape::kEllipsoid;
    p.surface = s;
    p.center_m = c;
    p.half_extent_m = semi;
    p.yaw_rad = yaw;
    p.reflectivity = refl;
    world_.add_primitive(p);
  }

  // A parked car with seeded size and paint.
  void parked_car(const Eigen::Vector2d& xy, double yaw) {
    const double length = rng_.uniform(4.0, 4.9);
    const double width = rng_.uniform(1.7, 1.9);
    const auto paint = static_cast<float>(rng_.uniform(0.15, 0.7));
    add_parked_car(world_, xy, yaw, length, width, paint);
  }

  // A hedge along `along` (unit) centred at xy, standing on z0.
  void hedge(const Eigen::Vector2d& xy, const Eigen::Vector2d& along, double z0, double length, double thickness) {
    const WorldConfig& cfg = world_.config;
    const double height = veg_.uniform(1.0, 2.0);
    box(SurfaceClass::kHedge, xy, z0 - 0.05, z0 + height, 0.5 * length, 0.5 * thickness, yaw_of(along),
        static_cast<float>(veg_.uniform(0.25, 0.35)),
        {veg_.uniform(cfg.hedge_extinction_min_per_m, cfg.hedge_extinction_max_per_m), 0.0});
  }
  // A bush of radius about `radius` standing on z0.
  void shrub(const Eigen::Vector2d& xy, double z0, double radius) {
    const double rz = radius * veg_.uniform(0.6, 1.0);
    ellipsoid(SurfaceClass::kShrub, {xy.x(), xy.y(), z0 + 0.8 * rz}, {radius, radius * veg_.uniform(0.7, 1.0), rz},
              veg_.uniform(0.0, kPi), static_cast<float>(veg_.uniform(0.25, 0.35)), {veg_.uniform(2.0, 5.0), 0.0});
  }
  // A grass layer over a ground rectangle (on z0).
  void grass(const Eigen::Vector2d& xy, double yaw, double half_along, double half_across, double z0) {
    const WorldConfig& cfg = world_.config;
    box(SurfaceClass::kGrass, xy, z0, z0 + veg_.uniform(0.1, 0.2), half_along, half_across, yaw,
        static_cast<float>(veg_.uniform(0.25, 0.35)),
        {veg_.uniform(cfg.grass_extinction_min_per_m, cfg.grass_extinction_max_per_m), 0.0});
  }

  // A tree standing on z0 with a crown of horizontal radius `radius`: trunk
  // up to under the crown, crown permeable.
  void tree(const Eigen::Vector2d& xy, double z0, double radius) {
    const WorldConfig& cfg = world_.config;
    const double rz = radius * veg_.uniform(0.8, 1.3);
    const double trunk_h = veg_.uniform(2.0, 3.0) + 0.3 * rz;  // crown underside 2-3 m up
    const double trunk_r = veg_.uniform(0.1, 0.25);
    cylinder(SurfaceClass::kTreeTrunk, xy, z0 - 0.1, z0 + trunk_h, trunk_r, 0.3f);
    const double aspect = veg_.uniform(0.85, 1.0);
    const double yaw = veg_.uniform(0.0, kPi);
    ellipsoid(SurfaceClass::kTreeCrown, {xy.x(), xy.y(), z0 + trunk_h + 0.7 * rz}, {radius, radius * aspect, rz}, yaw,
              0.3f, {veg_.uniform(cfg.crown_extinction_min_per_m, cfg.crown_extinction_max_per_m), 0.0});
  }
  // A car standing on a slab at height z0 (driveways, car parks).
  void slab_car(const Eigen::Vector2d& xy, double yaw, double z0, double length, float paint) {
    box(SurfaceClass::kParkedCar, xy, z0 + 0.25, z0 + 1.0, 0.5 * length, 0.9, yaw, paint);
    box(SurfaceClass::kParkedCar, xy, z0 + 1.0, z0 + 1.5, 0.27 * length, 0.8, yaw, 0.1f);
  }

  World& world() { return world_; }
  Rng& rng() { return rng_; }
  Rng& veg() { return veg_; }

 private:
  static void set_material(Primitive& p, const Material& m) {
    p.extinction_per_m = static_cast<float>(m.extinction_per_m);
    p.transmittance = static_cast<float>(m.transmittance);
  }
  World& world_;
  Rng& rng_;
  Rng& veg_;
};

// Mean terrain height along a block's boundary: its slab top is this plus the
// curb height, so the curb stays about curb_height_m everywhere around it.
double slab_top(const World& w, const BlockPlan& b) {
  double sum = 0.0;
  int n = 0;
  for (int side = 0; side < 4; ++side) {
    const Edge e = block_edge(b, side);
    for (double s = 0.0; s < e.length; s += 4.0) {
      const Eigen::Vector2d p = e.start + e.along * s;
      sum += w.terrain.height(p.x(), p.y());
      ++n;
    }
  }
  return sum / std::max(n, 1) + w.config.curb_height_m;
}

// Street-facing facade of one building: wall piers and floor bands in front of
// a glass body, so windows read as insets; optional balconies; a roof parapet.
void build_facade(SceneBuilder& sb, const Edge& e, double s0, double s1, double setback, double depth, double base_z,
                  double height, bool balconies) {
  Rng& rng = sb.rng();
  const WorldConfig& cfg = sb.world().config;
  const double yaw = yaw_of(e.along);
  const double width = s1 - s0;
  const double mid = 0.5 * (s0 + s1);
  const double inset = rng.uniform(0.15, 0.35);  // window reveal depth
  const auto wall_refl = static_cast<float>(rng.uniform(0.25, 0.6));
  const auto glass_refl = static_cast<float>(rng.uniform(0.04, 0.1));
  const bool curtain_wall = rng.bernoulli(0.25);

  // A thin glass pane `inset` behind the building line: the windows are what
  // shows of it between piers and floor bands. Behind it are open-plan rooms
  // (`room` deep, closed at the lot's ends by side walls): the rays the glass
  // lets through meet the masonry core of the building a few metres in.
  const int floors = std::max(1, static_cast<int>(height / cfg.floor_height_m));
  const double room = std::min(sb.veg().uniform(cfg.room_depth_min_m, cfg.room_depth_max_m), 0.5 * depth);
  const Eigen::Vector2d body_center =
      e.start + e.along * mid + e.inward * (setback + inset + room + 0.5 * (depth - room));
  sb.box(SurfaceClass::kBuilding, body_center, base_z - 0.2, base_z + height, 0.5 * width, 0.5 * (depth - room), yaw,
         wall_refl);
  const Eigen::Vector2d room_mid = e.start + e.along * mid + e.inward * (setback + inset + 0.5 * room);
  for (int side = -1; side <= 1; side += 2)
    sb.box(SurfaceClass::kBuilding, room_mid + e.along * (side * (0.5 * width - 0.1)), base_z - 0.2, base_z + height,
           0.1, 0.5 * room, yaw, wall_refl);
  const double pane = 0.02;
  sb.box(SurfaceClass::kWindow, e.start + e.along * mid + e.inward * (setback + inset - 0.5 * pane), base_z,
         base_z + height, 0.5 * width - 0.01, 0.5 * pane, yaw, glass_refl, {0.0, cfg.glass_transmittance});

  const double bay = curtain_wall ? rng.uniform(1.2, 1.8) : rng.uniform(2.6, 3.8);
  const int bays = std::max(1, static_cast<int>(std::round(width / bay)));
  const double bay_w = width / bays;
  const double pier_half = curtain_wall ? 0.08 : rng.uniform(0.3, 0.6) * 0.5 * bay_w * 0.6;
  const Eigen::Vector2d front = e.start + e.inward * (setback + 0.5 * inset);
  // Vertical piers at every bay boundary.
  for (int k = 0; k <= bays; ++k) {
    const double s = std::clamp(s0 + k * bay_w, s0 + pier_half, s1 - pier_half);
    sb.box(SurfaceClass::kFacadeDetail, front + e.along * s, base_z, base_z + height, pier_half, 0.5 * inset, yaw,
           curtain_wall ? 0.35f : wall_refl);
  }
  // Horizontal bands (spandrels) at every floor, the top one a parapet.
  const double band = curtain_wall ? 0.3 : rng.uniform(0.8, 1.2);
  for (int f = 1; f <= floors; ++f) {
    const double z_top = base_z + std::min(height, f * cfg.floor_height_m + (f == floors ? 0.0 : 0.0));
    const double z_bottom = z_top - band;
    sb.box(SurfaceClass::kFacadeDetail, front + e.along * mid, z_bottom, z_top, 0.5 * width, 0.5 * inset, yaw,
           curtain_wall ? 0.35f : wall_refl);
  }
  // A ledge/cornice protruding at the roof line.
  const Eigen::Vector2d cornice = e.start + e.inward * (setback - 0.2);
  sb.box(SurfaceClass::kFacadeDetail, cornice + e.along * mid, base_z + height - 0.4, base_z + height + 0.6,
         0.5 * width + 0.2, 0.25, yaw, wall_refl);
  // Balconies on upper floors: a parapet slab protruding from the facade.
  if (balconies && !curtain_wall) {
    const double p_bay = cfg.balcony_probability;
    for (int f = 1; f < floors; ++f) {
      for (int k = 0; k < bays; ++k) {
        if (!rng.bernoulli(p_bay)) continue;
        const double s = s0 + (k + 0.5) * bay_w;
        const double z0 = base_z + f * cfg.floor_height_m;
        const double out = rng.uniform(0.9, 1.4);
        const Eigen::Vector2d c = e.start + e.along * s + e.inward * (setback - 0.5 * out);
        sb.box(SurfaceClass::kFacadeDetail, c, z0, z0 + 1.05, 0.4 * bay_w, 0.5 * out, yaw, wall_refl);
      }
    }
  }
}

// Buildings along one block edge, with gaps bridged by walls or fences.
void build_edge(SceneBuilder& sb, const BlockPlan& b, int side, double slab_z, double s_begin, double s_end) {
  Rng& rng = sb.rng();
  const WorldConfig& cfg = sb.world().config;
  const Edge e = block_edge(b, side);
  const double yaw = yaw_of(e.along);
  const double line = cfg.sidewalk_width_m;  // building line from the curb

  if (b.uniform_edge[side]) {
    // The long uniform street: one plain facade at one height with a
    // continuous ledge; nothing along it changes, so scan matching along the
    // street is ill-conditioned (only the ends constrain it).
    const double depth = 16.0;
    const double height = 18.0;
    const double mid = 0.5 * (s_begin + s_end);
    sb.box(SurfaceClass::kBuilding, e.start + e.along * mid + e.inward * (line + 0.5 * depth), slab_z - 0.2,
           slab_z + height, 0.5 * (s_end - s_begin), 0.5 * depth, yaw, 0.4f);
    sb.box(SurfaceClass::kFacadeDetail, e.start + e.along * mid + e.inward * (line - 0.2), slab_z + 4.0, slab_z + 4.5,
           0.5 * (s_end - s_begin), 0.2, yaw, 0.45f);
    return;
  }

  double s = s_begin;
  while (s < s_end - cfg.lot_width_min_m) {
    double w = rng.uniform(cfg.lot_width_min_m, cfg.lot_width_max_m);
    if (s_end - (s + w) < cfg.lot_width_min_m) w = s_end - s;  // last lot takes the rest
    const bool gap = rng.bernoulli(cfg.gap_probability) && w > 10.0;
    if (gap) {
      // An open lot: a wall (or fence) on the building line.
      const bool fence = rng.bernoulli(0.4);
      const double h = fence ? rng.uniform(1.1, 1.6) : rng.uniform(1.8, 2.6);
      const double t = fence ? 0.05 : 0.25;
      Rng& veg = sb.veg();
      if (veg.bernoulli(cfg.hedge_probability)) {
        // A hedged garden: the hedge on the building line, bushes behind it.
        const double thick = veg.uniform(0.6, 1.2);
        sb.hedge(e.start + e.along * (s + 0.5 * w) + e.inward * (line + 0.1 + 0.5 * thick), e.along, slab_z, w - 0.4,
                 thick);
        const int bushes = static_cast<int>(veg.uniform_int(4));
        for (int k = 0; k < bushes; ++k)
          sb.shrub(
              e.start + e.along * (s + veg.uniform(1.5, w - 1.5)) + e.inward * (line + thick + veg.uniform(1.5, 6.0)),
              slab_z, veg.uniform(0.4, 0.9));
      } else {
        sb.box(SurfaceClass::kWall, e.start + e.along * (s + 0.5 * w) + e.inward * (line + 0.5 * t), slab_z - 0.1,
               slab_z + h, 0.5 * w, 0.5 * t, yaw, fence ? 0.3f : 0.45f);
      }
    } else {
      const double depth = rng.uniform(cfg.building_depth_min_m, cfg.building_depth_max_m);
      const double floors_max = std::floor(cfg.building_height_max_m / cfg.floor_height_m);
      const double floors_min = std::ceil(cfg.building_height_min_m / cfg.floor_height_m);
      const double floors = std::floor(rng.uniform(floors_min, floors_max + 1.0));
      const double height = floors * cfg.floor_height_m + rng.uniform(0.0, 0.8);
      const double setback = rng.bernoulli(0.3) ? rng.uniform(0.5, 2.0) : 0.0;
      build_facade(sb, e, s + 0.05, s + w - 0.05, line + setback, depth, slab_z, height,
                   rng.bernoulli(cfg.balcony_probability));
      if (setback >= 1.1 && sb.veg().bernoulli(cfg.front_hedge_probability)) {
        // Balconies start on the first floor: the front strip is free up to there.
        const double thick = std::min(sb.veg().uniform(0.6, 1.2), setback - 0.3);
        sb.hedge(e.start + e.along * (s + 0.5 * w) + e.inward * (line + 0.1 + 0.5 * thick), e.along, slab_z, w - 1.0,
                 thick);
      }
    }
    s += w;
  }
}

// Poles and trees along the sidewalk of every edge, 0.8 m from the curb.
void build_street_furniture(SceneBuilder& sb, const BlockPlan& b, double slab_z) {
  Rng& rng = sb.rng();
  const WorldConfig& cfg = sb.world().config;
  for (int side = 0; side < 4; ++side) {
    const Edge e = block_edge(b, side);
    if (b.uniform_edge[side]) continue;  // keep the uniform street uniform
    const double corner_clear = 6.0;
    if (sb.veg().bernoulli(cfg.grass_verge_probability)) {
      // A grass verge along the curb, under the trees and poles.
      const double across0 = 0.3, across1 = 1.6;
      sb.grass(e.start + e.along * (0.5 * e.length) + e.inward * (0.5 * (across0 + across1)), yaw_of(e.along),
               0.5 * e.length - corner_clear, 0.5 * (across1 - across0), slab_z);
    }
    // Poles: street lights with an arm over the road.
    for (double s = corner_clear + rng.uniform(0.0, cfg.pole_spacing_m); s < e.length - corner_clear;
         s += cfg.pole_spacing_m * rng.uniform(0.85, 1.15)) {
      const Eigen::Vector2d xy = e.start + e.along * s + e.inward * 0.6;
      const double h = rng.uniform(6.0, 8.5);
      sb.cylinder(SurfaceClass::kPole, xy, slab_z - 0.1, slab_z + h, rng.uniform(0.07, 0.12), 0.5f);
      sb.box(SurfaceClass::kPole, xy - e.inward * 0.7, slab_z + h - 0.15, slab_z + h, 0.1, 0.8, yaw_of(e.along), 0.5f);
    }
    // Trees between the poles.
    for (double s = corner_clear + 0.5 * cfg.tree_spacing_m; s < e.length - corner_clear;
         s += cfg.tree_spacing_m * rng.uniform(0.8, 1.2)) {
      if (!rng.bernoulli(cfg.tree_probability)) continue;
      const Eigen::Vector2d xy = e.start + e.along * s + e.inward * 1.2;
      const double rh = rng.uniform(1.4, 2.6);
      const double rz = rng.uniform(1.4, 2.8);
      // Crowns overhang the road; their underside stays above 2.2 m headroom.
      const double trunk_h = std::max(rng.uniform(2.0, 3.2), 2.2 + 0.3 * rz);
      sb.cylinder(SurfaceClass::kTreeTrunk, xy, slab_z - 0.1, slab_z + trunk_h, rng.uniform(0.1, 0.2), 0.3f);
      sb.ellipsoid(SurfaceClass::kTreeCrown, {xy.x(), xy.y(), slab_z + trunk_h + 0.7 * rz},
                   {rh, rh * rng.uniform(0.85, 1.0), rz}, rng.uniform(0.0, kPi), 0.3f,
                   {sb.veg().uniform(cfg.crown_extinction_min_per_m, cfg.crown_extinction_max_per_m), 0.0});
    }
  }
}

void build_plaza(SceneBuilder& sb, const BlockPlan& b, double slab_z) {
  Rng& rng = sb.rng();
  const Eigen::Vector2d c(0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1));
  // Fountain: a low basin and a column.
  sb.cylinder(SurfaceClass::kStreetFurniture, c, slab_z - 0.1, slab_z + 0.6, 4.0, 0.4f);
  sb.cylinder(SurfaceClass::kStreetFurniture, c, slab_z + 0.6, slab_z + 2.5, 0.5, 0.4f);
  // A kiosk and a few benches and lamps, sparse on purpose.
  sb.box(SurfaceClass::kStreetFurniture, c + Eigen::Vector2d(18.0, 12.0), slab_z - 0.1, slab_z + 2.6, 1.6, 1.2,
         rng.uniform(0.0, kPi), 0.5f);
  for (int k = 0; k < 6; ++k) {
    const double a = 2.0 * kPi * k / 6.0 + 0.3;
    const Eigen::Vector2d p = c + Eigen::Vector2d(std::cos(a), std::sin(a)) * 9.0;
    sb.box(SurfaceClass::kStreetFurniture, p, slab_z - 0.1, slab_z + 0.45, 0.9, 0.25, a + 0.5 * kPi, 0.35f);
  }
  const double hx = 0.5 * (b.x1 - b.x0) - 4.0;
  const double hy = 0.5 * (b.y1 - b.y0) - 4.0;
  for (int sx = -1; sx <= 1; sx += 2) {
    for (int sy = -1; sy <= 1; sy += 2) {
      sb.cylinder(SurfaceClass::kPole, c + Eigen::Vector2d(sx * hx, sy * hy), slab_z - 0.1, slab_z + 7.0, 0.1, 0.5f);
    }
  }
  // Planted beds between the benches.
  for (int k = 0; k < 6; ++k) {
    const double a = 2.0 * kPi * (k + 0.5) / 6.0 + 0.3;
    sb.shrub(c + Eigen::Vector2d(std::cos(a), std::sin(a)) * 9.0, slab_z, sb.veg().uniform(0.5, 1.0));
  }
}

void build_parking_lot(SceneBuilder& sb, const BlockPlan& b, double slab_z) {
  Rng& rng = sb.rng();
  const WorldConfig& cfg = sb.world().config;
  // A low fence around it, with an opening on each side.
  for (int side = 0; side < 4; ++side) {
    const Edge e = block_edge(b, side);
    const double line = cfg.sidewalk_width_m;
    const double half = 0.5 * e.length - line;
    const double open = 6.0;
    for (int part = 0; part < 2; ++part) {
      const double s_a = part == 0 ? line : 0.5 * e.length + 0.5 * open;
      const double s_b = part == 0 ? 0.5 * e.length - 0.5 * open : e.length - line;
      (void)half;
      sb.box(SurfaceClass::kWall, e.start + e.along * (0.5 * (s_a + s_b)) + e.inward * line, slab_z - 0.1, slab_z + 1.2,
             0.5 * (s_b - s_a), 0.03, yaw_of(e.along), 0.3f);
    }
  }
  // Rows of parked cars (on the slab: their z comes from the slab).
  const double x_start = b.x0 + cfg.sidewalk_width_m + 6.0;
  const double x_end = b.x1 - cfg.sidewalk_width_m - 6.0;
  for (double y = b.y0 + cfg.sidewalk_width_m + 8.0; y < b.y1 - cfg.sidewalk_width_m - 8.0; y += 14.0) {
    for (double x = x_start; x < x_end; x += 2.7) {
      if (!rng.bernoulli(0.6)) continue;
      const double len = rng.uniform(4.0, 4.9);
      const auto paint = static_cast<float>(rng.uniform(0.15, 0.7));
      const double yaw = 0.5 * kPi + (rng.bernoulli(0.5) ? 0.0 : kPi);
      sb.slab_car({x, y}, yaw, slab_z, len, paint);
    }
  }
}

// Lots along the four edges of a block, each given to build(edge, s0, s1):
// south and north edges run the full length, east and west edges stop
// `corner_m` short of the corners (their neighbours' lots fill those).
template <class BuildLot>
void for_each_lot(const BlockPlan& b, double corner_m, double lot_min_m, double lot_max_m, Rng& rng,
                  const BuildLot& build) {
  for (int side = 0; side < 4; ++side) {
    const Edge e = block_edge(b, side);
    const bool full = side % 2 == 0;
    const double s_begin = full ? 0.0 : corner_m, s_end = full ? e.length : e.length - corner_m;
    double s = s_begin;
    while (s < s_end - lot_min_m) {
      double w = rng.uniform(lot_min_m, lot_max_m);
      if (s_end - (s + w) < lot_min_m) w = s_end - s;
      build(e, s, s + w);
      s += w;
    }
  }
}

// Free depth from a block edge's building line towards the block's middle.
double lot_depth_available(const BlockPlan& b, const WorldConfig& cfg) {
  return 0.5 * std::min(b.x1 - b.x0, b.y1 - b.y0) - cfg.sidewalk_width_m - 1.0;
}

// Detached houses behind front gardens: a lawn, often a hedge on the lot
// front, a driveway with a car, a garden tree, shrubs by the house.
void build_suburban_block(SceneBuilder& sb, const BlockPlan& b, double slab_z) {
  Rng& rng = sb.rng();
  const WorldConfig& cfg = sb.world().config;
  const double line = cfg.sidewalk_width_m;
  const double available = lot_depth_available(b, cfg);
  const double corner = std::min(line + 9.0 + cfg.building_depth_max_m + 2.0, available);
  for_each_lot(b, corner, cfg.lot_width_min_m, cfg.lot_width_max_m, rng, [&](const Edge& e, double s0, double s1) {
    const double w = s1 - s0;
    const double front = rng.uniform(5.0, 9.0);
    const double depth = std::min(rng.uniform(cfg.building_depth_min_m, cfg.building_depth_max_m), available - front);
    const double height = rng.uniform(cfg.building_height_min_m, cfg.building_height_max_m);
    const bool drive_first = rng.bernoulli(0.5);
    const double drive_w = 3.2;
    const double house_w = std::min(w - drive_w - 1.5, rng.uniform(8.0, 13.0));
    if (house_w < 5.0 || depth < 5.0) return;
    const double d0 = drive_first ? s0 + 0.3 : s1 - 0.3 - drive_w;  // driveway [d0, d0 + drive_w]
    const double h0 = drive_first ? s0 + drive_w + 0.8 : s1 - drive_w - 0.8 - house_w;
    build_facade(sb, e, h0, h0 + house_w, line + front, depth, slab_z, height, false);
    const double yaw = yaw_of(e.along);
    // The garden: everything of the lot front but the driveway.
    const double g0 = drive_first ? d0 + drive_w + 0.2 : s0 + 0.2, g1 = drive_first ? s1 - 0.2 : d0 - 0.2;
    double lawn_from = line + 0.1;
    if (rng.bernoulli(cfg.front_hedge_probability)) {
      const double thick = rng.uniform(0.6, 1.0);
      sb.hedge(e.start + e.along * (0.5 * (g0 + g1)) + e.inward * (line + 0.1 + 0.5 * thick), e.along, slab_z, g1 - g0,
               thick);
      lawn_from += thick + 0.1;
    }
    const double lawn_to = line + front - 0.3;
    sb.grass(e.start + e.along * (0.5 * (g0 + g1)) + e.inward * (0.5 * (lawn_from + lawn_to)), yaw, 0.5 * (g1 - g0),
             0.5 * (lawn_to - lawn_from), slab_z);
    if (rng.bernoulli(0.6)) {
      sb.slab_car(e.start + e.along * (d0 + 0.5 * drive_w) + e.inward * (line + 0.5 * front), yaw_of(e.inward), slab_z,
                  rng.uniform(4.0, 4.6), static_cast<float>(rng.uniform(0.15, 0.7)));
    }
    if (rng.bernoulli(0.5) && front >= 5.5 && g1 - g0 > 5.0) {
      const double r = std::min(rng.uniform(1.5, 3.0), 0.5 * (lawn_to - lawn_from) + 1.0);
      sb.tree(e.start + e.along * rng.uniform(g0 + 2.0, g1 - 2.0) + e.inward * (0.5 * (lawn_from + lawn_to)), slab_z,
              r);
    }
    const int shrubs = static_cast<int>(rng.uniform_int(4));
    for (int k = 0; k < shrubs; ++k)
      sb.shrub(e.start + e.along * rng.uniform(h0 + 0.8, h0 + house_w - 0.8) + e.inward * (lawn_to - 0.6), slab_z,
               rng.uniform(0.35, 0.7));
    if (rng.bernoulli(0.3)) {
      // A hedge between this garden and the next.
      const double at = drive_first ? s1 - 0.4 : s0 + 0.4;
      sb.hedge(e.start + e.along * at + e.inward * (lawn_from + 0.5 * (lawn_to - lawn_from)), e.inward, slab_z,
               lawn_to - lawn_from, 0.6);
    }
  });
}

// A few large buildings set far back, open lawns with many trees and shrubs.
void build_campus_block(SceneBuilder& sb, const BlockPlan& b, double slab_z) {
  Rng& rng = sb.rng();
  const WorldConfig& cfg = sb.world().config;
  const double line = cfg.sidewalk_width_m;
  const double available = lot_depth_available(b, cfg);
  std::vector<OrientedBox2d> footprints;
  const bool both = rng.bernoulli(0.5);
  const int first_side = rng.bernoulli(0.5) ? 0 : 2;
  for (int side = 0; side < 4; side += 2) {
    if (!both && side != first_side) continue;
    const Edge e = block_edge(b, side);
    const double length = rng.uniform(0.35, 0.6) * e.length;
    const double s0 = rng.uniform(8.0, std::max(8.0, e.length - 8.0 - length));
    const double setback = std::min(rng.uniform(8.0, 16.0), 0.4 * available);
    const double depth = std::min(rng.uniform(15.0, 24.0), available - setback);
    const double height = rng.uniform(cfg.building_height_min_m, cfg.building_height_max_m);
    if (depth < 6.0) continue;
    build_facade(sb, e, s0, s0 + length, line + setback, depth, slab_z, height, false);
    OrientedBox2d foot;
    foot.center_m = e.start + e.along * (s0 + 0.5 * length) + e.inward * (line + setback + 0.5 * depth);
    foot.half_extent_m = {0.5 * length + 3.0, 0.5 * depth + 3.0};
    foot.yaw_rad = yaw_of(e.along);
    footprints.push_back(foot);
  }
  auto free = [&](const Eigen::Vector2d& p) {
    for (const OrientedBox2d& f : footprints)
      if (f.contains_xy(p)) return false;
    return true;
  };
  // One lawn over the block inside the sidewalks.
  const Eigen::Vector2d centre(0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1));
  const double hx = 0.5 * (b.x1 - b.x0) - line - 0.3, hy = 0.5 * (b.y1 - b.y0) - line - 0.3;
  sb.grass(centre, 0.0, hx, hy, slab_z);
  // Trees on a jittered grid, shrubs in clumps.
  const double spacing = 9.0;
  for (double x = b.x0 + line + 4.0; x < b.x1 - line - 4.0; x += spacing) {
    for (double y = b.y0 + line + 4.0; y < b.y1 - line - 4.0; y += spacing) {
      if (!rng.bernoulli(0.5)) continue;
      const Eigen::Vector2d p(x + rng.uniform(-2.5, 2.5), y + rng.uniform(-2.5, 2.5));
      const double r = rng.uniform(2.0, 3.8);
      Eigen::Vector2d clear = p;
      bool ok = free(p);
      for (int k = 0; ok && k < 4; ++k) {
        const double a = 0.5 * kPi * k;
        clear = p + r * Eigen::Vector2d(std::cos(a), std::sin(a));
        ok = free(clear);
      }
      if (ok) sb.tree(p, slab_z, r);
    }
  }
  const int clumps = 4 + static_cast<int>(rng.uniform_int(5));
  for (int c = 0; c < clumps; ++c) {
    const Eigen::Vector2d at(rng.uniform(b.x0 + line + 3.0, b.x1 - line - 3.0),
                             rng.uniform(b.y0 + line + 3.0, b.y1 - line - 3.0));
    const int n = 2 + static_cast<int>(rng.uniform_int(4));
    for (int k = 0; k < n; ++k) {
      const Eigen::Vector2d p = at + Eigen::Vector2d(rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5));
      if (free(p)) sb.shrub(p, slab_z, rng.uniform(0.5, 1.1));
    }
  }
}

// Large sheds behind yards, chain-link fences (which let most rays through)
// on the lot fronts, containers in the yards.
void build_industrial_block(SceneBuilder& sb, const BlockPlan& b, double slab_z) {
  Rng& rng = sb.rng();
  const WorldConfig& cfg = sb.world().config;
  const double line = cfg.sidewalk_width_m;
  const double available = lot_depth_available(b, cfg);
  const double corner = std::min(line + 12.0 + cfg.building_depth_max_m, available);
  for_each_lot(b, corner, cfg.lot_width_min_m, cfg.lot_width_max_m, rng, [&](const Edge& e, double s0, double s1) {
    const double w = s1 - s0;
    const double yaw = yaw_of(e.along);
    const double yard = rng.uniform(4.0, 12.0);
    const double depth = std::min(rng.uniform(cfg.building_depth_min_m, cfg.building_depth_max_m), available - yard);
    const double height = rng.uniform(cfg.building_height_min_m, cfg.building_height_max_m);
    const auto cladding = static_cast<float>(rng.uniform(0.35, 0.65));
    if (depth >= 6.0) {
      sb.box(SurfaceClass::kBuilding, e.start + e.along * (0.5 * (s0 + s1)) + e.inward * (line + yard + 0.5 * depth),
             slab_z - 0.2, slab_z + height, 0.5 * w - 1.0, 0.5 * depth, yaw, cladding);
      // Roller doors and a band of high windows (no rooms behind: opaque).
      const int doors = 1 + static_cast<int>(rng.uniform_int(3));
      for (int k = 0; k < doors; ++k) {
        const double at = s0 + w * (k + 0.5) / doors;
        sb.box(SurfaceClass::kFacadeDetail, e.start + e.along * at + e.inward * (line + yard - 0.05), slab_z,
               slab_z + 4.5, 2.0, 0.05, yaw, 0.3f);
      }
      sb.box(SurfaceClass::kWindow, e.start + e.along * (0.5 * (s0 + s1)) + e.inward * (line + yard - 0.02),
             slab_z + height - 2.0, slab_z + height - 1.0, 0.5 * w - 3.0, 0.02, yaw, 0.07f);
    }
    // The fence on the building line, with an 8 m gate.
    const double gate = rng.uniform(s0 + 2.0, std::max(s0 + 2.0, s1 - 10.0));
    const double fence_h = rng.uniform(2.0, 2.4);
    const Material chain_link{0.0, 0.7};
    for (const auto& [a, c] : {std::pair<double, double>{s0 + 0.2, gate}, {gate + 8.0, s1 - 0.2}}) {
      if (c - a < 0.5) continue;
      sb.box(SurfaceClass::kWall, e.start + e.along * (0.5 * (a + c)) + e.inward * (line + 0.05), slab_z - 0.1,
             slab_z + fence_h, 0.5 * (c - a), 0.03, yaw, 0.35f, chain_link);
    }
    // Containers along the yard (20 or 40 ft), some stacked two high.
    if (yard >= 5.0 && rng.bernoulli(0.6)) {
      double at = s0 + 1.5;
      const int count = 1 + static_cast<int>(rng.uniform_int(4));
      for (int k = 0; k < count; ++k) {
        const double length = rng.bernoulli(0.5) ? 6.06 : 12.19;
        if (at + length > s1 - 1.5) break;
        const auto paint = static_cast<float>(rng.uniform(0.2, 0.6));
        const int levels = rng.bernoulli(0.3) ? 2 : 1;
        const Eigen::Vector2d c = e.start + e.along * (at + 0.5 * length) + e.inward * (line + 1.0 + 1.22);
        for (int l = 0; l < levels; ++l)
          sb.box(SurfaceClass::kContainer, c, slab_z + 2.59 * l, slab_z + 2.59 * (l + 1), 0.5 * length, 1.22, yaw,
                 paint);
        at += length + rng.uniform(0.5, 3.0);
      }
    }
  });
}

// Rounded-rectangle loop, counter-clockwise, sampled every `spacing`.
std::vector<Eigen::Vector2d> rounded_rectangle(double x0, double y0, double x1, double y1, double r, double spacing,
                                               double start_along_south) {
  std::vector<Eigen::Vector2d> pts;
  // Build a dense outline first, then resample at uniform arc length from the start.
  std::vector<Eigen::Vector2d> dense;
  auto line = [&](Eigen::Vector2d a, Eigen::Vector2d b) {
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / 0.05)));
    for (int k = 0; k < n; ++k) dense.push_back(a + (b - a) * (static_cast<double>(k) / n));
  };
  auto arc = [&](Eigen::Vector2d c, double a0) {
    const int n = std::max(8, static_cast<int>(std::ceil(0.5 * kPi * r / 0.05)));
    for (int k = 0; k < n; ++k) {
      const double a = a0 + 0.5 * kPi * k / n;
      dense.push_back(c + r * Eigen::Vector2d(std::cos(a), std::sin(a)));
    }
  };
  line({x0 + r, y0}, {x1 - r, y0});
  arc({x1 - r, y0 + r}, -0.5 * kPi);
  line({x1, y0 + r}, {x1, y1 - r});
  arc({x1 - r, y1 - r}, 0.0);
  line({x1 - r, y1}, {x0 + r, y1});
  arc({x0 + r, y1 - r}, 0.5 * kPi);
  line({x0, y1 - r}, {x0, y0 + r});
  arc({x0 + r, y0 + r}, kPi);
  // Rotate so the loop starts `start_along_south` after the south-west arc.
  const std::size_t n = dense.size();
  std::size_t start = 0;
  for (std::size_t k = 0; k < n; ++k) {
    if (dense[k].y() == y0 && dense[k].x() >= x0 + r + start_along_south) {
      start = k;
      break;
    }
  }
  std::rotate(dense.begin(), dense.begin() + static_cast<std::ptrdiff_t>(start), dense.end());
  double acc = 0.0;
  double next = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d& a = dense[k];
    const Eigen::Vector2d& b = dense[(k + 1) % n];
    const double seg = (b - a).norm();
    while (next <= acc + seg) {
      const double f = seg > 0.0 ? (next - acc) / seg : 0.0;
      pts.push_back(a + (b - a) * f);
      next += spacing;
    }
    acc += seg;
  }
  // Drop a last point that falls (almost) on the first: the loop closes itself.
  if (pts.size() > 1 && (pts.back() - pts.front()).norm() < 0.5 * spacing) pts.pop_back();
  return pts;
}

}  // namespace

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

Status validate(const WorldConfig& c) {
  const double values[] = {c.loop_length_m,
                           c.road_width_m,
                           c.sidewalk_width_m,
                           c.curb_height_m,
                           c.building_height_min_m,
                           c.building_height_max_m,
                           c.building_depth_min_m,
                           c.building_depth_max_m,
                           c.lot_width_min_m,
                           c.lot_width_max_m,
                           c.floor_height_m,
                           c.pole_spacing_m,
                           c.tree_spacing_m,
                           c.terrain_amplitude_m,
                           c.terrain_wavelength_min_m,
                           c.terrain_wavelength_max_m,
                           c.route_offset_from_curb_m,
                           c.route_spacing_m,
                           c.route_corner_radius_m};
  for (double v : values) {
    if (!std::isfinite(v)) return InvalidArgument("world config: non-finite value");
  }
  if (c.loop_blocks_x < 1 || c.loop_blocks_y < 1 || c.loop_blocks_x > 50 || c.loop_blocks_y > 50)
    return InvalidArgument("world config: loop_blocks_x/y must be in [1, 50]");
  if (c.margin_blocks < 0 || c.margin_blocks > 5)
    return InvalidArgument("world config: margin_blocks must be in [0, 5]");
  if (c.road_width_m < 4.0) return InvalidArgument("world config: road_width_m must be >= 4");
  if (c.route_offset_from_curb_m <= 0.5 || c.route_offset_from_curb_m >= 0.5 * c.road_width_m)
    return InvalidArgument("world config: route_offset_from_curb_m must be in (0.5, road_width_m / 2)");
  if (c.sidewalk_width_m < 1.0) return InvalidArgument("world config: sidewalk_width_m must be >= 1");
  if (c.curb_height_m < 0.0 || c.curb_height_m > 0.5)
    return InvalidArgument("world config: curb_height_m must be in [0, 0.5]");
  if (c.building_height_min_m < c.floor_height_m || c.building_height_max_m < c.building_height_min_m)
    return InvalidArgument("world config: need floor_height_m <= building_height_min_m <= building_height_max_m");
  if (c.floor_height_m < 2.0) return InvalidArgument("world config: floor_height_m must be >= 2");
  if (c.building_depth_min_m <= 1.0 || c.building_depth_max_m < c.building_depth_min_m)
    return InvalidArgument("world config: bad building depth range");
  if (c.lot_width_min_m < 3.0 || c.lot_width_max_m < c.lot_width_min_m)
    return InvalidArgument("world config: bad lot width range");
  if (c.pole_spacing_m < 2.0 || c.tree_spacing_m < 2.0)
    return InvalidArgument("world config: pole/tree spacing must be >= 2 m");
  if (c.terrain_amplitude_m < 0.0 || c.terrain_amplitude_m > 1.0)
    return InvalidArgument("world config: terrain_amplitude_m must be in [0, 1]");
  if (c.terrain_wavelength_min_m < 20.0 || c.terrain_wavelength_max_m < c.terrain_wavelength_min_m)
    return InvalidArgument("world config: terrain wavelengths must be >= 20 m and ordered");
  if (c.route_spacing_m <= 0.0 || c.route_spacing_m > 10.0)
    return InvalidArgument("world config: route_spacing_m must be in (0, 10]");
  if (c.route_corner_radius_m < 0.5) return InvalidArgument("world config: route_corner_radius_m must be >= 0.5");
  const double extinction_ranges[][2] = {{c.crown_extinction_min_per_m, c.crown_extinction_max_per_m},
                                         {c.hedge_extinction_min_per_m, c.hedge_extinction_max_per_m},
                                         {c.grass_extinction_min_per_m, c.grass_extinction_max_per_m}};
  for (const auto& r : extinction_ranges) {
    if (!(r[0] > 0.0 && r[1] >= r[0] && r[1] <= 1000.0))
      return InvalidArgument("world config: extinction ranges must satisfy 0 < min <= max <= 1000 per m");
  }
  if (!(c.room_depth_min_m >= 0.5 && c.room_depth_max_m >= c.room_depth_min_m && c.room_depth_max_m <= 20.0))
    return InvalidArgument("world config: need 0.5 <= room_depth_min_m <= room_depth_max_m <= 20");
  const double probs[] = {c.gap_probability,         c.balcony_probability, c.tree_probability,
                          c.parked_car_probability,  c.hedge_probability,   c.front_hedge_probability,
                          c.grass_verge_probability, c.glass_transmittance};
  for (double p : probs) {
    if (!(p >= 0.0 && p <= 1.0)) return InvalidArgument("world config: probabilities must be in [0, 1]");
  }
  if (c.uniform_street_blocks < 1 || c.uniform_street_blocks > c.loop_blocks_x)
    return InvalidArgument("world config: uniform_street_blocks must be in [1, loop_blocks_x]");
  // The block pitch follows from the loop length; blocks must have room for buildings.
  const double d = 0.5 * c.road_width_m - c.route_offset_from_curb_m;
  const double pitch = (c.loop_length_m - 8.0 * d + (8.0 - 2.0 * kPi) * c.route_corner_radius_m) /
                       (2.0 * (c.loop_blocks_x + c.loop_blocks_y));
  const double block = pitch - c.road_width_m;
  if (block < 2.0 * (c.sidewalk_width_m + c.building_depth_max_m) + 4.0)
    return InvalidArgument("world config: loop_length_m too short for its blocks (block " + std::to_string(block) +
                           " m cannot hold buildings of depth " + std::to_string(c.building_depth_max_m) + " m)");
  if (c.route_corner_radius_m > 0.25 * pitch) return InvalidArgument("world config: route_corner_radius_m too large");
  return Status::Ok();
}

std::vector<std::uint32_t> add_parked_car(World& world, const Eigen::Vector2d& xy, double yaw, double length,
                                          double width, float paint) {
  const double z = world.terrain.height(xy.x(), xy.y());
  const Eigen::Vector2d dir(std::cos(yaw), std::sin(yaw));
  std::vector<std::uint32_t> ids;
  Primitive body;
  body.shape = PrimitiveShape::kBox;
  body.surface = SurfaceClass::kParkedCar;
  body.center_m = {xy.x(), xy.y(), z + 0.625};
  body.half_extent_m = {0.5 * length, 0.5 * width, 0.375};
  body.yaw_rad = yaw;
  body.reflectivity = paint;
  ids.push_back(world.add_primitive(body));
  Primitive cabin = body;
  const Eigen::Vector2d c = xy - dir * (0.1 * length);
  cabin.center_m = {c.x(), c.y(), z + 1.25};
  cabin.half_extent_m = {0.27 * length, 0.46 * width, 0.25};
  cabin.reflectivity = 0.1f;  // mostly glass
  ids.push_back(world.add_primitive(cabin));
  return ids;
}

Result<World> generate_world(const WorldConfig& config) {
  FLEETMAP_RETURN_IF_ERROR(validate(config));
  World world;
  world.config = config;
  Rng rng(derive_seed(config.seed, 0x776f726c64ULL));  // "world"

  // Terrain: four plane waves with log-uniform wavelengths.
  for (int k = 0; k < 4; ++k) {
    const double lambda = config.terrain_wavelength_min_m *
                          std::pow(config.terrain_wavelength_max_m / config.terrain_wavelength_min_m, rng.uniform());
    const double dir = rng.uniform(0.0, 2.0 * kPi);
    TerrainModel::Wave w;
    w.kx = 2.0 * kPi / lambda * std::cos(dir);
    w.ky = 2.0 * kPi / lambda * std::sin(dir);
    w.phase_rad = rng.uniform(0.0, 2.0 * kPi);
    w.amplitude_m = config.terrain_amplitude_m * rng.uniform(0.3, 0.6);
    world.terrain.waves.push_back(w);
  }

  // Street grid: street centre lines at x_i, y_j; the loop's centre-line
  // rectangle is centred on the origin.
  const int bx = config.loop_blocks_x, by = config.loop_blocks_y, m = config.margin_blocks;
  const double d = 0.5 * config.road_width_m - config.route_offset_from_curb_m;  // route lane from centre line
  const double r = config.route_corner_radius_m;
  const double pitch = (config.loop_length_m - 8.0 * d + (8.0 - 2.0 * kPi) * r) / (2.0 * (bx + by));
  const int nx = bx + 2 * m, ny = by + 2 * m;  // blocks per axis
  world.block_pitch_m = pitch;
  auto street_x = [&](int i) { return (i - m) * pitch - 0.5 * bx * pitch; };
  auto street_y = [&](int j) { return (j - m) * pitch - 0.5 * by * pitch; };
  const double half_road = 0.5 * config.road_width_m;

  // Plan blocks: cell (i, j) spans streets i..i+1, j..j+1. Special uses:
  // plaza inside the loop on its south side, a parking lot facing it across
  // the street, and merged blocks on both sides of the uniform (north) street.
  const int plaza_i = m + bx / 2, plaza_j = m;
  const int uniform_i0 = m, uniform_i1 = m + config.uniform_street_blocks;  // [i0, i1)
  std::vector<BlockPlan> plans;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const bool uniform_row = config.with_uniform_street && (j == m + by - 1 || j == m + by);
      const bool in_uniform = uniform_row && i >= uniform_i0 && i < uniform_i1;
      if (in_uniform && i != uniform_i0) continue;  // merged into the first block of the run
      BlockPlan b;
      b.x0 = street_x(i) + half_road;
      b.x1 = street_x(in_uniform ? uniform_i1 : i + 1) - half_road;
      b.y0 = street_y(j) + half_road;
      b.y1 = street_y(j + 1) - half_road;
      if (in_uniform) b.uniform_edge[j == m + by - 1 ? 2 : 0] = true;
      if (config.with_plaza && i == plaza_i && j == plaza_j) b.use = BlockUse::kPlaza;
      if (config.with_plaza && i == plaza_i && j == plaza_j - 1) b.use = BlockUse::kParkingLot;
      plans.push_back(b);
    }
  }

  Rng vegetation_rng(derive_seed(config.seed, 0x76656765ULL));  // "vege"
  SceneBuilder sb(world, rng, vegetation_rng);
  const WorldConfig& cfg = config;
  for (const BlockPlan& b : plans) {
    const double top = slab_top(world, b);
    OrientedBox2d foot;
    foot.center_m = {0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1)};
    foot.half_extent_m = {0.5 * (b.x1 - b.x0), 0.5 * (b.y1 - b.y0)};
    foot.z_min_m = top - 1.0;
    foot.z_max_m = top;
    world.blocks.push_back(foot);
    // The slab: its top is the sidewalk, its sides the curbs.
    sb.box(SurfaceClass::kSidewalk, foot.center_m, top - 1.0, top, foot.half_extent_m.x(), foot.half_extent_m.y(), 0.0,
           0.3f);
    switch (b.use) {
      case BlockUse::kPlaza: build_plaza(sb, b, top); break;
      case BlockUse::kParkingLot:
        build_parking_lot(sb, b, top);
        build_street_furniture(sb, b, top);
        break;
      case BlockUse::kBuildings: {
        if (cfg.style != WorldStyle::kUrban) {
          if (cfg.style == WorldStyle::kSuburban) build_suburban_block(sb, b, top);
          if (cfg.style == WorldStyle::kCampus) build_campus_block(sb, b, top);
          if (cfg.style == WorldStyle::kIndustrial) build_industrial_block(sb, b, top);
          build_street_furniture(sb, b, top);
          break;
        }
        // South and north edges run the full length; east and west edges stop
        // short of the corners their neighbours' buildings already fill.
        const double corner = cfg.sidewalk_width_m + cfg.building_depth_max_m;
        for (int side = 0; side < 4; ++side) {
          const double len = (side % 2 == 0) ? b.x1 - b.x0 : b.y1 - b.y0;
          const bool full = side % 2 == 0 || b.uniform_edge[side];
          build_edge(sb, b, side, top, full ? 0.0 : corner, full ? len : len - corner);
        }
        build_street_furniture(sb, b, top);
        break;
      }
    }
  }

  // The route: the loop's centre-line rectangle pushed out by d, so the robot
  // keeps right (counter-clockwise loop: its right is the outside).
  const double lx0 = street_x(m) - d, lx1 = street_x(m + bx) + d;
  const double ly0 = street_y(m) - d, ly1 = street_y(m + by) + d;
  const std::vector<Eigen::Vector2d> loop = rounded_rectangle(lx0, ly0, lx1, ly1, r, config.route_spacing_m, 20.0);

  // Parked cars along curbs, except the route's own (outer) curb on the loop
  // and near intersections.
  auto on_route_curb = [&](const Eigen::Vector2d& p) {
    const double tol = half_road + 0.5;
    const bool south = std::abs(p.y() - (street_y(m) - half_road)) < 0.5 && p.x() > lx0 - tol && p.x() < lx1 + tol;
    const bool north = std::abs(p.y() - (street_y(m + by) + half_road)) < 0.5 && p.x() > lx0 - tol && p.x() < lx1 + tol;
    const bool west = std::abs(p.x() - (street_x(m) - half_road)) < 0.5 && p.y() > ly0 - tol && p.y() < ly1 + tol;
    const bool east = std::abs(p.x() - (street_x(m + bx) + half_road)) < 0.5 && p.y() > ly0 - tol && p.y() < ly1 + tol;
    return south || north || west || east;
  };
  for (const BlockPlan& b : plans) {
    for (int side = 0; side < 4; ++side) {
      if (b.uniform_edge[side]) continue;
      const Edge e = block_edge(b, side);
      const Eigen::Vector2d curb_mid = e.start + e.along * (0.5 * e.length);
      if (on_route_curb(curb_mid)) continue;
      for (double s = 10.0; s < e.length - 10.0; s += 6.0) {
        if (!rng.bernoulli(cfg.parked_car_probability)) continue;
        const Eigen::Vector2d xy = e.start + e.along * s - e.inward * 1.1;  // on the road, 1.1 m from the curb
        sb.parked_car(xy, yaw_of(e.along));
      }
    }
  }

  // Waypoints with stops at the loop's corners (crossings) and two deliveries.
  world.route.reserve(loop.size());
  for (const Eigen::Vector2d& p : loop) {
    RouteWaypoint w;
    w.position_m = p;
    world.route.push_back(w);
  }
  const std::size_t n = world.route.size();
  double length = 0.0;
  for (std::size_t k = 0; k < n; ++k)
    length += (world.route[(k + 1) % n].position_m - world.route[k].position_m).norm();
  world.route_length_m = length;
  // Turn rate per waypoint: the corners are where the heading changes.
  std::vector<double> curvature(n, 0.0);
  for (std::size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d a = world.route[(k + n - 1) % n].position_m;
    const Eigen::Vector2d b = world.route[k].position_m;
    const Eigen::Vector2d c = world.route[(k + 1) % n].position_m;
    const double h0 = std::atan2(b.y() - a.y(), b.x() - a.x());
    const double h1 = std::atan2(c.y() - b.y(), c.x() - b.x());
    double dh = h1 - h0;
    while (dh > kPi) dh -= 2.0 * kPi;
    while (dh < -kPi) dh += 2.0 * kPi;
    curvature[k] = std::abs(dh) / std::max(1e-9, (c - a).norm() * 0.5);
  }
  const double corner_speed = std::sqrt(0.6 * r);  // 0.6 m/s^2 lateral acceleration
  for (std::size_t k = 0; k < n; ++k) {
    if (curvature[k] > 0.5 / r) world.route[k].speed_limit_mps = corner_speed;
  }
  // A stop just before each corner: the first waypoint of a curved run.
  for (std::size_t k = 0; k < n; ++k) {
    const bool starts_turn =
        world.route[k].speed_limit_mps > 0.0 && world.route[(k + n - 1) % n].speed_limit_mps == 0.0;
    if (starts_turn) {
      const std::size_t stop_at = (k + n - static_cast<std::size_t>(std::ceil(3.0 / cfg.route_spacing_m))) % n;
      world.route[stop_at].stop_duration_s = rng.uniform(3.0, 8.0);
    }
  }
  for (int k = 0; k < 2; ++k) {
    const std::size_t idx = static_cast<std::size_t>((0.3 + 0.4 * k) * static_cast<double>(n));
    if (world.route[idx].speed_limit_mps == 0.0) world.route[idx].stop_duration_s = rng.uniform(15.0, 25.0);
  }

  // Named places along the route.
  if (config.with_plaza) {
    RouteFeature plaza;
    plaza.kind = "plaza";
    plaza.area.center_m = {0.5 * (street_x(plaza_i) + street_x(plaza_i + 1)), street_y(plaza_j)};
    plaza.area.half_extent_m = {0.5 * pitch, pitch};
    world.features.push_back(plaza);
  }
  if (config.with_uniform_street) {
    RouteFeature u;
    u.kind = "uniform_street";
    u.area.center_m = {0.5 * (street_x(uniform_i0) + street_x(uniform_i1)), street_y(m + by)};
    u.area.half_extent_m = {0.5 * (street_x(uniform_i1) - street_x(uniform_i0)) - half_road,
                            half_road + cfg.sidewalk_width_m};
    world.features.push_back(u);
  }

  // Bounds: every primitive plus the outermost streets.
  Aabb bounds;
  bounds.min_m = Eigen::Vector3d(street_x(0) - half_road - 10.0, street_y(0) - half_road - 10.0, -1.0);
  bounds.max_m = Eigen::Vector3d(street_x(nx) + half_road + 10.0, street_y(ny) + half_road + 10.0, 1.0);
  for (const Primitive& p : world.primitives) {
    const Aabb a = primitive_bounds(p);
    bounds.min_m = bounds.min_m.cwiseMin(a.min_m);
    bounds.max_m = bounds.max_m.cwiseMax(a.max_m);
  }
  world.bounds = bounds;
  return world;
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
