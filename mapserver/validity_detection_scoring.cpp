#include "mapserver/validity_detection_scoring.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

namespace fleetmap {
namespace {

using Polygon = std::vector<Eigen::Vector2d>;

double cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

// One Sutherland–Hodgman pass: keep the side of the line where `inside` holds.
template <typename Inside, typename Cut>
Polygon clip_pass(const Polygon& in, Inside inside, Cut cut) {
  Polygon out;
  if (in.empty()) return out;
  out.reserve(in.size() + 2);
  for (std::size_t i = 0; i < in.size(); ++i) {
    const Eigen::Vector2d& a = in[i];
    const Eigen::Vector2d& b = in[(i + 1) % in.size()];
    const bool ia = inside(a), ib = inside(b);
    if (ia) out.push_back(a);
    if (ia != ib) out.push_back(cut(a, b));
  }
  return out;
}

double segment_distance(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

bool read_stamp(const std::string& detail_json, const char* field, double& out) {
  if (detail_json.empty()) return false;
  const nlohmann::json j = nlohmann::json::parse(detail_json, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return false;
  const auto it = j.find(field);
  if (it == j.end() || !it->is_number()) return false;
  out = it->get<double>();
  return std::isfinite(out);
}

std::optional<double> median(std::vector<double> v) {
  if (v.empty()) return std::nullopt;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

const char* to_string(TruthClass c) {
  switch (c) {
    case TruthClass::kBroken: return "broken";
    case TruthClass::kBorderline: return "borderline";
    case TruthClass::kUnseen: return "unseen";
    case TruthClass::kUnchanged: return "unchanged";
    case TruthClass::kUnsighted: return "unsighted";
  }
  return "?";
}

Status DetectionTruthSettings::validate() const {
  if (!std::isfinite(seen_range_m) || seen_range_m < 0.0) return InvalidArgument("seen_range_m must be >= 0");
  for (const double f : {min_tile_fraction, min_region_fraction}) {
    if (!std::isfinite(f) || f <= 0.0 || f > 1.0) return InvalidArgument("overlap fractions must lie in (0, 1]");
  }
  if (!std::isfinite(change_resolution_m) || change_resolution_m < 0.01 || !std::isfinite(sight_range_m) ||
      sight_range_m <= 0.0 || min_sight_returns == 0 || min_change_returns == 0 || !std::isfinite(spill_margin_m) ||
      spill_margin_m < 0.0) {
    return InvalidArgument(
        "change_resolution_m >= 0.01, sight_range_m > 0, min_sight_returns and min_change_returns >= 1, "
        "spill_margin_m >= 0");
  }
  return Status::Ok();
}

Result<std::vector<TruthRegion>> parse_truth_regions(const std::string& regions_json) {
  const nlohmann::json j = nlohmann::json::parse(regions_json, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) return InvalidArgument("regions.json is not a JSON object");
  std::vector<TruthRegion> out;
  for (const char* set : {"corruptions", "changes"}) {
    const auto list = j.find(set);
    if (list == j.end()) continue;
    if (!list->is_array()) return InvalidArgument(std::string("regions.json '") + set + "' must be an array");
    for (std::size_t i = 0; i < list->size(); ++i) {
      const nlohmann::json& r = (*list)[i];
      const std::string where = std::string(set) + "[" + std::to_string(i) + "]";
      const auto corners = r.find("corners_m");
      if (!r.is_object() || corners == r.end() || !corners->is_array() || corners->size() != 4) {
        return InvalidArgument("regions.json " + where + " needs 4 'corners_m'");
      }
      TruthRegion region;
      region.set = set;
      if (const auto kind = r.find("kind"); kind != r.end() && kind->is_string()) {
        region.kind = kind->get_ref<const std::string&>();
      }
      region.id = r.value("id", static_cast<int>(i));
      for (std::size_t c = 0; c < 4; ++c) {
        const nlohmann::json& xy = (*corners)[c];
        if (!xy.is_array() || xy.size() != 2 || !xy[0].is_number() || !xy[1].is_number()) {
          return InvalidArgument("regions.json " + where + " corner " + std::to_string(c) + " must be [x, y]");
        }
        region.corners_m[c] = {xy[0].get<double>(), xy[1].get<double>()};
        if (!region.corners_m[c].allFinite())
          return InvalidArgument("regions.json " + where + " has a non-finite corner");
      }
      out.push_back(std::move(region));
    }
  }
  return out;
}

Polygon clip_convex_to_box(const Polygon& polygon, const Box2d& box) {
  Polygon p = polygon;
  // Make it counter-clockwise so that "inside" is consistent (not needed by
  // the axis-aligned passes, but keeps the output's orientation defined).
  if (polygon_area(p) < 0.0) std::reverse(p.begin(), p.end());
  auto at_x = [](const Eigen::Vector2d& a, const Eigen::Vector2d& b, double x) {
    const double t = (x - a.x()) / (b.x() - a.x());
    return Eigen::Vector2d(x, a.y() + t * (b.y() - a.y()));
  };
  auto at_y = [](const Eigen::Vector2d& a, const Eigen::Vector2d& b, double y) {
    const double t = (y - a.y()) / (b.y() - a.y());
    return Eigen::Vector2d(a.x() + t * (b.x() - a.x()), y);
  };
  p = clip_pass(
      p, [&](const Eigen::Vector2d& v) { return v.x() >= box.min_x; },
      [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return at_x(a, b, box.min_x); });
  p = clip_pass(
      p, [&](const Eigen::Vector2d& v) { return v.x() <= box.max_x; },
      [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return at_x(a, b, box.max_x); });
  p = clip_pass(
      p, [&](const Eigen::Vector2d& v) { return v.y() >= box.min_y; },
      [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return at_y(a, b, box.min_y); });
  p = clip_pass(
      p, [&](const Eigen::Vector2d& v) { return v.y() <= box.max_y; },
      [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return at_y(a, b, box.max_y); });
  return p;
}

double polygon_area(const Polygon& polygon) {  // signed: > 0 counter-clockwise
  double twice = 0.0;
  for (std::size_t i = 0; i < polygon.size(); ++i) twice += cross(polygon[i], polygon[(i + 1) % polygon.size()]);
  return 0.5 * twice;
}

double distance_to_polygon(const Eigen::Vector2d& p, const Polygon& polygon) {
  if (polygon.empty()) return std::numeric_limits<double>::infinity();
  // Inside a convex polygon: on the same side of every edge.
  bool pos = false, neg = false;
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < polygon.size(); ++i) {
    const Eigen::Vector2d& a = polygon[i];
    const Eigen::Vector2d& b = polygon[(i + 1) % polygon.size()];
    const double side = cross(b - a, p - a);
    pos = pos || side > 0.0;
    neg = neg || side < 0.0;
    best = std::min(best, segment_distance(p, a, b));
  }
  return (pos && neg) ? best : 0.0;
}

std::uint64_t pack_voxel(const Eigen::Vector3d& p, double resolution_m) {
  const auto q = [&](double c) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(c / resolution_m)) + (1 << 20)) & 0x1fffff;
  };
  return (q(p.x()) << 42) | (q(p.y()) << 21) | q(p.z());
}

std::vector<Eigen::Vector3d> changed_voxel_centres(std::vector<std::uint64_t> a, std::vector<std::uint64_t> b,
                                                   double resolution_m) {
  for (auto* keys : {&a, &b}) {
    std::sort(keys->begin(), keys->end());
    keys->erase(std::unique(keys->begin(), keys->end()), keys->end());
  }
  std::vector<std::uint64_t> only;
  std::set_symmetric_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(only));
  std::vector<Eigen::Vector3d> centres;
  centres.reserve(only.size());
  const auto axis = [&](std::uint64_t k, int shift) {
    return (static_cast<double>(static_cast<std::int64_t>((k >> shift) & 0x1fffff) - (1 << 20)) + 0.5) * resolution_m;
  };
  for (const std::uint64_t k : only) centres.emplace_back(axis(k, 42), axis(k, 21), axis(k, 0));
  return centres;
}

