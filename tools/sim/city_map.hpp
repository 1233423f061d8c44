// A city-scale procedural map, generated tile by tile straight into a store
// (issue 22: a map of square kilometres to show that tile queries, windows
// and the change feed cost what they touch, not what the map holds).
//
// The city is a street grid: square blocks of `block_m` with a street of
// `street_m` between them, a row of buildings (lots of random width, depth
// and height) along every block edge around a courtyard, ground (road,
// raised sidewalks, courtyards), street lights and street trees (trunk and
// crown) on the sidewalks. It is not ray-cast: every surface a street-level
// survey sees is sampled uniformly at `density_per_m2` (roofs, seen only from
// afar, at `roof_density_per_m2`), with centimetre noise.
//
// Each tile is a pure function of (seed, settings, key): a tile's points come
// from counter-based draws keyed by the tile and the primitive, never from a
// stream shared between tiles. So any tile can be generated alone, in any
// order or thread, and the map is the same whatever the batch size or the
// thread count; this is what lets the writer stream.
//
// Writing (write_city_map): tiles_per_batch tiles at a time are generated and
// encoded in parallel, committed in one store transaction, and freed, so the
// memory held is one batch whatever the map's size. A map that already holds
// the same city (same description) is resumed: tiles with a head are skipped.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>

#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::sim {

struct CityMapSettings {
  std::uint64_t seed = 1;
  std::string map_name = "city";
  GeoOrigin origin{48.1371, 11.5754, 519.0};
  // The city covers tiles_per_side^2 tiles centred on the map origin, or
  // moved by shift_tiles_* tiles (the street grid stays where it is: the
  // city shows another part of the same endless grid).
  int tiles_per_side = 100;
  int shift_tiles_ix = 0;
  int shift_tiles_iy = 0;
  double tile_size_m = 20.0;
  double block_m = 100.0;  // street grid period (block + street)
  double street_m = 16.0;  // kerb to kerb plus both sidewalks
  double density_per_m2 = 35.0;
  double roof_density_per_m2 = 9.0;
  // Where the survey saw from: its path along every street centreline, each
  // tile keeping those within reach (TileCloud::viewpoints). Off: none.
  bool viewpoints = true;
  double survey_range_m = 60.0;
  std::size_t tiles_per_batch = 64;  // tiles per store transaction (and held in memory)
  // Add the city to an existing map that holds something else (another
  // city, an imported survey): its tiles are kept, the city fills the keys
  // they leave free, and the map's description stays. Off: such a map is
  // refused, so a typo cannot mix two maps.
  bool into_existing_map = false;
};

// Hard limits on the settings (kInvalidArgument beyond them).
inline constexpr int kMaxCityTilesPerSide = 2000;
inline constexpr double kMaxCityDensityPerM2 = 1000.0;
inline constexpr std::size_t kMaxCityTilesPerBatch = 4096;

Status validate(const CityMapSettings& settings);

// The key range the city covers: ix, iy in [first, first + tiles_per_side)
// before the shift.
int first_city_tile(const CityMapSettings& settings);
TileKeyRange city_key_range(const CityMapSettings& settings);

// One tile of the city, points relative to the tile origin (TileCloud).
Result<TileCloud> generate_city_tile(const CityMapSettings& settings, TileKey key);

// What the store's map description says about the city it holds, so that a
// resumed run can check it is continuing the same one.
std::string city_description(const CityMapSettings& settings);

struct CityMapProgress {
  std::uint64_t tiles_done = 0;  // written or skipped
  std::uint64_t tiles_total = 0;
  std::uint64_t points_written = 0;
};

struct CityMapReport {
  MapInfo map;
  bool resumed = false;
  std::uint64_t tiles_written = 0;
  std::uint64_t tiles_skipped = 0;  // already stored (resume)
  std::uint64_t points_written = 0;
  std::uint64_t blob_bytes = 0;
  std::uint64_t batches = 0;  // store transactions
  // The most points held in memory at once (one batch's tiles): the bound
  // the streaming gives, independent of the map's size.
  std::uint64_t max_points_in_flight = 0;
  double seconds = 0.0;
};

struct CityMapCallbacks {
  std::function<void(const CityMapProgress&)> progress;  // after every batch
  std::function<bool()> stop_requested;  // polled every batch: true ends with kAborted (finished batches kept)
};

// Generates the city into `settings.map_name` of `store` (a new map, or the
// same city resumed; another map of that name is kFailedPrecondition).
Result<CityMapReport> write_city_map(TileStore& store, const CityMapSettings& settings,
                                     const CityMapCallbacks& callbacks = {});

}  // namespace fleetmap::sim
