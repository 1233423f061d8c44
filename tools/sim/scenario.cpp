#include "tools/sim/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "tools/sim/random.hpp"

namespace fleetmap::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

double wrap_angle(double a) {
  while (a > kPi) a -= 2.0 * kPi;
  while (a < -kPi) a += 2.0 * kPi;
  return a;
}

// Shortest distance between two arc lengths on a closed loop.
double loop_distance(double a, double b, double length) {
  const double d = std::fmod(std::abs(a - b), length);
  return std::min(d, length - d);
}

bool is_straight(const World& w, double s, double half_length) {
  const double h = route_heading_at(w, s);
  for (double ds = -half_length; ds <= half_length; ds += 2.0) {
    if (std::abs(wrap_angle(route_heading_at(w, s + ds) - h)) > 0.05) return false;
  }
  return true;
}

// Frame of the route at arc length s: position, unit along, unit left.
struct RouteFrame {
  Eigen::Vector2d p, along, left;
  double yaw;
};
RouteFrame route_frame(const World& w, double s) {
  RouteFrame f;
  f.p = route_position_at(w, s);
  f.yaw = route_heading_at(w, s);
  f.along = {std::cos(f.yaw), std::sin(f.yaw)};
  f.left = {-f.along.y(), f.along.x()};
  return f;
}

// Local coordinates of a point in an oriented box's frame.
Eigen::Vector2d box_local(const OrientedBox2d& b, const Eigen::Vector2d& p) {
  const double c = std::cos(b.yaw_rad), s = std::sin(b.yaw_rad);
  const Eigen::Vector2d d = p - b.center_m;
  return {c * d.x() + s * d.y(), -s * d.x() + c * d.y()};
}

// The smallest box aligned with `frame` holding all points, plus a margin.
OrientedBox2d box_around(const RouteFrame& frame, const std::vector<Eigen::Vector2d>& pts, double margin) {
  double a0 = 1e18, a1 = -1e18, l0 = 1e18, l1 = -1e18;
  for (const Eigen::Vector2d& q : pts) {
    const Eigen::Vector2d d = q - frame.p;
    a0 = std::min(a0, d.dot(frame.along));
    a1 = std::max(a1, d.dot(frame.along));
    l0 = std::min(l0, d.dot(frame.left));
    l1 = std::max(l1, d.dot(frame.left));
  }
  OrientedBox2d b;
  b.yaw_rad = frame.yaw;
  b.center_m = frame.p + frame.along * (0.5 * (a0 + a1)) + frame.left * (0.5 * (l0 + l1));
  b.half_extent_m = {0.5 * (a1 - a0) + margin, 0.5 * (l1 - l0) + margin};
  return b;
}

bool on_block(const World& w, const Eigen::Vector2d& xy) {
  for (const OrientedBox2d& b : w.blocks)
    if (b.contains_xy(xy)) return true;
  return false;
}

void remove_primitives(World& w, const std::vector<std::uint32_t>& ids) {
  w.primitives.erase(
      std::remove_if(w.primitives.begin(), w.primitives.end(),
                     [&](const Primitive& p) { return std::find(ids.begin(), ids.end(), p.id) != ids.end(); }),
      w.primitives.end());
}

// A construction hoarding on the sidewalk to the robot's right.
void change_add_hoarding(World& w, const ScenarioConfig& cfg, double s, Rng& rng, AffectedRegion& region) {
  const RouteFrame f = route_frame(w, s);
  const double lateral = w.config.route_offset_from_curb_m + 1.5;  // 1.5 m behind the curb
  const Eigen::Vector2d c = f.p - f.left * lateral;
  const double ground = w.ground_height(c.x(), c.y());
  const double length = cfg.change_length_m * rng.uniform(0.6, 0.9);
  const double height = rng.uniform(2.2, 2.6);
  Primitive p;
  p.shape = PrimitiveShape::kBox;
  p.surface = SurfaceClass::kWall;
  p.center_m = {c.x(), c.y(), ground - 0.1 + 0.5 * (height + 0.1)};
  p.half_extent_m = {0.5 * length, 0.06, 0.5 * (height + 0.1)};
  p.yaw_rad = f.yaw;
  p.reflectivity = 0.6f;
  region.added_primitive_ids.push_back(w.add_primitive(p));
  region.area.center_m = c;
  region.area.yaw_rad = f.yaw;
  region.area.half_extent_m = {0.5 * length + 1.0, 1.5};
  region.area.z_min_m = ground - 1.0;
  region.area.z_max_m = ground + height + 1.0;
  region.description = "construction hoarding " + std::to_string(length).substr(0, 4) + " m long on the sidewalk";
}

