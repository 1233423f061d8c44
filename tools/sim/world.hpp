// The simulated world: a procedural urban district around a closed delivery loop.
//
// Everything is in the map frame (east-north-up, metres, double). The district
// is a grid of city blocks separated by streets. Each block is a raised slab
// (its top is the sidewalk, `curb_height_m` above the road), carrying
// buildings along its edges with facade detail (piers between window insets,
// floor ledges, balconies, recessed entrances), poles, trees, walls and
// fences. Parked cars stand along curbs. The delivery loop runs on the road,
// `route_offset_from_curb_m` from the curb, counter-clockwise around a
// rectangle of blocks; along it are an open plaza (few features nearby) and a
// long uniform street (continuous plain facades): the places where scan
// matching is weak, as in the paper's urban loop.
//
// The road surface is a smooth, low-amplitude height field (a few centimetres
// over tens of metres): `World::terrain_height` is analytic (C-infinity, used
// for vehicle poses so IMU rates stay smooth); the ray caster intersects its
// bilinear interpolation on its grid cells (2 m), which stays within about a
// millimetre of it at the default wavelengths (>= 40 m).
//
// Generation is a pure function of WorldConfig (including `seed`): the same
// config gives the same world, primitive for primitive.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap::sim {

// What a surface is; drives reflectivity and tells tests/scenarios what was hit.
enum class SurfaceClass : std::uint8_t {
  kRoad = 0,      // the terrain height field
  kSidewalk,      // block slabs (their side faces are the curbs)
  kBuilding,      // building bodies
  kFacadeDetail,  // piers, ledges, balconies, entrance frames
  kWindow,        // glass panes (low reflectivity, often transmit to the room behind)
  kPole,
  kTreeTrunk,
  kTreeCrown,
  kParkedCar,
  kWall,             // walls, fences, hoardings
  kStreetFurniture,  // benches, kiosks, fountain in the plaza
  kMovingCar,        // moving actors: never in the world's static primitives
  kPedestrian,
  kNoise,      // spurious points of a corrupted map region (not a surface)
  kHedge,      // permeable boxes along lot fronts
  kShrub,      // small permeable ellipsoids
  kGrass,      // a thin permeable layer over verges and lawns
  kContainer,  // shipping containers in industrial yards
};
constexpr int kSurfaceClassCount = 18;
const char* surface_class_name(SurfaceClass c);
// Foliage: tree crowns, hedges, shrubs, grass (permeable, swaying in the wind).
bool is_vegetation(SurfaceClass c);

enum class PrimitiveShape : std::uint8_t {
  kBox = 0,    // oriented about z by yaw_rad; centre + half extents
  kCylinder,   // vertical axis; centre.xy, z from centre.z - half.z to centre.z + half.z, radius = half.x
  kEllipsoid,  // semi-axes = half (x, y in the yawed frame, z vertical)
};

// One solid of the scene. `id` is unique within a world and stable across
// scenario edits (a removed primitive's id is never reused).
struct Primitive {
  std::uint32_t id = 0;
  PrimitiveShape shape = PrimitiveShape::kBox;
  SurfaceClass surface = SurfaceClass::kBuilding;
  Eigen::Vector3d center_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d half_extent_m = Eigen::Vector3d::Ones();
  double yaw_rad = 0.0;       // rotation about z (box, ellipsoid)
  float reflectivity = 0.3f;  // Lambertian albedo in [0, 1]; for foliage the mean over its returns
  // Permeable volume (foliage) when > 0, box or ellipsoid only: a ray that
  // enters returns from depth d inside with P(no return before d) =
  // exp(-extinction_per_m * d) (Beer-Lambert), else passes through. 0 = solid.
  float extinction_per_m = 0.0f;
  // Solid surfaces only: chance that a ray crosses it without a return
  // (glass), drawn per ray. 0 = opaque.
  float transmittance = 0.0f;
  bool is_permeable() const { return extinction_per_m > 0.0f; }
};