namespace {

// How near the route comes to a tile's part of a box, and when it first
// comes within seen_range_m of it (never: unseen).
struct RouteApproach {
  double min_distance_m = std::numeric_limits<double>::infinity();
  std::optional<double> first_seen_s;
};

RouteApproach approach_of(const std::vector<PathSample>& path, const Polygon& area, double seen_range_m) {
  RouteApproach a;
  for (const PathSample& s : path) {
    const double d = distance_to_polygon({s.x_m, s.y_m}, area);
    a.min_distance_m = std::min(a.min_distance_m, d);
    if (!a.first_seen_s && d <= seen_range_m) a.first_seen_s = s.stamp_s;
  }
  return a;
}

// The box grown by margin_m along its own axes (a rectangle around its
// Minkowski sum with a disc of that radius; corners reach margin_m * sqrt 2).
Polygon grown_box(const std::array<Eigen::Vector2d, 4>& corners, double margin_m) {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& c : corners) centre += 0.25 * c;
  const Eigen::Vector2d u = (corners[1] - corners[0]).normalized();
  const Eigen::Vector2d v = (corners[3] - corners[0]).normalized();
  Polygon out;
  for (const Eigen::Vector2d& c : corners) {
    const Eigen::Vector2d d = c - centre;
    out.push_back(c + margin_m * ((d.dot(u) >= 0.0 ? 1.0 : -1.0) * u + (d.dot(v) >= 0.0 ? 1.0 : -1.0) * v));
  }
  return out;
}