bool is_building_part(const Primitive& p) {
  return p.surface == SurfaceClass::kBuilding || p.surface == SurfaceClass::kWindow ||
         p.surface == SurfaceClass::kFacadeDetail;
}

// The building nearest the route point (within reach) demolished with its
// facade; trees and poles there instead when no building is near.
void change_remove_structure(World& w, const ScenarioConfig& cfg, double s, AffectedRegion& region) {
  const RouteFrame f = route_frame(w, s);
  const Primitive* best = nullptr;
  double best_d = 1e18;
  for (const Primitive& p : w.primitives) {
    if (p.shape != PrimitiveShape::kBox || p.surface != SurfaceClass::kBuilding) continue;
    // A body of one lot (not a facade part, not the uniform street's long block).
    if (p.half_extent_m.x() < 3.0 || p.half_extent_m.x() > 20.0 || p.half_extent_m.y() < 3.0 ||
        p.half_extent_m.z() < 2.0)
      continue;
    const Eigen::Vector2d d = p.center_m.head<2>() - f.p;
    if (std::abs(d.dot(f.along)) > 0.5 * cfg.change_length_m) continue;
    const double dist = d.norm();
    if (dist < best_d && dist < 40.0) {
      best_d = dist;
      best = &p;
    }
  }
  std::vector<std::uint32_t> removed;
  if (best) {
    // The body's frame: local -y faces the street (bodies are built along block edges).
    OrientedBox2d foot;
    foot.center_m = best->center_m.head<2>();
    foot.yaw_rad = best->yaw_rad;
    foot.half_extent_m = best->half_extent_m.head<2>();
    // The facade stands before the core: the rooms behind the glass, the
    // window reveal, then balconies (up to 1.4 m) and the cornice.
    const double reach = w.config.room_depth_max_m + 0.4 + 2.5;
    for (const Primitive& p : w.primitives) {
      if (!is_building_part(p)) continue;
      const Eigen::Vector2d l = box_local(foot, p.center_m.head<2>());
      if (std::abs(l.x()) <= foot.half_extent_m.x() + 0.01 && l.y() <= foot.half_extent_m.y() + 0.01 &&
          l.y() >= -foot.half_extent_m.y() - reach)
        removed.push_back(p.id);
    }
    region.area = foot;
    region.area.center_m +=
        Eigen::Vector2d(std::sin(foot.yaw_rad), -std::cos(foot.yaw_rad)) * (0.5 * reach);  // street side
    region.area.half_extent_m += Eigen::Vector2d(0.5, 0.5 * reach + 0.5);
    region.area.z_min_m = best->center_m.z() - best->half_extent_m.z() - 0.5;
    region.area.z_max_m = best->center_m.z() + best->half_extent_m.z() + 1.0;
    region.description = "building demolished (" + std::to_string(removed.size()) + " primitives)";
  } else {
    OrientedBox2d area;
    area.center_m = f.p;
    area.yaw_rad = f.yaw;
    area.half_extent_m = {0.5 * cfg.change_length_m, 15.0};
    for (const Primitive& p : w.primitives) {
      if ((p.surface == SurfaceClass::kTreeTrunk || p.surface == SurfaceClass::kTreeCrown ||
           p.surface == SurfaceClass::kPole || p.surface == SurfaceClass::kStreetFurniture) &&
          area.contains_xy(p.center_m.head<2>()))
        removed.push_back(p.id);
    }
    region.area = area;
    region.area.z_min_m = w.bounds.min_m.z();
    region.area.z_max_m = w.bounds.max_m.z();
    region.description =
        "street trees, poles and furniture removed (" + std::to_string(removed.size()) + " primitives)";
  }
  region.removed_primitive_ids = removed;
  remove_primitives(w, removed);
}

