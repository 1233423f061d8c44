// Urban blocks of the simulated district: facades along the street, street
// furniture, plazas and parking lots (tools/sim/city_blocks.hpp).
#include <algorithm>
#include <cmath>
#include <limits>

#include "tools/sim/city_blocks.hpp"

namespace fleetmap::sim::blocks {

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

}  // namespace fleetmap::sim::blocks
