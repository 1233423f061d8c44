#include "tools/autoware/autoware_import.hpp"

#include <cmath>
#include <filesystem>
#include <memory>
#include <vector>

#include "mapserver/map_frame.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "tools/autoware/autoware_layout.hpp"

namespace fleetmap::autoware {

namespace {

namespace fs = std::filesystem;

// Slack for a point on its cell's edge after float rounding.
constexpr double kCellSlackM = 0.01;

// Where the cell PCDs are: Autoware's pointcloud_map.pcd/ directory, else
// pointcloud_map/, else beside the metadata.
fs::path cell_directory(const fs::path& dir) {
  std::error_code ec;
  for (const char* name : {kCellDirectory, "pointcloud_map"}) {
    if (fs::is_directory(dir / name, ec)) return dir / name;
  }
  return dir;
}

// The listed PCDs as one PointStream, one file open at a time; every point
// is checked against its file's cell.
class CellChainStream final : public PointStream {
 public:
  static Result<std::unique_ptr<CellChainStream>> open(const fs::path& cells_dir, const CellMetadata& metadata) {
    std::unique_ptr<CellChainStream> s(new CellChainStream(metadata));
    s->info_.path = cells_dir.string();
    s->info_.format = "autoware divided pcd";
    std::error_code ec;
    std::size_t missing = 0;
    std::string first_missing;
    for (const CellEntry& c : metadata.cells) {
      const fs::path p = cells_dir / c.file;
      if (!fs::is_regular_file(p, ec)) {
        if (missing++ == 0) first_missing = p.string();
        continue;
      }
      s->paths_.push_back(p.string());
    }
    if (missing > 0) {
      return NotFound(std::string(kMetadataFile) + " lists " + std::to_string(missing) + " PCD file(s) that " +
                      cells_dir.string() + " does not hold, first " + first_missing);
    }
    // Headers checked up front, so that a bad file fails before any point is read.
    for (const std::string& p : s->paths_) {
      auto reader = PcdStreamReader::open(p);
      if (!reader.ok()) return reader.status().with_context(p);
      const PointStreamInfo& i = (*reader)->info();
      s->info_.declared_points += i.declared_points;
      s->info_.file_bytes += i.file_bytes;
      s->info_.has_intensity = s->info_.has_intensity || i.has_intensity;
      s->info_.double_xyz = s->info_.double_xyz || i.double_xyz;
    }
    return s;
  }

  const PointStreamInfo& info() const override { return info_; }
  std::uint64_t bytes_consumed() const override { return bytes_done_ + (current_ ? current_->bytes_consumed() : 0); }

  Result<std::size_t> read(SourcePoint* out, std::size_t capacity) override {
    for (;;) {
      if (!current_) {
        if (next_file_ == paths_.size()) break;
        auto reader = PcdStreamReader::open(paths_[next_file_]);
        if (!reader.ok()) return reader.status().with_context(paths_[next_file_]);
        current_ = std::move(*reader);
        cell_ = &metadata_.cells[next_file_];
        ++next_file_;
      }
      auto n = current_->read(out, capacity);
      if (!n.ok()) return n.status().with_context(current_->info().path);
      if (*n == 0) {
        bytes_done_ += current_->bytes_consumed();
        current_.reset();
        continue;
      }
      FLEETMAP_RETURN_IF_ERROR(check_in_cell(out, *n));
      return *n;
    }
    return std::size_t{0};
  }

 private:
  explicit CellChainStream(const CellMetadata& metadata) : metadata_(metadata) {}

  Status check_in_cell(const SourcePoint* points, std::size_t n) const {
    const double x0 = cell_->x_min_m - kCellSlackM, x1 = cell_->x_min_m + metadata_.x_resolution_m + kCellSlackM;
    const double y0 = cell_->y_min_m - kCellSlackM, y1 = cell_->y_min_m + metadata_.y_resolution_m + kCellSlackM;
    for (std::size_t i = 0; i < n; ++i) {
      const SourcePoint& p = points[i];
      // NaN points pass: the importer's policy skips them.
      if (p.x < x0 || p.x > x1 || p.y < y0 || p.y > y1) {
        return InvalidArgument("point (" + std::to_string(p.x) + ", " + std::to_string(p.y) + ") of " + cell_->file +
                               " lies outside its cell [" + std::to_string(cell_->x_min_m) + ", " +
                               std::to_string(cell_->y_min_m) + "] + " + std::to_string(metadata_.x_resolution_m) +
                               " x " + std::to_string(metadata_.y_resolution_m) + " m of " + kMetadataFile +
                               " (do x_resolution and y_resolution match the files?)");
      }
    }
    return Status::Ok();
  }