// Parked cars along the far curb moved: those there are gone, others parked
// a few metres off (or new ones where the curb was empty).
void change_move_cars(World& w, const ScenarioConfig& cfg, double s, Rng& rng, AffectedRegion& region) {
  const RouteFrame f = route_frame(w, s);
  OrientedBox2d search;
  search.center_m = f.p;
  search.yaw_rad = f.yaw;
  search.half_extent_m = {0.5 * cfg.change_length_m, 15.0};
  std::vector<std::uint32_t> removed;
  std::vector<Eigen::Vector2d> old_positions;
  std::vector<double> old_yaws;
  for (const Primitive& p : w.primitives) {
    if (p.surface != SurfaceClass::kParkedCar || !search.contains_xy(p.center_m.head<2>())) continue;
    // Only cars parked on the road: one on a driveway or in a car park would
    // be "moved" along its heading, across the sidewalk into the lane.
    if (on_block(w, p.center_m.head<2>())) continue;
    removed.push_back(p.id);
    // Bodies are the lower box of each car (cabins sit above 1 m).
    if (p.center_m.z() - w.terrain.height(p.center_m.x(), p.center_m.y()) < 0.9) {
      old_positions.push_back(p.center_m.head<2>());
      old_yaws.push_back(p.yaw_rad);
    }
  }
  remove_primitives(w, removed);
  std::vector<Eigen::Vector2d> new_positions;
  const auto far_curb_car = [&](double along) {
    // On the road, 1.1 m from the far curb (the robot keeps to the near one).
    const double lateral = w.config.road_width_m - w.config.route_offset_from_curb_m - 1.1;
    return Eigen::Vector2d(f.p + f.along * along + f.left * lateral);
  };
  if (old_positions.empty()) {
    for (double a = -0.35 * cfg.change_length_m; a <= 0.35 * cfg.change_length_m; a += 6.0) {
      old_positions.push_back(far_curb_car(a));  // where the "moved" cars now stand
      old_yaws.push_back(f.yaw);
    }
    new_positions = old_positions;
  } else {
    for (std::size_t k = 0; k < old_positions.size(); ++k) {
      const Eigen::Vector2d dir(std::cos(old_yaws[k]), std::sin(old_yaws[k]));
      const Eigen::Vector2d q = old_positions[k] + dir * (rng.bernoulli(0.5) ? 1.0 : -1.0) * rng.uniform(3.0, 7.0);
      bool clear = true;
      for (const Eigen::Vector2d& other : new_positions) clear = clear && (other - q).norm() > 5.5;
      if (clear) new_positions.push_back(q);
    }
  }
  std::vector<std::uint32_t> added;
  for (std::size_t k = 0; k < new_positions.size(); ++k) {
    const double yaw = k < old_yaws.size() ? old_yaws[k] : f.yaw;
    const auto ids = add_parked_car(w, new_positions[k], yaw, rng.uniform(4.0, 4.9), rng.uniform(1.7, 1.9),
                                    static_cast<float>(rng.uniform(0.15, 0.7)));
    added.insert(added.end(), ids.begin(), ids.end());
  }
  std::vector<Eigen::Vector2d> all = new_positions;
  all.insert(all.end(), old_positions.begin(), old_positions.end());
  region.area = box_around(f, all, 3.0);
  const double ground = w.terrain.height(f.p.x(), f.p.y());
  region.area.z_min_m = ground - 1.0;
  region.area.z_max_m = ground + 3.0;
  region.removed_primitive_ids = removed;
  region.added_primitive_ids = added;
  region.description = std::to_string(removed.size() / 2) + " parked cars gone, " + std::to_string(added.size() / 2) +
                       " parked elsewhere";
}

