#include "tools/sim/city_map.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <set>
#include <vector>

#include "mapserver/survey_viewpoints.hpp"
#include "storage/tile_codec.hpp"
#include "tools/sim/random.hpp"

namespace fleetmap::sim {

namespace {

constexpr double kSidewalkM = 3.0;
constexpr double kKerbM = 0.15;  // sidewalks and blocks stand this far above the road
constexpr double kNoiseM = 0.01;
// Points stay this far inside the tile's upper edges, so that quantized
// (1 mm, tile_codec.hpp) they still belong to it: the edge is the next tile's.
constexpr double kEdgeM = 0.001;
constexpr double kCrownMarginM = 3.0;  // street furniture reaches this far from its foot
constexpr double kSurveyHeightM = 2.0;
constexpr double kSurveyStepM = 10.0;
constexpr double kPoleSpacingM = 30.0;
constexpr double kTreeSpacingM = 15.0;

// Sequential draws from a counter-based stream: a tile's (or a tree's) own.
class Draws {
 public:
  explicit Draws(std::uint64_t seed) : seed_(seed) {}
  double uniform() { return hash_uniform01(seed_, counter_++); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // round(expected) with the fraction decided at random: densities hold on average.
  std::size_t count(double expected) {
    const double whole = std::floor(expected);
    return static_cast<std::size_t>(whole) + (uniform() < expected - whole ? 1 : 0);
  }

 private:
  std::uint64_t seed_;
  std::uint64_t counter_ = 0;
};

std::uint64_t cell_id(std::int64_t a, std::int64_t b, std::uint64_t kind) {
  return mix64((static_cast<std::uint64_t>(a) * 0x9e3779b97f4a7c15ULL) ^ mix64(static_cast<std::uint64_t>(b) + kind));
}

struct Building {
  double x0, y0, x1, y1, height_m;
};

// The buildings of block (bx, by): a row of lots along each edge around a courtyard.
std::vector<Building> block_buildings(const CityMapSettings& s, std::int64_t bx, std::int64_t by) {
  Draws d(derive_seed(s.seed, cell_id(bx, by, 1)));
  const double half_street = s.street_m / 2;
  const double x0 = static_cast<double>(bx) * s.block_m + half_street;
  const double y0 = static_cast<double>(by) * s.block_m + half_street;
  const double side = s.block_m - s.street_m;
  const double depth = std::min(side / 3, d.uniform(12.0, 18.0));
  std::vector<Building> out;
  // Rows: south and north span the block; west and east fit between them.
  for (int row = 0; row < 4; ++row) {
    const bool along_x = row < 2;
    const double start = along_x ? x0 : y0 + depth;
    const double end = along_x ? x0 + side : y0 + side - depth;
    for (double a = start; end - a > 1.0;) {
      double width = d.uniform(12.0, 28.0);
      if (end - (a + width) < 8.0) width = end - a;  // no sliver at the row's end
      const double height = d.uniform(8.0, 30.0);
      const bool built = d.uniform() < 0.85;
      if (built) {
        Building b{};
        if (along_x) {
          const double yb = row == 0 ? y0 : y0 + side - depth;
          b = {a, yb, a + width, yb + depth, height};
        } else {
          const double xb = row == 2 ? x0 : x0 + side - depth;
          b = {xb, a, xb + depth, a + width, height};
        }
        out.push_back(b);
      }
      a += width;
    }
  }
  return out;
}

struct Clip {
  double min_x, min_y, max_x, max_y;
  bool contains(double x, double y) const { return x >= min_x && x < max_x && y >= min_y && y < max_y; }
};

class TileBuilder {
 public:
  TileBuilder(const CityMapSettings& s, TileKey key)
      : s_(s),
        key_(key),
        ox_(key.ix * s.tile_size_m),
        oy_(key.iy * s.tile_size_m),
        tile_{ox_, oy_, ox_ + s.tile_size_m, oy_ + s.tile_size_m},
        draws_(derive_seed(s.seed, cell_id(key.ix, key.iy, 2))) {}

