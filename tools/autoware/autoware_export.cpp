#include "tools/autoware/autoware_export.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <system_error>
#include <vector>

#include "mapserver/pcd_writer.hpp"
#include "storage/tile_codec.hpp"
#include "tools/autoware/autoware_layout.hpp"

namespace fleetmap::autoware {

namespace {

namespace fs = std::filesystem;

struct CellIndex {
  long long cx = 0, cy = 0;
  bool operator<(const CellIndex& o) const { return cy != o.cy ? cy < o.cy : cx < o.cx; }
};

std::string cell_file_name(const CellIndex& c, int grid_m) {
  return "pointcloud_map_" + std::to_string(c.cx * grid_m) + "_" + std::to_string(c.cy * grid_m) + ".pcd";
}

Status write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) return Internal("cannot write " + path.string());
  return Status::Ok();
}

// Removes the partial directory unless the export reached its rename.
class PartialDirectory {
 public:
  explicit PartialDirectory(fs::path path) : path_(std::move(path)) {}
  ~PartialDirectory() {
    if (!committed_) {
      std::error_code ec;
      fs::remove_all(path_, ec);
    }
  }
  PartialDirectory(const PartialDirectory&) = delete;
  PartialDirectory& operator=(const PartialDirectory&) = delete;
  const fs::path& path() const { return path_; }
  void committed() { committed_ = true; }

 private:
  fs::path path_;
  bool committed_ = false;
};

// One cell's PCD, created when its first point arrives.
class CellOutput {
 public:
  CellOutput(fs::path dir, const PcdWriterSettings& settings) : dir_(std::move(dir)), settings_(settings) {}

  Status write(const std::string& file, const std::vector<SourcePoint>& points) {
    if (points.empty()) return Status::Ok();
    if (!writer_) {
      FLEETMAP_ASSIGN_OR_RETURN(writer_, PcdWriter::create((dir_ / file).string(), settings_));
    }
    return writer_->write(points.data(), points.size());
  }

  // Closes the open cell; true (and its counts added) if it had points.
  Result<bool> finish(ExportReport& report) {
    if (!writer_) return false;
    FLEETMAP_RETURN_IF_ERROR(writer_->finish());
    report.points_written += writer_->points_written();
    report.bytes_written += writer_->bytes_written();
    report.cells_written += 1;
    writer_.reset();
    return true;
  }

 private:
  fs::path dir_;
  PcdWriterSettings settings_;
  std::unique_ptr<PcdWriter> writer_;
};

}  // namespace