// Foliage near the route point changed: the hedges there grew (thicker and
// taller), else the tree crowns lost their leaves, else (no foliage near) a
// hedge was planted on the sidewalk to the robot's right. Changed primitives
// are replaced by new ones (new ids), as every edit does.
void change_vegetation(World& w, const ScenarioConfig& cfg, double s, Rng& rng, AffectedRegion& region) {
  const RouteFrame f = route_frame(w, s);
  OrientedBox2d search;
  search.center_m = f.p;
  search.yaw_rad = f.yaw;
  search.half_extent_m = {0.5 * cfg.change_length_m, 15.0};
  std::vector<Primitive> hedges, crowns;
  for (const Primitive& p : w.primitives) {
    if (!search.contains_xy(p.center_m.head<2>())) continue;
    if (p.surface == SurfaceClass::kHedge) hedges.push_back(p);
    if (p.surface == SurfaceClass::kTreeCrown) crowns.push_back(p);
  }
  const bool grow = !hedges.empty() && (crowns.empty() || rng.bernoulli(0.5));
  std::vector<Primitive> changed = grow ? hedges : crowns;
  std::vector<std::uint32_t> removed;
  for (Primitive& p : changed) {
    removed.push_back(p.id);
    if (grow) {
      const double thicker = rng.uniform(0.3, 0.6), taller = rng.uniform(0.3, 0.6);
      p.half_extent_m.y() += 0.5 * thicker;
      p.half_extent_m.z() += 0.5 * taller;
      p.center_m.z() += 0.5 * taller;
    } else {
      p.extinction_per_m *= static_cast<float>(cfg.leafless_extinction_factor);
    }
  }
  remove_primitives(w, removed);
  if (changed.empty()) {
    const double lateral = w.config.route_offset_from_curb_m + 1.8;  // 1.8 m behind the curb
    const Eigen::Vector2d c = f.p - f.left * lateral;
    const double ground = w.ground_height(c.x(), c.y());
    const double length = cfg.change_length_m * rng.uniform(0.5, 0.8), height = rng.uniform(1.0, 1.6);
    Primitive p;
    p.shape = PrimitiveShape::kBox;
    p.surface = SurfaceClass::kHedge;
    p.center_m = {c.x(), c.y(), ground - 0.05 + 0.5 * (height + 0.05)};
    p.half_extent_m = {0.5 * length, 0.4, 0.5 * (height + 0.05)};
    p.yaw_rad = f.yaw;
    p.reflectivity = 0.3f;
    p.extinction_per_m =
        static_cast<float>(rng.uniform(w.config.hedge_extinction_min_per_m, w.config.hedge_extinction_max_per_m));
    changed.push_back(p);
  }
  std::vector<Eigen::Vector2d> extent;
  double z_min = 1e18, z_max = -1e18;
  for (Primitive& p : changed) {
    const Aabb a = primitive_bounds(p);
    extent.push_back(a.min_m.head<2>());
    extent.push_back(a.max_m.head<2>());
    extent.push_back({a.min_m.x(), a.max_m.y()});
    extent.push_back({a.max_m.x(), a.min_m.y()});
    z_min = std::min(z_min, a.min_m.z());
    z_max = std::max(z_max, a.max_m.z());
    region.added_primitive_ids.push_back(w.add_primitive(p));
  }
  region.area = box_around(f, extent, 1.0);
  region.area.z_min_m = z_min - 0.5;
  region.area.z_max_m = z_max + 0.5;
  region.removed_primitive_ids = removed;
  region.description = removed.empty() ? "hedge planted on the sidewalk"
                       : grow          ? std::to_string(removed.size()) + " hedge(s) grew thicker and taller"
                                       : std::to_string(removed.size()) + " tree crown(s) lost their leaves";
}

}  // namespace

const char* region_kind_name(RegionKind kind) {
  switch (kind) {
    case RegionKind::kCorruptRemoved: return "corrupt_removed";
    case RegionKind::kCorruptNoise: return "corrupt_noise";
    case RegionKind::kChangeAdded: return "change_added";
    case RegionKind::kChangeRemoved: return "change_removed";
    case RegionKind::kChangeMoved: return "change_moved";
    case RegionKind::kChangeVegetation: return "vegetation";
  }
  return "unknown";
}