  TileCloud build() {
    collect_buildings();
    for (const Building& b : buildings_) add_building(b);
    add_ground();
    add_street_furniture();
    TileCloud cloud;
    cloud.key = key_;
    cloud.has_intensity = true;
    cloud.points = std::move(points_);
    if (s_.viewpoints) cloud.viewpoints = survey_viewpoints();
    return cloud;
  }

 private:
  void collect_buildings() {
    const auto first = static_cast<std::int64_t>(std::floor(tile_.min_x / s_.block_m)) - 1;
    const auto last = static_cast<std::int64_t>(std::floor(tile_.max_x / s_.block_m)) + 1;
    const auto first_y = static_cast<std::int64_t>(std::floor(tile_.min_y / s_.block_m)) - 1;
    const auto last_y = static_cast<std::int64_t>(std::floor(tile_.max_y / s_.block_m)) + 1;
    for (std::int64_t bx = first; bx <= last; ++bx) {
      for (std::int64_t by = first_y; by <= last_y; ++by) {
        for (const Building& b : block_buildings(s_, bx, by)) {
          if (b.x1 > tile_.min_x && b.x0 < tile_.max_x && b.y1 > tile_.min_y && b.y0 < tile_.max_y) {
            buildings_.push_back(b);
          }
        }
      }
    }
  }

  bool under_building(double x, double y) const {
    for (const Building& b : buildings_) {
      if (x > b.x0 && x < b.x1 && y > b.y0 && y < b.y1) return true;
    }
    return false;
  }

  // Distance from (x, y) to the nearest street centreline across x and across y.
  double to_centreline(double v) const {
    const double r = v - std::floor(v / s_.block_m + 0.5) * s_.block_m;
    return std::abs(r);
  }
  bool on_road(double x, double y) const {
    const double road_half = s_.street_m / 2 - kSidewalkM;
    return to_centreline(x) < road_half || to_centreline(y) < road_half;
  }

  void add_point(double x, double y, double z, double intensity) {
    const double jx = (draws_.uniform() - 0.5) * 2 * kNoiseM;
    const double jy = (draws_.uniform() - 0.5) * 2 * kNoiseM;
    const double jz = (draws_.uniform() - 0.5) * 2 * kNoiseM;
    x = std::clamp(x + jx, tile_.min_x, tile_.max_x - kEdgeM);
    y = std::clamp(y + jy, tile_.min_y, tile_.max_y - kEdgeM);
    points_.push_back(TilePoint{static_cast<float>(x - ox_), static_cast<float>(y - oy_), static_cast<float>(z + jz),
                                static_cast<float>(std::floor(intensity))});
  }

  // A vertical wall from (ax, ay) to (bx, by), up to height h above the kerb,
  // clipped to the tile.
  void add_wall(double ax, double ay, double bx, double by, double h, double density) {
    if (ay == by) {  // along x
      if (ay < tile_.min_y || ay >= tile_.max_y) return;
      const double lo = std::max(std::min(ax, bx), tile_.min_x), hi = std::min(std::max(ax, bx), tile_.max_x);
      if (hi <= lo) return;
      const std::size_t n = draws_.count((hi - lo) * h * density);
      for (std::size_t i = 0; i < n; ++i) {
        add_point(draws_.uniform(lo, hi), ay, kKerbM + draws_.uniform(0, h), draws_.uniform(60, 140));
      }
    } else {  // along y
      if (ax < tile_.min_x || ax >= tile_.max_x) return;
      const double lo = std::max(std::min(ay, by), tile_.min_y), hi = std::min(std::max(ay, by), tile_.max_y);
      if (hi <= lo) return;
      const std::size_t n = draws_.count((hi - lo) * h * density);
      for (std::size_t i = 0; i < n; ++i) {
        add_point(ax, draws_.uniform(lo, hi), kKerbM + draws_.uniform(0, h), draws_.uniform(60, 140));
      }
    }
  }

