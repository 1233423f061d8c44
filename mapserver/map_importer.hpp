// Map import: a survey point file -> tiles of a map in a TileStore, committed
// all together or not at all.
//
// Pipeline (memory bounded whatever the file size):
//   1. read   the PointStream chunk by chunk; check each point; convert it to
//             the map frame (ENU points: + offset; UTM points: + offset, then
//             MapFrame::from_utm, double all the way, in parallel per chunk);
//             hand it to a TilePartitioner (external sort by tile key).
//   2. write  only if the whole file was good: create the map if needed, then
//             for every tile (key order) optionally merge the stored head,
//             voxel-downsample, encode (in parallel, a few tiles at a time) and
//             commit into ONE TileWriteBatch, finished at the end.
// A bad file is found in step 1, before anything is written; a failure in
// step 2 drops the batch, which rolls back. (A map created in step 2 is kept
// if its batch then fails: the one write outside the batch.)
//
// Point policy: a point with NaN in x, y or z is skipped and counted (PCL's
// convention for "not dense" clouds: NaN marks an invalid return); an
// infinite coordinate or a non-finite intensity is refused (InvalidArgument):
// it is a corrupt file, not an invalid return.
//
// Memory: partition.memory_budget_bytes + the read chunk (chunk_points * 32 B)
// + the tiles being encoded (at most kEncodeGroupTiles tiles) + SQLite's cache.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "mapserver/point_stream.hpp"
#include "mapserver/survey_viewpoints.hpp"
#include "mapserver/tile_partitioner.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

enum class InputFrame {
  kEnu,  // points are east-north-up metres from the map origin (after + offset)
  kUtm,  // points (after + offset) are UTM easting, northing, ellipsoidal height
};

struct ImportProgress {
  enum class Phase { kReading, kWriting } phase = Phase::kReading;
  std::uint64_t points_read = 0;
  std::uint64_t points_declared = 0;
  std::uint64_t tiles_written = 0;  // the total is unknown until the merge ends
};

struct ImportSettings {
  std::string map_name = "default";
  // Required when the map does not exist; must match the stored one otherwise.
  std::optional<GeoOrigin> origin;
  std::optional<double> tile_size_m;  // new maps: 20 m when unset; must match otherwise
  std::optional<double> voxel_m;      // downsample every tile to one point per voxel
  InputFrame frame = InputFrame::kEnu;
  int utm_zone = 0;
  bool utm_northern = true;
  Eigen::Vector3d offset_m = Eigen::Vector3d::Zero();  // added to every point first
  // false: an imported tile replaces the stored head (re-importing the same
  // file changes nothing); true: its points are added to the head's.
  bool merge_existing = false;
  // Where the survey saw from (map frame): each tile keeps the viewpoints
  // whose range reaches it (TileCloud::viewpoints), at most
  // viewpoints_per_tile, so change detection knows what the survey could
  // not have seen. Null: the tiles carry none (merged tiles keep the
  // stored head's).
  std::shared_ptr<const SurveyViewpoints> viewpoints;
  std::size_t viewpoints_per_tile = kDefaultTileViewpoints;
  PartitionerSettings partition;
  std::string author = "import";
  std::string message;  // default: "import <path>"
  std::size_t chunk_points = 1 << 16;
  std::function<void(const ImportProgress&)> progress;  // called every chunk / few tiles
  // Polled every chunk and tile (e.g. a signal handler's flag): true ends the
  // import with kAborted, nothing written and its spill files removed.
  std::function<bool()> stop_requested;
};

struct ImportReport {
  MapInfo map;
  bool map_created = false;
  std::string input_format;
  std::uint64_t points_read = 0;         // as found in the file
  std::uint64_t points_skipped_nan = 0;  // NaN x/y/z, see the policy above
  std::uint64_t points_stored = 0;       // after voxel downsampling (and merging)
  std::uint64_t tiles_created = 0;
  std::uint64_t tiles_updated = 0;
  std::uint64_t tiles_unchanged = 0;  // same content as the head: no new version
  std::uint64_t blob_bytes = 0;       // encoded bytes committed
  PartitionStats partition;
  std::int64_t revision_before = 0;
  std::int64_t revision_after = 0;
  double read_seconds = 0.0;
  double write_seconds = 0.0;
};

// Tiles encoded at once in the writing phase (bounded memory, parallel zstd).
inline constexpr std::size_t kEncodeGroupTiles = 8;

Result<ImportReport> import_points(TileStore& store, PointStream& input, const ImportSettings& settings);

}  // namespace fleetmap