  const CellMetadata metadata_;
  PointStreamInfo info_;
  std::vector<std::string> paths_;
  std::size_t next_file_ = 0;
  std::unique_ptr<PcdStreamReader> current_;
  const CellEntry* cell_ = nullptr;
  std::uint64_t bytes_done_ = 0;
};

}  // namespace

Result<ImportReport> import_autoware(TileStore& store, const std::string& dir, const ImportSettings& s) {
  const fs::path root(dir);
  std::error_code ec;
  if (!fs::is_directory(root, ec)) return NotFound("no Autoware map directory at " + dir);
  FLEETMAP_ASSIGN_OR_RETURN(const ProjectorInfo projector, read_projector_info((root / kProjectorInfoFile).string()));
  FLEETMAP_ASSIGN_OR_RETURN(const CellMetadata metadata, read_metadata((root / kMetadataFile).string()));

  ImportReport report;
  report.projector_type = projector_type_name(projector.type);
  report.cells = metadata.cells.size();
  fleetmap::ImportSettings is;
  is.map_name = s.map_name;
  is.tile_size_m = s.tile_size_m;
  is.voxel_m = s.voxel_m;
  is.merge_existing = s.merge_existing;
  is.partition = s.partition;
  is.author = s.author;
  is.message = "import-autoware " + dir;

  if (projector.type == ProjectorType::kMgrs || projector.type == ProjectorType::kTransverseMercator) {
    return Unimplemented(std::string("projector_type ") + report.projector_type +
                         " is not read by fleetmap; give the map as LocalCartesian or LocalCartesianUTM");
  }
  if (projector.type != ProjectorType::kLocal && projector.vertical_datum != "WGS84") {
    return Unimplemented("vertical_datum " + projector.vertical_datum +
                         ": fleetmap's heights are ellipsoidal (WGS84); geoid heights are not converted");
  }
  GeoOrigin origin;
  if (projector.type == ProjectorType::kLocal) {
    if (!s.origin) {
      return FailedPrecondition("projector_type Local has no georeference: give the map origin (--origin LAT,LON,ALT)");
    }
    origin = *s.origin;
  } else {
    origin = GeoOrigin{projector.latitude_deg, projector.longitude_deg, projector.altitude_m};
    // An existing map keeps its origin altitude: Autoware's frame does not carry one.
    auto existing = store.map_info(s.map_name);
    if (existing.ok() && std::abs(existing->origin.lat_deg - origin.lat_deg) <= 1e-9 &&
        std::abs(existing->origin.lon_deg - origin.lon_deg) <= 1e-9) {
      origin.alt_m = existing->origin.alt_m;
    }
  }
  is.origin = origin;
  switch (projector.type) {
    case ProjectorType::kLocal: is.frame = InputFrame::kEnu; break;
    case ProjectorType::kLocalCartesian:
      is.frame = InputFrame::kEnu;
      is.offset_m = Eigen::Vector3d(0.0, 0.0, -origin.alt_m);
      break;
    case ProjectorType::kLocalCartesianUTM: {
      FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(origin));
      FLEETMAP_ASSIGN_OR_RETURN(UtmCoordinate at_origin, frame.to_utm(Eigen::Vector3d::Zero()));
      is.frame = InputFrame::kUtm;
      is.utm_zone = at_origin.zone;
      is.utm_northern = at_origin.northern;
      is.offset_m = Eigen::Vector3d(at_origin.easting_m, at_origin.northing_m, 0.0);
      break;
    }
    default: break;
  }

  FLEETMAP_ASSIGN_OR_RETURN(auto stream, CellChainStream::open(cell_directory(root), metadata));
  FLEETMAP_ASSIGN_OR_RETURN(report.import, import_points(store, *stream, is));
  return report;
}

}  // namespace fleetmap::autoware