// Rule (d): a corruption's displaced points land outside its box (noise of
// sigma per axis reaches a few sigma), and the map's tiles hold points where
// they lie. A tile no box overlaps (not in `boxed`) whose map differs from
// the world in >= min_changed_voxels voxels within spill_margin_m of a box
// holds that damage too: borderline (a band along its edge), never intact.
Status add_spill_tiles(const TruthRegion& region, const TileGrid& grid, const std::vector<PathSample>& path,
                       const DetectionTruthSettings& settings, const std::vector<Eigen::Vector3d>& changed,
                       const std::set<TileKey>& boxed, std::map<TileKey, TruthTile>& tiles) {
  const Polygon grown = grown_box(region.corners_m, settings.spill_margin_m);
  Box2d bounds{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
               -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  for (const Eigen::Vector2d& c : grown) {
    bounds.min_x = std::min(bounds.min_x, c.x());
    bounds.min_y = std::min(bounds.min_y, c.y());
    bounds.max_x = std::max(bounds.max_x, c.x());
    bounds.max_y = std::max(bounds.max_y, c.y());
  }
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileKey> keys, grid.keys_in_box(bounds, 10000));
  for (const TileKey& key : keys) {
    if (boxed.count(key)) continue;  // judged by rules (a)-(c)
    const Polygon spill = clip_convex_to_box(grown, grid.bounds(key));
    if (spill.size() < 3 || std::fabs(polygon_area(spill)) <= 1e-9) continue;
    std::vector<std::uint64_t> change_keys;
    for (const Eigen::Vector3d& c : changed) {
      if (distance_to_polygon(c.head<2>(), spill) == 0.0) {
        change_keys.push_back(pack_voxel(c, settings.change_resolution_m));
      }
    }
    if (change_keys.size() < settings.min_changed_voxels) continue;
    const auto [min_distance, first_seen] = approach_of(path, spill, settings.seen_range_m);
    const TruthClass cls = first_seen ? TruthClass::kBorderline : TruthClass::kUnseen;
    TruthTile& t = tiles[key];
    const bool fresh = t.regions.empty();
    t.key = key;
    t.regions.push_back(region.set + "/" + std::to_string(region.id) + " " + region.kind + " spill");
    t.overlaps.push_back(spill);
    t.changed_voxels = std::max(t.changed_voxels.value_or(0), static_cast<std::uint64_t>(change_keys.size()));
    t.changed_keys.insert(t.changed_keys.end(), change_keys.begin(), change_keys.end());
    if (fresh || t.truth == TruthClass::kUnseen) t.truth = cls;  // borderline beats unseen
    t.min_distance_m = fresh ? min_distance : std::min(t.min_distance_m, min_distance);
    if (first_seen && (!t.first_seen_s || *first_seen < *t.first_seen_s)) t.first_seen_s = first_seen;
  }
  return Status::Ok();
}

}  // namespace