Result<Scenario> make_scenario(const World& surveyed, const ScenarioConfig& cfg) {
  if (cfg.corrupt_count < 0 || cfg.change_count < 0 || cfg.corrupt_count > 100 || cfg.change_count > 100 ||
      cfg.vegetation_change_count < 0 || cfg.vegetation_change_count > 100)
    return InvalidArgument("scenario: corrupt, change and vegetation change counts must be in [0, 100]");
  if (!(cfg.leafless_extinction_factor > 0.0 && cfg.leafless_extinction_factor <= 1.0))
    return InvalidArgument("scenario: leafless_extinction_factor must be in (0, 1]");
  if (!(cfg.corrupt_length_m > 0.0 && cfg.corrupt_width_m > 0.0 && cfg.change_length_m > 0.0))
    return InvalidArgument("scenario: region sizes must be > 0");
  if (!(cfg.corrupt_noise_std_m >= 0.0 && cfg.corrupt_spurious_per_m3 >= 0.0 && cfg.corrupt_spurious_per_m3 < 100.0))
    return InvalidArgument("scenario: corrupt noise settings out of range");
  if (!(cfg.start_clearance_m >= 0.0 && cfg.min_gap_m >= 0.0)) return InvalidArgument("scenario: negative spacing");
  const double length = surveyed.route_length_m;
  if (surveyed.route.size() < 3 || !(length > 0.0)) return InvalidArgument("scenario: the world has no route");
  const bool in_stretch = !cfg.stretch.empty();
  if (in_stretch && !(cfg.stretch.from_m >= 0.0 && cfg.stretch.to_m <= length))
    return InvalidArgument("scenario: the placement stretch " + std::to_string(cfg.stretch.from_m) + " - " +
                           std::to_string(cfg.stretch.to_m) + " m is not within the " + std::to_string(length) +
                           " m route");

  Scenario sc;
  sc.current_world = surveyed;
  Rng rng(derive_seed(cfg.seed, 0x7363656e6172696fULL));  // "scenario"

  // Arc lengths for all regions, far from the start and from each other.
  struct Slot {
    double s;
    double half;
  };
  std::vector<Slot> slots;
  // Rejection sampling of one centre in [lo, hi): straight enough (changes are
  // laid along the street) and min_gap_m clear of the slots taken.
  auto draw_slot = [&](Rng& draw, double lo, double hi, double half, bool straight, int attempts) -> bool {
    for (int attempt = 0; attempt < attempts; ++attempt) {
      const double s = draw.uniform(lo, hi);
      bool ok = !straight || is_straight(sc.current_world, s, half);
      for (const Slot& o : slots) ok = ok && loop_distance(s, o.s, length) >= o.half + half + cfg.min_gap_m;
      if (ok) {
        slots.push_back({s, half});
        return true;
      }
    }
    return false;
  };
  const std::string cannot_place =
      "scenario: cannot place " + std::to_string(cfg.corrupt_count + cfg.change_count + cfg.vegetation_change_count) +
      " regions " + std::to_string(cfg.min_gap_m) + " m apart " +
      (in_stretch
           ? "within route metres " + std::to_string(cfg.stretch.from_m) + " - " + std::to_string(cfg.stretch.to_m)
           : "on a " + std::to_string(length) + " m route");

  // Within a stretch the regions are planned together, before anything else
  // draws: a stretch may be only a little longer than the regions and their
  // gaps, where drawing one region at a time can leave no room for the last,
  // so a failed plan starts over. Its own stream: the scenario's other draws
  // (hoarding sizes, moved cars) stay the same whatever the plan took.
  std::vector<double> planned;
  if (in_stretch) {
    std::vector<std::pair<double, bool>> wanted;  // half length, needs a straight street
    for (int k = 0; k < cfg.corrupt_count; ++k) wanted.emplace_back(0.5 * cfg.corrupt_length_m, false);
    for (int k = 0; k < cfg.change_count; ++k) wanted.emplace_back(0.5 * cfg.change_length_m, true);
    for (int k = 0; k < cfg.vegetation_change_count; ++k) wanted.emplace_back(0.5 * cfg.change_length_m, true);
    Rng plan(derive_seed(cfg.seed, 0x73747265746368ULL));  // "stretch"
    for (int restart = 0; restart < 500 && planned.size() < wanted.size(); ++restart) {
      slots.clear();
      planned.clear();
      for (const auto& [half, straight] : wanted) {
        const double lo = cfg.stretch.from_m + half, hi = cfg.stretch.to_m - half;
        if (!(hi >= lo))
          return InvalidArgument("scenario: a region " + std::to_string(2.0 * half) +
                                 " m long does not fit in the placement stretch");
        if (!draw_slot(plan, lo, hi, half, straight, 200)) break;
        planned.push_back(slots.back().s);
      }
    }
    if (planned.size() < wanted.size()) return InvalidArgument(cannot_place);
  }
  std::size_t next_planned = 0;
  auto place = [&](double half, bool straight) -> Result<double> {
    if (in_stretch) return planned[next_planned++];
    // The whole loop away from the start. These expressions and this draw
    // sequence must stay exactly as they are: the shared datasets' regions
    // depend on them (tests/sim/scenario_placement_test.cpp).
    if (draw_slot(rng, cfg.start_clearance_m + half, length - 0.5 * cfg.start_clearance_m - half, half, straight, 2000))
      return slots.back().s;
    return InvalidArgument(cannot_place);
  };

  std::uint32_t next_region = 1;
  const double z_lo = surveyed.bounds.min_m.z() - 1.0, z_hi = surveyed.bounds.max_m.z() + 1.0;
  for (int k = 0; k < cfg.corrupt_count; ++k) {
    FLEETMAP_ASSIGN_OR_RETURN(const double s, place(0.5 * cfg.corrupt_length_m, false));
    const RouteFrame f = route_frame(surveyed, s);
    AffectedRegion r;
    r.id = next_region++;
    r.kind = k % 2 == 0 ? RegionKind::kCorruptRemoved : RegionKind::kCorruptNoise;
    r.route_s_m = s;
    r.area.center_m = f.p;
    r.area.yaw_rad = f.yaw;
    r.area.half_extent_m = {0.5 * cfg.corrupt_length_m, 0.5 * cfg.corrupt_width_m};
    r.area.z_min_m = z_lo;
    r.area.z_max_m = z_hi;
    r.description =
        r.kind == RegionKind::kCorruptRemoved ? "map points removed" : "map points displaced, spurious points added";
    sc.corruptions.push_back(r);
  }
  for (int k = 0; k < cfg.change_count; ++k) {
    FLEETMAP_ASSIGN_OR_RETURN(const double s, place(0.5 * cfg.change_length_m, true));
    AffectedRegion r;
    r.id = next_region++;
    r.route_s_m = s;
    switch (k % 3) {
      case 0:
        r.kind = RegionKind::kChangeAdded;
        change_add_hoarding(sc.current_world, cfg, s, rng, r);
        break;
      case 1:
        r.kind = RegionKind::kChangeRemoved;
        change_remove_structure(sc.current_world, cfg, s, r);
        break;
      default:
        r.kind = RegionKind::kChangeMoved;
        change_move_cars(sc.current_world, cfg, s, rng, r);
        break;
    }
    sc.changes.push_back(r);
  }
  // After every other region: their draws stay as they were without these.
  for (int k = 0; k < cfg.vegetation_change_count; ++k) {
    FLEETMAP_ASSIGN_OR_RETURN(const double s, place(0.5 * cfg.change_length_m, true));
    AffectedRegion r;
    r.id = next_region++;
    r.route_s_m = s;
    r.kind = RegionKind::kChangeVegetation;
    change_vegetation(sc.current_world, cfg, s, rng, r);
    sc.vegetation_changes.push_back(r);
  }
  if (cfg.moving_actors) sc.actors = generate_actors(sc.current_world, cfg.actors, derive_seed(cfg.seed, 0x616374ULL));
  return sc;
}