  void add_building(const Building& b) {
    const double d = s_.density_per_m2;
    add_wall(b.x0, b.y0, b.x1, b.y0, b.height_m, d);
    add_wall(b.x0, b.y1, b.x1, b.y1, b.height_m, d);
    add_wall(b.x0, b.y0, b.x0, b.y1, b.height_m, d);
    add_wall(b.x1, b.y0, b.x1, b.y1, b.height_m, d);
    const double lx = std::max(b.x0, tile_.min_x), hx = std::min(b.x1, tile_.max_x);
    const double ly = std::max(b.y0, tile_.min_y), hy = std::min(b.y1, tile_.max_y);
    if (hx <= lx || hy <= ly) return;
    const std::size_t n = draws_.count((hx - lx) * (hy - ly) * s_.roof_density_per_m2);
    for (std::size_t i = 0; i < n; ++i) {
      add_point(draws_.uniform(lx, hx), draws_.uniform(ly, hy), kKerbM + b.height_m, draws_.uniform(50, 90));
    }
  }

  void add_ground() {
    const std::size_t n = draws_.count(s_.tile_size_m * s_.tile_size_m * s_.density_per_m2);
    for (std::size_t i = 0; i < n; ++i) {
      const double x = draws_.uniform(tile_.min_x, tile_.max_x);
      const double y = draws_.uniform(tile_.min_y, tile_.max_y);
      if (under_building(x, y)) continue;
      const bool road = on_road(x, y);
      add_point(x, y, road ? 0.0 : kKerbM, road ? draws_.uniform(15, 40) : draws_.uniform(40, 70));
    }
  }

  // A vertical cylinder's mantle (pole, trunk), drawn from the object's own
  // stream and clipped, so that neighbouring tiles hold complementary parts.
  void add_cylinder(Draws& own, double cx, double cy, double radius, double z0, double height, double lo_i,
                    double hi_i) {
    const std::size_t n = own.count(6.283185307179586 * radius * height * s_.density_per_m2);
    for (std::size_t i = 0; i < n; ++i) {
      const double a = own.uniform(0, 6.283185307179586);
      const double x = cx + radius * std::cos(a), y = cy + radius * std::sin(a);
      const double z = z0 + own.uniform(0, height), intensity = own.uniform(lo_i, hi_i);
      if (tile_.contains(x, y)) add_point(x, y, z, intensity);
    }
  }

  // A crown: an ellipsoidal shell of foliage, returns from its outer metre.
  void add_crown(Draws& own, double cx, double cy, double cz, double r_xy, double r_z) {
    const double area =
        4.0 * 3.141592653589793 * std::pow((2 * std::pow(r_xy * r_xy, 1.6) + std::pow(r_xy * r_z, 1.6)) / 3, 1 / 1.6);
    const std::size_t n = own.count(area * s_.density_per_m2);
    for (std::size_t i = 0; i < n; ++i) {
      const double u = own.uniform(-1, 1), a = own.uniform(0, 6.283185307179586), depth = own.uniform(0.75, 1.0);
      const double ring = std::sqrt(1 - u * u);
      const double x = cx + depth * r_xy * ring * std::cos(a), y = cy + depth * r_xy * ring * std::sin(a);
      const double z = cz + depth * r_z * u, intensity = own.uniform(20, 60);
      if (tile_.contains(x, y)) add_point(x, y, z, intensity);
    }
  }

  // Poles and trees on both sidewalks of every street near the tile.
  void add_street_furniture() {
    const double offset = s_.street_m / 2 - kSidewalkM + 1.0;  // 1 m onto the sidewalk
    for (int axis = 0; axis < 2; ++axis) {                     // 0: streets along y (x = k * block), 1: along x
      const double across_lo = axis == 0 ? tile_.min_x : tile_.min_y, across_hi = axis == 0 ? tile_.max_x : tile_.max_y;
      const double along_lo = axis == 0 ? tile_.min_y : tile_.min_x, along_hi = axis == 0 ? tile_.max_y : tile_.max_x;
      const auto k0 = static_cast<std::int64_t>(std::floor((across_lo - offset - kCrownMarginM) / s_.block_m));
      const auto k1 = static_cast<std::int64_t>(std::ceil((across_hi + offset + kCrownMarginM) / s_.block_m));
      for (std::int64_t k = k0; k <= k1; ++k) {
        for (const double side : {-1.0, 1.0}) {
          const double across = static_cast<double>(k) * s_.block_m + side * offset;
          if (across < across_lo - kCrownMarginM || across > across_hi + kCrownMarginM) continue;
          add_along(axis, k, side, across, along_lo, along_hi);
        }
      }
    }
  }

