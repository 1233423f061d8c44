// TilePartitioner: groups a stream of map-frame points by tile with a fixed
// memory budget, whatever the number of points (an external sort).
//
// Phase 1 (add): points become 24-byte records (packed tile key + float
// coordinates relative to the tile origin, computed in double first). Records
// fill one buffer of `memory_budget_bytes`; a full buffer is sorted by key
// (in parallel) and written to a temporary "run" file.
// Phase 2 (for_each_tile): the runs are merged (k-way, with intermediate
// passes when there are more than `max_merge_fan_in` runs) and each tile's
// points are handed to the visitor, tiles in key order.
// Memory: the buffer during phase 1; during phase 2 the merge buffers (within
// the same budget) plus the points of the tile being visited (16 B each).
// If nothing was spilled, phase 2 sorts the buffer in place and touches no file.
//
// Not thread-safe: one producer, then one consumer.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "mapserver/point_stream.hpp"
#include "mapserver/tile_grid.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap {

// Spill directories are fleetmap-partition-<pid>-XXXXXX under the temp dir;
// the destructor removes its own. Removes those whose owner process is gone
// (killed before its destructor ran) and returns how many; create() calls it.
std::size_t remove_stale_spill_dirs(const std::string& base_dir);

struct PartitionerSettings {
  std::size_t memory_budget_bytes = std::size_t{256} << 20;
  std::string temp_dir;            // empty: the system temporary directory
  std::size_t max_merge_fan_in = 64;  // runs merged at once (open files, buffers)
};

struct PartitionStats {
  std::uint64_t points = 0;
  std::size_t buffer_capacity_points = 0;  // records that fit the budget
  std::uint64_t runs_spilled = 0;          // run files written in phase 1
  std::uint64_t bytes_spilled = 0;         // bytes written to temporary files (all passes)
  std::uint64_t merge_passes = 0;          // intermediate passes before the final merge
  std::uint64_t tiles = 0;
  std::uint64_t largest_tile_points = 0;
};

// The visitor owns the vector's contents for the call (it may sort or shrink
// them); the partitioner reuses its storage for the next tile.
using TileVisitor = std::function<Status(TileKey key, std::vector<TilePoint>& points)>;

class TilePartitioner {
 public:
  // Bytes of one buffered point record.
  static constexpr std::size_t kRecordBytes = 24;
  // The budget is reserved up front: more than this is a typo, not a plan.
  static constexpr std::size_t kMaxMemoryBudgetBytes = std::size_t{1} << 40;

  static Result<std::unique_ptr<TilePartitioner>> create(const TileGrid& grid, const PartitionerSettings& settings);
  ~TilePartitioner();  // removes every temporary file
  TilePartitioner(const TilePartitioner&) = delete;
  TilePartitioner& operator=(const TilePartitioner&) = delete;

  // Points in the map frame (finite). kOutOfRange if one lies outside the grid.
  Status add(const SourcePoint* points, std::size_t n);
  // Visits every tile once, in key order. Call once, after the last add().
  Status for_each_tile(const TileVisitor& visit);

  const PartitionStats& stats() const { return stats_; }

 private:
  struct Record {
    std::uint64_t key;
    float x, y, z, intensity;
  };
  static_assert(sizeof(Record) == kRecordBytes, "records are packed");
  class RunReader;

  TilePartitioner(const TileGrid& grid, const PartitionerSettings& settings) : grid_(grid), settings_(settings) {}
  Status spill();
  Result<std::string> merge_to_file(const std::vector<std::string>& runs);
  Status merge_and_visit(const std::vector<std::string>& runs, const TileVisitor& visit);
  std::string run_path(std::uint64_t n) const;

  TileGrid grid_;
  PartitionerSettings settings_;
  std::string dir_;  // created lazily at the first spill
  std::vector<Record> buffer_;
  std::vector<std::string> runs_;
  std::vector<TilePoint> tile_;  // scratch of the tile being visited
  std::uint64_t next_run_ = 0;
  bool visited_ = false;
  PartitionStats stats_;
};

}  // namespace fleetmap