MapCorruptor::MapCorruptor(std::vector<AffectedRegion> corruptions, const ScenarioConfig& config)
    : regions_(std::move(corruptions)), config_(config) {}

void MapCorruptor::apply(std::vector<MapPoint>& chunk) const {
  if (regions_.empty()) return;
  const std::uint64_t seed = derive_seed(config_.seed, 0x636f7272757074ULL);  // "corrupt"
  std::size_t kept = 0;
  for (std::size_t k = 0; k < chunk.size(); ++k) {
    MapPoint p = chunk[k];
    bool drop = false;
    for (const AffectedRegion& r : regions_) {
      if (!r.area.contains({p.x_m, p.y_m, p.z_m})) continue;
      if (r.kind == RegionKind::kCorruptRemoved) {
        drop = true;
      } else if (r.kind == RegionKind::kCorruptNoise) {
        // Keyed on the point's own quantised position: chunking cannot change it.
        const auto qx = static_cast<std::uint64_t>(std::llround(p.x_m * 1e4));
        const auto qy = static_cast<std::uint64_t>(std::llround(p.y_m * 1e4));
        const auto qz = static_cast<std::uint64_t>(std::llround(p.z_m * 1e4));
        const std::uint64_t key = mix64(qx ^ mix64(qy ^ mix64(qz)));
        p.x_m += config_.corrupt_noise_std_m * hash_gaussian(seed, key * 3 + 0);
        p.y_m += config_.corrupt_noise_std_m * hash_gaussian(seed, key * 3 + 1);
        p.z_m += config_.corrupt_noise_std_m * hash_gaussian(seed, key * 3 + 2);
      }
      break;
    }
    if (!drop) chunk[kept++] = p;
  }
  chunk.resize(kept);
}