// Axis-aligned bounds in the map frame (xy and z).
struct Aabb {
  Eigen::Vector3d min_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d max_m = Eigen::Vector3d::Zero();
};
Aabb primitive_bounds(const Primitive& p);

// An oriented rectangle on the ground with a z range: scenario regions, blocks.
struct OrientedBox2d {
  Eigen::Vector2d center_m = Eigen::Vector2d::Zero();
  Eigen::Vector2d half_extent_m = Eigen::Vector2d::Ones();
  double yaw_rad = 0.0;
  double z_min_m = -1e9;
  double z_max_m = 1e9;
  bool contains(const Eigen::Vector3d& p_m) const;
  bool contains_xy(const Eigen::Vector2d& p_m) const;
  std::vector<Eigen::Vector2d> corners() const;  // counter-clockwise
};

// A point of the delivery loop. The loop is closed: the last waypoint
// connects back to the first. Waypoints are about `route_spacing_m` apart,
// corners are rounded with `route_corner_radius_m`.
struct RouteWaypoint {
  Eigen::Vector2d position_m = Eigen::Vector2d::Zero();
  double stop_duration_s = 0.0;  // > 0: the robot stops here (crossing, delivery)
  double speed_limit_mps = 0.0;  // advisory (lower in turns, near the plaza); 0 = none
};

// A named place along the route, for tests and the dataset's description.
struct RouteFeature {
  std::string kind;    // "plaza", "uniform_street", "parking_lot"
  OrientedBox2d area;  // its footprint
};

// What stands on the blocks (the streets and the loop are the same in every style):
//  - urban: dense facades along the block edges, gaps with walls or hedges, street trees;
//  - suburban: detached houses set back behind front gardens (lawn, hedge, a
//    tree, shrubs), driveways with cars;
//  - campus: a few large buildings far from the street, open lawns with many
//    trees and shrubs;
//  - industrial: large sheds behind yards with containers and chain-link
//    fences, few trees.
enum class WorldStyle : std::uint8_t { kUrban = 0, kSuburban, kCampus, kIndustrial };
const char* world_style_name(WorldStyle style);
// kInvalidArgument for a name other than urban, suburban, campus, industrial.
Result<WorldStyle> parse_world_style(const std::string& name);

struct WorldConfig {
  WorldStyle style = WorldStyle::kUrban;  // world_config_for_style gives the others' settings
  std::uint64_t seed = 1;                 // --world-seed; independent of the run seed
  double loop_length_m = 1000.0;          // target length of the delivery loop
  int loop_blocks_x = 3;                  // blocks inside the loop along x (east)
  int loop_blocks_y = 2;                  // ... along y; block pitch follows from loop_length_m
  int margin_blocks = 1;                  // rings of blocks outside the loop
  double road_width_m = 12.0;             // curb to curb
  double sidewalk_width_m = 3.5;          // curb to building line
  double curb_height_m = 0.12;
  double building_height_min_m = 6.0;
  double building_height_max_m = 32.0;
  double building_depth_min_m = 12.0;
  double building_depth_max_m = 22.0;
  double lot_width_min_m = 8.0;
  double lot_width_max_m = 28.0;
  double floor_height_m = 3.2;
  double gap_probability = 0.15;      // chance of a gap (with wall/fence) between lots
  double balcony_probability = 0.35;  // per building, then per bay and floor
  double pole_spacing_m = 25.0;
  double tree_spacing_m = 14.0;
  double tree_probability = 0.6;
  double parked_car_probability = 0.45;  // per parking slot along free curbs
  double terrain_amplitude_m = 0.04;     // road height field, per harmonic sum
  double terrain_wavelength_min_m = 40.0;
  double terrain_wavelength_max_m = 160.0;
  double route_offset_from_curb_m = 2.0;
  double route_spacing_m = 1.0;
  double route_corner_radius_m = 5.0;
  bool with_plaza = true;
  bool with_uniform_street = true;
  int uniform_street_blocks = 2;  // length of the uniform street, in blocks
  // Vegetation (permeable, Primitive::extinction_per_m) and glass. Drawn from
  // a stream of their own, so the layout above does not depend on them.
  double crown_extinction_min_per_m = 1.0;  // tree crowns
  double crown_extinction_max_per_m = 3.0;
  double hedge_probability = 0.4;        // an open lot's front is a hedge, not a wall
  double front_hedge_probability = 0.5;  // a hedge before a building set back >= 1.1 m
  double hedge_extinction_min_per_m = 3.0;
  double hedge_extinction_max_per_m = 6.0;
  double grass_verge_probability = 0.3;  // per sidewalk edge: a grass strip along the curb
  double grass_extinction_min_per_m = 15.0;
  double grass_extinction_max_per_m = 30.0;
  double glass_transmittance = 0.6;  // share of rays through a window to the room behind
  double room_depth_min_m = 2.5;     // rooms behind the glass (then the building's core)
  double room_depth_max_m = 5.0;
};