  void add_along(int axis, std::int64_t k, double side, double across, double along_lo, double along_hi) {
    const double spacing = std::min(kPoleSpacingM, kTreeSpacingM);
    const auto j0 = static_cast<std::int64_t>(std::floor((along_lo - kCrownMarginM) / spacing));
    const auto j1 = static_cast<std::int64_t>(std::ceil((along_hi + kCrownMarginM) / spacing));
    for (std::int64_t j = j0; j <= j1; ++j) {
      const double along = static_cast<double>(j) * spacing + spacing / 2;
      // Nothing in the crossings.
      if (to_centreline(along) < s_.street_m / 2 + 2.0) continue;
      const double x = axis == 0 ? across : along, y = axis == 0 ? along : across;
      Draws own(derive_seed(s_.seed, cell_id(static_cast<std::int64_t>(k * 4 + (side > 0 ? 1 : 0) + axis * 2), j, 3)));
      if (own.uniform() < 0.5) {  // a street light every other slot
        add_cylinder(own, x, y, 0.12, kKerbM, 7.0, 150, 200);
      } else if (own.uniform() < 0.7) {  // else a tree, often
        const double trunk = own.uniform(2.2, 3.2), r_xy = own.uniform(1.8, 3.0), r_z = own.uniform(1.5, 2.5);
        add_cylinder(own, x, y, 0.15, kKerbM, trunk, 30, 50);
        add_crown(own, x, y, kKerbM + trunk + r_z * 0.8, r_xy, r_z);
      }
    }
  }

  double box_distance(double x, double y) const {
    const double dx = std::max({tile_.min_x - x, 0.0, x - tile_.max_x});
    const double dy = std::max({tile_.min_y - y, 0.0, y - tile_.max_y});
    return std::hypot(dx, dy);
  }

  // The survey drove every street's centreline; a tile keeps the sweeps
  // within range of its footprint, street by street, in driving order.
  std::vector<TileViewpoint> survey_viewpoints() const {
    std::vector<TileViewpoint> out;
    const double r = s_.survey_range_m;
    for (int axis = 0; axis < 2; ++axis) {
      const double across_lo = (axis == 0 ? tile_.min_x : tile_.min_y) - r;
      const double across_hi = (axis == 0 ? tile_.max_x : tile_.max_y) + r;
      const double along_lo = (axis == 0 ? tile_.min_y : tile_.min_x) - r;
      const double along_hi = (axis == 0 ? tile_.max_y : tile_.max_x) + r;
      for (auto k = static_cast<std::int64_t>(std::ceil(across_lo / s_.block_m));
           static_cast<double>(k) * s_.block_m <= across_hi; ++k) {
        for (auto j = static_cast<std::int64_t>(std::ceil(along_lo / kSurveyStepM));
             static_cast<double>(j) * kSurveyStepM <= along_hi; ++j) {
          const double across = static_cast<double>(k) * s_.block_m, along = static_cast<double>(j) * kSurveyStepM;
          const double x = axis == 0 ? across : along, y = axis == 0 ? along : across;
          if (box_distance(x, y) > r) continue;
          TileViewpoint v;
          v.x_m = static_cast<float>(x - ox_);
          v.y_m = static_cast<float>(y - oy_);
          v.z_m = static_cast<float>(kSurveyHeightM);
          v.max_range_m = static_cast<float>(r);
          v.min_elevation_deg = -25.0f;
          v.max_elevation_deg = 15.0f;
          out.push_back(v);
        }
      }
    }
    thin_viewpoints(out, kDefaultTileViewpoints);
    return out;
  }