Result<std::vector<TruthTile>> classify_truth_tiles(const std::vector<TruthRegion>& regions, const TileGrid& grid,
                                                    const std::vector<PathSample>& path,
                                                    const DetectionTruthSettings& settings,
                                                    const std::vector<Eigen::Vector3d>* changed) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  const double tile_area = grid.tile_size_m() * grid.tile_size_m();
  std::map<TileKey, TruthTile> tiles;
  for (const TruthRegion& region : regions) {
    const Polygon box_polygon(region.corners_m.begin(), region.corners_m.end());
    const double region_area = std::fabs(polygon_area(box_polygon));
    Box2d bounds{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                 -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
    for (const Eigen::Vector2d& c : region.corners_m) {
      bounds.min_x = std::min(bounds.min_x, c.x());
      bounds.min_y = std::min(bounds.min_y, c.y());
      bounds.max_x = std::max(bounds.max_x, c.x());
      bounds.max_y = std::max(bounds.max_y, c.y());
    }
    FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileKey> keys, grid.keys_in_box(bounds, 10000));
    const double needed = std::min(settings.min_tile_fraction * tile_area, settings.min_region_fraction * region_area);
    for (const TileKey& key : keys) {
      const Polygon overlap = clip_convex_to_box(box_polygon, grid.bounds(key));
      const double area = std::fabs(polygon_area(overlap));
      if (overlap.size() < 3 || area <= 1e-9) continue;
      const auto [min_distance, first_seen] = approach_of(path, overlap, settings.seen_range_m);
      std::optional<std::uint64_t> changes;
      std::vector<std::uint64_t> change_keys;
      if (changed) {
        for (const Eigen::Vector3d& c : *changed) {
          if (distance_to_polygon(c.head<2>(), overlap) == 0.0) {
            change_keys.push_back(pack_voxel(c, settings.change_resolution_m));
          }
        }
        changes = change_keys.size();
      }
      const TruthClass cls = !first_seen                                         ? TruthClass::kUnseen
                             : area < needed                                     ? TruthClass::kBorderline
                             : changes && *changes < settings.min_changed_voxels ? TruthClass::kUnchanged
                                                                                 : TruthClass::kBroken;
      TruthTile& t = tiles[key];
      const bool fresh = t.regions.empty();
      t.key = key;
      t.regions.push_back(region.set + "/" + std::to_string(region.id) + " " + region.kind);
      t.overlaps.push_back(overlap);
      if (changes) t.changed_voxels = std::max(t.changed_voxels.value_or(0), *changes);
      t.changed_keys.insert(t.changed_keys.end(), change_keys.begin(), change_keys.end());
      // A tile broken by any one region is broken; else borderline beats unchanged beats unseen.
      auto rank = [](TruthClass c) {
        return c == TruthClass::kBroken ? 3 : c == TruthClass::kBorderline ? 2 : c == TruthClass::kUnchanged ? 1 : 0;
      };
      if (fresh || rank(cls) > rank(t.truth)) t.truth = cls;
      t.overlap_m2 = std::max(t.overlap_m2, area);
      t.min_distance_m = fresh ? min_distance : std::min(t.min_distance_m, min_distance);
      if (first_seen && (!t.first_seen_s || *first_seen < *t.first_seen_s)) t.first_seen_s = first_seen;
    }
  }
  if (changed && settings.spill_margin_m > 0.0) {
    std::set<TileKey> boxed;
    for (const auto& [key, t] : tiles) boxed.insert(key);
    for (const TruthRegion& region : regions) {
      FLEETMAP_RETURN_IF_ERROR(add_spill_tiles(region, grid, path, settings, *changed, boxed, tiles));
    }
  }
  std::vector<TruthTile> out;
  out.reserve(tiles.size());
  for (auto& [key, t] : tiles) {
    std::sort(t.changed_keys.begin(), t.changed_keys.end());
    t.changed_keys.erase(std::unique(t.changed_keys.begin(), t.changed_keys.end()), t.changed_keys.end());
    out.push_back(std::move(t));
  }
  return out;
}

