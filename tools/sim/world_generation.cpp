// generate_world (tools/sim/world.hpp): the district's terrain, streets,
// blocks and route from a WorldConfig, after validate() accepted it.
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "tools/sim/city_blocks.hpp"
#include "tools/sim/random.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim {
namespace {

using namespace blocks;  // NOLINT(google-build-using-namespace): the district's own builders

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

}  // namespace fleetmap::sim