Result<ExportReport> export_autoware(TileStore& store, const std::string& out_dir, const ExportSettings& s) {
  const auto t0 = std::chrono::steady_clock::now();
  ExportReport report;
  if (!(s.grid_m >= 1 && s.grid_m <= 10'000)) return InvalidArgument("--grid must be 1..10000 whole metres");
  if (s.box_m && !(s.box_m->min_x <= s.box_m->max_x && s.box_m->min_y <= s.box_m->max_y)) {
    return InvalidArgument("export box must have min <= max");
  }
  FLEETMAP_ASSIGN_OR_RETURN(report.map, store.map_info(s.map_name));
  const MapInfo& map = report.map;
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(map.tile_size_m));
  const double tile_m = map.tile_size_m;
  const double grid_m = s.grid_m;
  // Cells per tile side (grid divides the tile) or tiles per cell side (a multiple).
  const bool cells_of_tiles = grid_m >= tile_m;
  const double ratio = cells_of_tiles ? grid_m / tile_m : tile_m / grid_m;
  const long long k = std::llround(ratio);
  if (k < 1 || std::abs(ratio - static_cast<double>(k)) > 1e-9) {
    return InvalidArgument("--grid " + std::to_string(s.grid_m) + " m must be a multiple of the map's tile size (" +
                           std::to_string(tile_m) + " m) or divide it");
  }

  std::error_code ec;
  const fs::path out(out_dir);
  if (fs::exists(out, ec)) return AlreadyExists(out_dir + " exists already; give a new directory");
  PartialDirectory partial(fs::path(out_dir + ".partial"));
  fs::remove_all(partial.path(), ec);
  const fs::path cells_dir = partial.path() / kCellDirectory;
  fs::create_directories(cells_dir, ec);
  if (ec) return InvalidArgument("cannot create " + cells_dir.string() + ": " + ec.message());

  std::optional<TileKeyRange> range;
  if (s.box_m) {
    FLEETMAP_ASSIGN_OR_RETURN(range, grid.key_range(*s.box_m));
  }
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileVersionInfo> heads, store.list_heads(map.id, range));
  if (heads.size() > s.max_tiles) {
    return ResourceExhausted("export would read " + std::to_string(heads.size()) + " tiles (limit " +
                             std::to_string(s.max_tiles) + "); give a smaller box");
  }
  for (const TileVersionInfo& h : heads) {
    const Box2d b = grid.bounds(h.key);
    const double reach = std::max({std::abs(b.min_x), std::abs(b.max_x), std::abs(b.min_y), std::abs(b.max_y)});
    if (reach > kFloatLimitM) {
      return FailedPrecondition("tile " + std::to_string(h.key.ix) + "," + std::to_string(h.key.iy) +
                                " reaches beyond +-16384 m of the origin, where Autoware's float coordinates round "
                                "by more than 0.5 mm; export a --box nearer the origin");
    }
  }

  // Tiles in the order of their cell, so that each cell is written in one go.
  auto cell_of_tile = [&](TileKey key) {
    const auto floor_div = [](long long a, long long b) { return a >= 0 ? a / b : -((-a + b - 1) / b); };
    return CellIndex{floor_div(key.ix, k), floor_div(key.iy, k)};
  };
  if (cells_of_tiles) {
    std::stable_sort(heads.begin(), heads.end(), [&](const TileVersionInfo& a, const TileVersionInfo& b) {
      return cell_of_tile(a.key) < cell_of_tile(b.key);
    });
  }

  PcdWriterSettings ws;
  ws.double_xyz = false;
  ws.with_intensity = true;
  ws.comments.push_back("fleetmap export-autoware map=" + map.name + " frame=LocalCartesian (z from height 0)");
  CellMetadata metadata;
  metadata.x_resolution_m = grid_m;
  metadata.y_resolution_m = grid_m;
  auto record = [&](const CellIndex& c) {
    metadata.cells.push_back(
        {cell_file_name(c, s.grid_m), static_cast<double>(c.cx * s.grid_m), static_cast<double>(c.cy * s.grid_m)});
  };

  const double z_shift_m = map.origin.alt_m;  // Autoware's frame starts at height 0
  CellOutput cell(cells_dir, ws);
  std::optional<CellIndex> open_cell;
  // grid < tile: the k x k cells of one tile, filled from that tile alone.
  std::vector<std::vector<SourcePoint>> sub(cells_of_tiles ? 1 : static_cast<std::size_t>(k * k));
  for (const TileVersionInfo& h : heads) {
    FLEETMAP_ASSIGN_OR_RETURN(TileBlob blob, store.read_head(map.id, h.key));
    auto decoded = decode_tile(blob.bytes);
    if (!decoded.ok()) {
      return decoded.status().with_context("tile " + std::to_string(h.key.ix) + "," + std::to_string(h.key.iy));
    }
    const TileCloud& cloud = decoded.value();
    const Eigen::Vector3d o = grid.origin(h.key);
    for (auto& v : sub) v.clear();
    for (const TilePoint& tp : cloud.points) {
      SourcePoint p;
      p.x = o.x() + static_cast<double>(tp.x_m);
      p.y = o.y() + static_cast<double>(tp.y_m);
      p.z = static_cast<double>(tp.z_m) + z_shift_m;
      p.intensity = tp.intensity;
      if (s.box_m && !s.box_m->contains(p.x, p.y)) continue;
      std::size_t slot = 0;
      if (!cells_of_tiles) {
        // Tile-relative coordinates pick the sub-cell; clamped for a point on the tile's far edge.
        const long long sx =
            std::clamp<long long>(static_cast<long long>(std::floor(static_cast<double>(tp.x_m) / grid_m)), 0, k - 1);
        const long long sy =
            std::clamp<long long>(static_cast<long long>(std::floor(static_cast<double>(tp.y_m) / grid_m)), 0, k - 1);
        slot = static_cast<std::size_t>(sy * k + sx);
      }
      sub[slot].push_back(p);
    }
    report.tiles_read += 1;
    if (cells_of_tiles) {
      const CellIndex c = cell_of_tile(h.key);
      if (open_cell && (*open_cell < c || c < *open_cell)) {
        FLEETMAP_ASSIGN_OR_RETURN(bool had_points, cell.finish(report));
        if (had_points) record(*open_cell);
      }
      open_cell = c;
      FLEETMAP_RETURN_IF_ERROR(cell.write(cell_file_name(c, s.grid_m), sub[0]));
      continue;
    }
    for (long long sy = 0; sy < k; ++sy) {
      for (long long sx = 0; sx < k; ++sx) {
        const CellIndex c{h.key.ix * k + sx, h.key.iy * k + sy};
        FLEETMAP_RETURN_IF_ERROR(cell.write(cell_file_name(c, s.grid_m), sub[static_cast<std::size_t>(sy * k + sx)]));
        FLEETMAP_ASSIGN_OR_RETURN(bool had_points, cell.finish(report));
        if (had_points) record(c);
      }
    }
  }
  if (open_cell) {
    FLEETMAP_ASSIGN_OR_RETURN(bool had_points, cell.finish(report));
    if (had_points) record(*open_cell);
  }

  FLEETMAP_ASSIGN_OR_RETURN(const std::string metadata_text, metadata_yaml(metadata));
  FLEETMAP_RETURN_IF_ERROR(write_text(partial.path() / kMetadataFile, metadata_text));
  ProjectorInfo projector;
  projector.type = ProjectorType::kLocalCartesian;
  projector.latitude_deg = map.origin.lat_deg;
  projector.longitude_deg = map.origin.lon_deg;
  projector.altitude_m = map.origin.alt_m;
  FLEETMAP_RETURN_IF_ERROR(write_text(partial.path() / kProjectorInfoFile, projector_info_yaml(projector)));
  fs::rename(partial.path(), out, ec);
  if (ec) return Internal("cannot rename " + partial.path().string() + " to " + out_dir + ": " + ec.message());
  partial.committed();
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace fleetmap::autoware