void record_sightings(std::vector<TruthTile>& tiles, const TileGrid& grid, double stamp_s,
                      const Eigen::Vector3d& sensor_m, const std::vector<Eigen::Vector3d>& returns_m,
                      const DetectionTruthSettings& settings) {
  const double range2 = settings.sight_range_m * settings.sight_range_m;
  const double res = settings.change_resolution_m;
  // Whether p lies in or next to (3x3x3 block) one of the tile's changed voxels.
  const auto near_change = [res](const std::vector<std::uint64_t>& keys, const Eigen::Vector3d& p) {
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const std::uint64_t k = pack_voxel(p + res * Eigen::Vector3d(dx, dy, dz), res);
          if (std::binary_search(keys.begin(), keys.end(), k)) return true;
        }
      }
    }
    return false;
  };
  for (TruthTile& t : tiles) {
    const bool change_pending = !t.seen_change_s && !t.changed_keys.empty();
    if (t.seen_tile_s && t.seen_damage_s && !change_pending) continue;
    const Box2d b = grid.bounds(t.key);
    // Nearest point of the tile to the sensor: out of range, nothing to count.
    const double dx = std::max({b.min_x - sensor_m.x(), 0.0, sensor_m.x() - b.max_x});
    const double dy = std::max({b.min_y - sensor_m.y(), 0.0, sensor_m.y() - b.max_y});
    if (dx * dx + dy * dy > range2) continue;
    std::size_t in_tile = 0, in_damage = 0, on_change = 0;
    for (const Eigen::Vector3d& p : returns_m) {
      if (!b.contains(p.x(), p.y()) || (p - sensor_m).squaredNorm() > range2) continue;
      ++in_tile;
      if (change_pending && near_change(t.changed_keys, p)) ++on_change;
      if (!t.seen_damage_s) {
        for (const auto& overlap : t.overlaps) {
          if (distance_to_polygon(p.head<2>(), overlap) == 0.0) {
            ++in_damage;
            break;
          }
        }
      }
    }
    if (!t.seen_tile_s && in_tile >= settings.min_sight_returns) t.seen_tile_s = stamp_s;
    if (!t.seen_damage_s && in_damage >= settings.min_sight_returns) t.seen_damage_s = stamp_s;
    if (change_pending && on_change >= settings.min_change_returns) t.seen_change_s = stamp_s;
  }
}

LatencyStats latency_stats(std::vector<double> v) {
  LatencyStats s;
  s.count = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  s.median_s = median(v);
  const std::size_t rank = static_cast<std::size_t>(std::ceil(0.9 * static_cast<double>(v.size())));
  s.p90_s = v[std::min(v.size(), std::max<std::size_t>(rank, 1)) - 1];
  s.max_s = v.back();
  return s;
}

TilePrediction predict_tile(TileKey key, std::vector<MismatchReport> reports, const TileHeadRef& head,
                            const ValidityFusionSettings& settings, std::optional<std::int64_t> start_unix_ms) {
  std::sort(reports.begin(), reports.end(), [](const MismatchReport& a, const MismatchReport& b) {
    if (a.observed_unix_ms != b.observed_unix_ms) return a.observed_unix_ms < b.observed_unix_ms;
    return a.id < b.id;
  });
  TilePrediction p;
  p.key = key;
  p.reports = reports.size();
  TileValidityAccumulator acc(head, settings);
  for (const MismatchReport& r : reports) {
    const bool changed = acc.add(r);
    if (!report_is_for_head(r, head)) continue;
    double first_seen = 0.0;
    if (read_stamp(r.detail_json, "first_seen_s", first_seen) &&
        (!p.first_seen_report_s || first_seen < *p.first_seen_report_s)) {
      p.first_seen_report_s = first_seen;
    }
    if (!changed) continue;
    std::optional<double> t;
    double stamp = 0.0;
    if (read_stamp(r.detail_json, "stamp_s", stamp)) {
      t = stamp;
    } else if (start_unix_ms) {
      t = static_cast<double>(r.observed_unix_ms - *start_unix_ms) / 1000.0;
    }
    if (!t) continue;
    if (acc.result().flagged) {
      if (!p.first_flag_s) p.first_flag_s = t;
      p.flag_on_s.push_back(*t);
    } else if (p.flag_off_s.size() < p.flag_on_s.size()) {
      p.flag_off_s.push_back(*t);
    }
  }
  p.flagged = acc.result().flagged;
  p.score = acc.result().score;
  return p;
}

double flagged_seconds(const TilePrediction& p, std::optional<double> run_end_s) {
  double total = 0.0;
  for (std::size_t i = 0; i < p.flag_on_s.size(); ++i) {
    if (i < p.flag_off_s.size()) {
      total += p.flag_off_s[i] - p.flag_on_s[i];
    } else if (run_end_s) {
      total += std::max(0.0, *run_end_s - p.flag_on_s[i]);
    }
  }
  return total;
}

std::size_t mark_unsighted_damage(std::vector<TruthTile>& tiles) {
  std::size_t n = 0;
  for (TruthTile& t : tiles) {
    if (t.truth != TruthClass::kBroken || t.seen_damage_s) continue;
    t.truth = TruthClass::kUnsighted;
    ++n;
  }
  return n;
}

