// The blocks of the simulated district (generate_world, tools/sim/world.cpp):
// a scene builder that adds primitives with consecutive ids, and one builder
// per kind of block. Urban blocks (facades, street furniture, plazas, parking
// lots) are in urban_blocks.cpp, the other styles' in styled_blocks.cpp.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <vector>

#include "tools/sim/random.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim::blocks {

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

inline double yaw_of(const Eigen::Vector2d& dir) { return std::atan2(dir.y(), dir.x()); }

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

Edge block_edge(const BlockPlan& b, int side);

// Mean terrain height along a block's boundary: its slab top is this plus the
// curb height, so the curb stays about curb_height_m everywhere around it.
double slab_top(const World& w, const BlockPlan& b);

// Street-facing facade of one building: wall piers and floor bands in front of
// a glass body, so windows read as insets; optional balconies; a roof parapet.
void build_facade(SceneBuilder& sb, const Edge& e, double s0, double s1, double setback, double depth, double base_z,
                  double height, bool balconies);

// Buildings along one block edge, with gaps bridged by walls or fences.
void build_edge(SceneBuilder& sb, const BlockPlan& b, int side, double slab_z, double s_begin, double s_end);

// Poles and trees along the sidewalk of every edge, 0.8 m from the curb.
void build_street_furniture(SceneBuilder& sb, const BlockPlan& b, double slab_z);

void build_plaza(SceneBuilder& sb, const BlockPlan& b, double slab_z);

void build_parking_lot(SceneBuilder& sb, const BlockPlan& b, double slab_z);

// Detached houses behind front gardens: a lawn, often a hedge on the lot
// front, a driveway with a car, a garden tree, shrubs by the house.
void build_suburban_block(SceneBuilder& sb, const BlockPlan& b, double slab_z);

// A few large buildings set far back, open lawns with many trees and shrubs.
void build_campus_block(SceneBuilder& sb, const BlockPlan& b, double slab_z);

// Large sheds behind yards, chain-link fences (which let most rays through)
// on the lot fronts, containers in the yards.
void build_industrial_block(SceneBuilder& sb, const BlockPlan& b, double slab_z);

}  // namespace fleetmap::sim::blocks