// The settings a style's worlds are built with (building sizes, street trees,
// verges...); kUrban gives the defaults above.
WorldConfig world_config_for_style(WorldStyle style);

// kInvalidArgument for non-finite or inconsistent settings (e.g. a sidewalk
// wider than half a block, a loop too short for its blocks).
Status validate(const WorldConfig& config);

// The smooth road surface: a sum of a few plane waves with seeded directions,
// wavelengths and phases.
struct TerrainModel {
  struct Wave {
    double kx = 0.0, ky = 0.0;  // wave vector (rad/m)
    double phase_rad = 0.0;
    double amplitude_m = 0.0;
  };
  std::vector<Wave> waves;
  double height(double x_m, double y_m) const;
  Eigen::Vector2d gradient(double x_m, double y_m) const;  // (dh/dx, dh/dy)
};

struct World {
  WorldConfig config;
  Aabb bounds;  // everything, including the terrain extent
  TerrainModel terrain;
  std::vector<Primitive> primitives;    // static scene
  std::vector<OrientedBox2d> blocks;    // block slabs' footprints (for placement, sidewalks)
  double block_pitch_m = 0.0;           // street centre line to the next one
  std::vector<RouteWaypoint> route;     // closed loop, counter-clockwise
  double route_length_m = 0.0;          // including the closing segment
  std::vector<RouteFeature> features;   // plaza, uniform street, parking lot
  std::uint32_t next_primitive_id = 0;  // for scenario edits that add primitives

  // Height of the drivable surface under (x, y): the top of a block slab
  // (sidewalk) when inside one, else the road's terrain height.
  double ground_height(double x_m, double y_m) const;
  // Road terrain only (smooth). The route lies on the road, so vehicle poses
  // along it use this; its gradient gives pitch and roll.
  double terrain_height(double x_m, double y_m) const { return terrain.height(x_m, y_m); }
  Eigen::Vector3d terrain_normal(double x_m, double y_m) const;

  // True when (x, y) is on the road, clear by `clearance_m` of every block
  // and of every static primitive reaching below `headroom_m` above the road
  // (tests: the route must be drivable; crowns may overhang higher up).
  bool is_free_road(double x_m, double y_m, double clearance_m, double headroom_m = 2.0) const;

  const Primitive* find_primitive(std::uint32_t id) const;  // nullptr when absent
  std::uint32_t add_primitive(Primitive p);                 // assigns and returns the id
};

// Adds a parked car (body and glazed cabin) standing on the road terrain at
// `xy`, heading `yaw_rad`; returns the new primitives' ids. Used by the
// generator and by scenario changes (moved cars).
std::vector<std::uint32_t> add_parked_car(World& world, const Eigen::Vector2d& xy, double yaw_rad, double length_m,
                                          double width_m, float paint_reflectivity);

// Builds the district. kInvalidArgument when validate() fails.
Result<World> generate_world(const WorldConfig& config);

// Position at arc length s (wrapping) along the closed route, and its
// heading (ENU yaw of the travel direction). Linear between waypoints.
Eigen::Vector2d route_position_at(const World& world, double s_m);
double route_heading_at(const World& world, double s_m);

}  // namespace fleetmap::sim