DetectionScore score_detection(const std::vector<TruthTile>& truth, const std::vector<TilePrediction>& predictions,
                               std::optional<double> run_end_s) {
  std::map<TileKey, const TilePrediction*> predicted;
  for (const TilePrediction& p : predictions) predicted[p.key] = &p;
  std::map<TileKey, const TruthTile*> truth_by_key;
  for (const TruthTile& t : truth) truth_by_key[t.key] = &t;

  DetectionScore s;
  std::vector<double> latencies, tile_latencies, damage_latencies, change_latencies;
  std::vector<double> damage_stay_latencies, change_stay_latencies;
  for (const TruthTile& t : truth) {
    if (t.truth != TruthClass::kBroken) {
      s.borderline.push_back(t);
      const auto it = predicted.find(t.key);
      if (it != predicted.end() && it->second->flagged) s.borderline_flagged.push_back(t);
      continue;
    }
    ++s.true_tiles;
    TrueTileOutcome o;
    o.truth = t;
    const auto it = predicted.find(t.key);
    if (it != predicted.end() && !it->second->flag_off_s.empty()) {
      o.first_flag_withdrawn = true;
      ++s.withdrawn_first_flags;
    }
    if (it != predicted.end() && it->second->flagged) {
      o.detected = true;
      const TilePrediction& q = *it->second;
      if (q.flag_on_s.size() > q.flag_off_s.size()) {
        o.stay_flag_s = q.flag_on_s.back();
        if (t.seen_damage_s) {
          damage_stay_latencies.push_back(*(o.latency_damage_stays_s = *o.stay_flag_s - *t.seen_damage_s));
        }
        if (t.seen_change_s) {
          change_stay_latencies.push_back(*(o.latency_change_stays_s = *o.stay_flag_s - *t.seen_change_s));
        }
      }
      ++s.detected;
      const TilePrediction& p = *it->second;
      if (p.first_flag_s) {
        if (t.first_seen_s) o.latency_truth_s = *p.first_flag_s - *t.first_seen_s;
        if (p.first_seen_report_s) {
          o.latency_s = *p.first_flag_s - *p.first_seen_report_s;
        } else {
          o.latency_s = o.latency_truth_s;
        }
        if (o.latency_s) latencies.push_back(*o.latency_s);
        if (t.seen_tile_s) tile_latencies.push_back(*(o.latency_tile_s = *p.first_flag_s - *t.seen_tile_s));
        if (t.seen_damage_s) damage_latencies.push_back(*(o.latency_damage_s = *p.first_flag_s - *t.seen_damage_s));
        if (t.seen_change_s) change_latencies.push_back(*(o.latency_change_s = *p.first_flag_s - *t.seen_change_s));
      }
    } else {
      s.missed.push_back(t.key);
    }
    s.true_outcomes.push_back(std::move(o));
  }
  for (const TilePrediction& p : predictions) {
    if (truth_by_key.count(p.key) > 0) continue;
    if (!p.flag_on_s.empty() || p.flagged) {
      FalseFlagHistory h;
      h.key = p.key;
      h.flagged_at_end = p.flagged;
      h.first_flag_s = p.first_flag_s.value_or(0.0);
      h.flagged_s = flagged_seconds(p, run_end_s);
      h.flags = p.flag_on_s.size();
      s.ever_false.push_back(h);
      if (!p.flagged) {
        ++s.transient_false_flags;
        s.transient_false_max_s = std::max(s.transient_false_max_s.value_or(0.0), h.flagged_s);
      }
    }
    if (!p.flagged) continue;
    ++s.false_flags;
    s.false_tiles.push_back(p.key);
  }
  std::sort(s.false_tiles.begin(), s.false_tiles.end());
  std::sort(s.ever_false.begin(), s.ever_false.end(),
            [](const FalseFlagHistory& a, const FalseFlagHistory& b) { return a.key < b.key; });
  s.latency_damage_stays = latency_stats(damage_stay_latencies);
  s.latency_change_stays = latency_stats(change_stay_latencies);
  if (s.true_tiles > 0) s.recall = static_cast<double>(s.detected) / static_cast<double>(s.true_tiles);
  if (s.detected + s.false_flags > 0) {
    s.precision = static_cast<double>(s.detected) / static_cast<double>(s.detected + s.false_flags);
  }
  s.latency_median_s = median(latencies);
  if (!latencies.empty()) s.latency_max_s = *std::max_element(latencies.begin(), latencies.end());
  s.latency_reported = latency_stats(latencies);
  s.latency_tile = latency_stats(tile_latencies);
  s.latency_damage = latency_stats(damage_latencies);
  s.latency_change = latency_stats(change_latencies);
  return s;
}

}  // namespace fleetmap
