// The suburban, campus and industrial styles' blocks of the simulated
// district (tools/sim/city_blocks.hpp, docs/simulator.md).
#include <algorithm>
#include <cmath>
#include <limits>

#include "tools/sim/city_blocks.hpp"

namespace fleetmap::sim::blocks {
namespace {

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

}  // namespace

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

}  // namespace fleetmap::sim::blocks