  const CityMapSettings& s_;
  TileKey key_;
  double ox_, oy_;
  Clip tile_;
  Draws draws_;
  std::vector<Building> buildings_;
  std::vector<TilePoint> points_;
};

struct PendingTile {
  TileKey key;
  std::string blob;
  std::uint64_t points = 0;
  Status status;
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

Status validate(const CityMapSettings& s) {
  if (s.tiles_per_side < 1 || s.tiles_per_side > kMaxCityTilesPerSide) {
    return InvalidArgument("tiles per side must be in [1, " + std::to_string(kMaxCityTilesPerSide) + "]");
  }
  if (!(s.tile_size_m >= 1.0 && s.tile_size_m <= 1000.0)) return InvalidArgument("tile size must be in [1, 1000] m");
  if (!(s.block_m >= 20.0 && s.block_m <= 1000.0)) return InvalidArgument("block must be in [20, 1000] m");
  if (!(s.street_m >= 2 * kSidewalkM + 2.0 && s.street_m <= s.block_m / 2)) {
    return InvalidArgument("street width must be in [" + std::to_string(2 * kSidewalkM + 2.0) + ", block / 2] m");
  }
  if (!(s.density_per_m2 > 0.0 && s.density_per_m2 <= kMaxCityDensityPerM2) ||
      !(s.roof_density_per_m2 >= 0.0 && s.roof_density_per_m2 <= kMaxCityDensityPerM2)) {
    return InvalidArgument("densities must be in (0, " + std::to_string(kMaxCityDensityPerM2) + "] points/m^2");
  }
  if (!(s.survey_range_m >= 5.0 && s.survey_range_m <= kMaxSurveyRangeM)) {
    return InvalidArgument("survey range must be in [5, " + std::to_string(kMaxSurveyRangeM) + "] m");
  }
  if (s.tiles_per_batch < 1 || s.tiles_per_batch > kMaxCityTilesPerBatch) {
    return InvalidArgument("tiles per batch must be in [1, " + std::to_string(kMaxCityTilesPerBatch) + "]");
  }
  if (s.map_name.empty()) return InvalidArgument("the map needs a name");
  const int first = -(s.tiles_per_side / 2);
  for (int shift : {s.shift_tiles_ix, s.shift_tiles_iy}) {
    const std::int64_t lo = std::int64_t{first} + shift, hi = lo + s.tiles_per_side - 1;
    if (lo < -TileKey::kMaxTileIndex || hi > TileKey::kMaxTileIndex)
      return InvalidArgument("the shifted city leaves the tile key range");
  }
  return Status::Ok();
}

int first_city_tile(const CityMapSettings& s) { return -(s.tiles_per_side / 2); }

TileKeyRange city_key_range(const CityMapSettings& s) {
  const int first = first_city_tile(s);
  const int last = first + s.tiles_per_side - 1;
  return {{first + s.shift_tiles_ix, first + s.shift_tiles_iy}, {last + s.shift_tiles_ix, last + s.shift_tiles_iy}};
}

Result<TileCloud> generate_city_tile(const CityMapSettings& settings, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate(settings));
  if (!key.valid()) return InvalidArgument("tile key out of range");
  return TileBuilder(settings, key).build();
}

std::string city_description(const CityMapSettings& s) {
  char text[320];
  std::snprintf(text, sizeof text,
                "fleetmap city: seed %llu, %d x %d tiles of %.3f m, block %.3f m, street %.3f m, density %.3f "
                "(roofs %.3f) points/m^2, viewpoints %s (range %.1f m)",
                static_cast<unsigned long long>(s.seed), s.tiles_per_side, s.tiles_per_side, s.tile_size_m, s.block_m,
                s.street_m, s.density_per_m2, s.roof_density_per_m2, s.viewpoints ? "on" : "off", s.survey_range_m);
  std::string out = text;
  // Only when shifted, so that the description of an unshifted city (and
  // the resume check on it) stays what it was.
  if (s.shift_tiles_ix != 0 || s.shift_tiles_iy != 0) {
    out += ", shifted by " + std::to_string(s.shift_tiles_ix) + "," + std::to_string(s.shift_tiles_iy) + " tiles";
  }
  return out;
}

Result<CityMapReport> write_city_map(TileStore& store, const CityMapSettings& s, const CityMapCallbacks& callbacks) {
  FLEETMAP_RETURN_IF_ERROR(validate(s));
  const auto t0 = std::chrono::steady_clock::now();
  CityMapReport report;
  const TileKeyRange range = city_key_range(s);

  MapInfo map;
  map.name = s.map_name;
  map.origin = s.origin;
  map.tile_size_m = s.tile_size_m;
  map.description = city_description(s);
  std::set<TileKey> stored;
  auto existing = store.map_info(s.map_name);
  if (existing.ok()) {
    if (existing->description != map.description && !s.into_existing_map) {
      return FailedPrecondition("map '" + s.map_name + "' exists and is not this city (" + existing->description +
                                "); choose another --map or the same settings to resume");
    }
    report.resumed = existing->description == map.description;
    map = *existing;
    // Keys only: ten thousand tiles are a few hundred kilobytes.
    FLEETMAP_ASSIGN_OR_RETURN(auto heads, store.list_heads(map.id, range));
    for (const TileVersionInfo& h : heads) stored.insert(h.key);
  } else if (existing.status().code() != StatusCode::kNotFound) {
    return existing.status();
  }
  bool map_exists = existing.ok();

  TileCodecOptions codec;
  codec.quantization_m = map.quantization_m;
  CityMapProgress progress;
  progress.tiles_total = static_cast<std::uint64_t>(s.tiles_per_side) * static_cast<std::uint64_t>(s.tiles_per_side);
  std::vector<PendingTile> batch_tiles;
  batch_tiles.reserve(s.tiles_per_batch);

  auto flush = [&]() -> Status {
    if (batch_tiles.empty()) return Status::Ok();
    tbb::parallel_for(std::size_t{0}, batch_tiles.size(), [&](std::size_t i) {
      PendingTile& t = batch_tiles[i];
      TileCloud cloud = TileBuilder(s, t.key).build();
      t.points = cloud.points.size();
      auto blob = encode_tile(cloud, codec);
      if (!blob.ok()) {
        t.status = blob.status().with_context("tile " + std::to_string(t.key.ix) + "," + std::to_string(t.key.iy));
        return;
      }
      t.blob = std::move(blob).value();
    });
    std::unique_ptr<TileWriteBatch> batch;
    if (!map_exists) {
      FLEETMAP_ASSIGN_OR_RETURN(NewMapBatch created, store.begin_batch_with_new_map(map));
      map = created.map;
      batch = std::move(created.batch);
    } else {
      FLEETMAP_ASSIGN_OR_RETURN(batch, store.begin_batch(map.id));
    }
    std::uint64_t in_flight = 0;
    for (PendingTile& t : batch_tiles) {
      FLEETMAP_RETURN_IF_ERROR(t.status);
      in_flight += t.points;
      CommitRequest req;
      req.key = t.key;
      req.point_count = t.points;
      req.author = "city-generator";
      req.source = VersionSource::kSurvey;
      req.state = VersionState::kPublished;
      req.message = "generated city, seed " + std::to_string(s.seed);
      report.blob_bytes += t.blob.size();
      req.blob = std::move(t.blob);
      FLEETMAP_RETURN_IF_ERROR(batch->commit(req).status());
    }
    FLEETMAP_RETURN_IF_ERROR(batch->finish());
    map_exists = true;
    report.max_points_in_flight = std::max(report.max_points_in_flight, in_flight);
    report.points_written += in_flight;
    report.tiles_written += batch_tiles.size();
    ++report.batches;
    progress.tiles_done += batch_tiles.size();
    progress.points_written = report.points_written;
    batch_tiles.clear();
    if (callbacks.progress) callbacks.progress(progress);
    if (callbacks.stop_requested && callbacks.stop_requested()) return Aborted("stopped after a finished batch");
    return Status::Ok();
  };

  for (int ix = range.min.ix; ix <= range.max.ix; ++ix) {
    for (int iy = range.min.iy; iy <= range.max.iy; ++iy) {
      const TileKey key{ix, iy};
      if (stored.count(key) != 0) {
        ++report.tiles_skipped;
        ++progress.tiles_done;
        continue;
      }
      batch_tiles.push_back(PendingTile{key, {}, 0, Status::Ok()});
      if (batch_tiles.size() == s.tiles_per_batch) FLEETMAP_RETURN_IF_ERROR(flush());
    }
  }
  FLEETMAP_RETURN_IF_ERROR(flush());
  report.map = map;
  report.seconds = seconds_since(t0);
  return report;
}

}  // namespace fleetmap::sim