std::vector<MapPoint> MapCorruptor::spurious_points() const {
  std::vector<MapPoint> out;
  Rng rng(derive_seed(config_.seed, 0x7370757269ULL));  // "spuri"
  for (const AffectedRegion& r : regions_) {
    if (r.kind != RegionKind::kCorruptNoise) continue;
    const double height = 8.0;  // the scanned band above the ground
    const double volume = 4.0 * r.area.half_extent_m.x() * r.area.half_extent_m.y() * height;
    const auto n = static_cast<std::size_t>(volume * config_.corrupt_spurious_per_m3);
    const double c = std::cos(r.area.yaw_rad), s = std::sin(r.area.yaw_rad);
    for (std::size_t k = 0; k < n; ++k) {
      const double u = rng.uniform(-r.area.half_extent_m.x(), r.area.half_extent_m.x());
      const double v = rng.uniform(-r.area.half_extent_m.y(), r.area.half_extent_m.y());
      MapPoint p;
      p.x_m = r.area.center_m.x() + c * u - s * v;
      p.y_m = r.area.center_m.y() + s * u + c * v;
      p.z_m = rng.uniform(-0.2, height);
      p.intensity = static_cast<float>(rng.uniform(0.0, 120.0));
      p.surface = SurfaceClass::kNoise;
      out.push_back(p);
    }
  }
  return out;
}

MapPointSink MapCorruptor::wrap(MapPointSink sink) const {
  // The spurious points go out with the first chunk.
  auto pending = std::make_shared<std::vector<MapPoint>>(spurious_points());
  return [this, sink = std::move(sink), pending](const std::vector<MapPoint>& chunk) -> Status {
    std::vector<MapPoint> copy = chunk;
    apply(copy);
    if (!pending->empty()) {
      copy.insert(copy.end(), pending->begin(), pending->end());
      pending->clear();
    }
    return sink(copy);
  };
}

nlohmann::json scenario_truth_to_json(const Scenario& sc) {
  auto region_json = [](const AffectedRegion& r) {
    nlohmann::json corners = nlohmann::json::array();
    for (const Eigen::Vector2d& c : r.area.corners()) corners.push_back({c.x(), c.y()});
    return nlohmann::json{{"id", r.id},
                          {"kind", region_kind_name(r.kind)},
                          {"center_m", {r.area.center_m.x(), r.area.center_m.y()}},
                          {"half_extent_m", {r.area.half_extent_m.x(), r.area.half_extent_m.y()}},
                          {"yaw_rad", r.area.yaw_rad},
                          {"z_min_m", r.area.z_min_m},
                          {"z_max_m", r.area.z_max_m},
                          {"corners_m", corners},
                          {"route_s_m", r.route_s_m},
                          {"added_primitive_ids", r.added_primitive_ids},
                          {"removed_primitive_ids", r.removed_primitive_ids},
                          {"description", r.description}};
  };
  nlohmann::json j;
  j["corruptions"] = nlohmann::json::array();
  for (const AffectedRegion& r : sc.corruptions) j["corruptions"].push_back(region_json(r));
  j["changes"] = nlohmann::json::array();
  for (const AffectedRegion& r : sc.changes) j["changes"].push_back(region_json(r));
  // Only when asked for: the truth of runs without them keeps its bytes.
  if (!sc.vegetation_changes.empty()) {
    j["vegetation_changes"] = nlohmann::json::array();
    for (const AffectedRegion& r : sc.vegetation_changes) j["vegetation_changes"].push_back(region_json(r));
  }
  int cars = 0, pedestrians = 0;
  for (const MovingActor& a : sc.actors) (a.surface == SurfaceClass::kPedestrian ? pedestrians : cars)++;
  j["moving_actors"] = {{"cars", cars}, {"pedestrians", pedestrians}};
  return j;
}

}  // namespace fleetmap::sim
