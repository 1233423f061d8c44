// Autoware's divided point-cloud map, as its loaders read it (docs/autoware.md):
//
//   DIR/pointcloud_map.pcd/<cell>.pcd   one PCD per grid cell (a directory)
//   DIR/pointcloud_map_metadata.yaml    x_resolution, y_resolution, and per
//                                       file name its cell's [x_min, y_min]
//   DIR/map_projector_info.yaml         projector_type and map_origin
//
// The metadata follows autoware_map_loader's README ("Metadata structure"):
// the cell of `A.pcd: [1200, 2500]` is 1200 <= x < 1200 + x_resolution,
// 2500 <= y < 2500 + y_resolution; its loader reads the corners as integers.
// The projector info follows autoware_map_projection_loader's README; its
// loader ignores map_origin.altitude (the frame's origin is at height 0).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap::autoware {

inline constexpr const char* kMetadataFile = "pointcloud_map_metadata.yaml";
inline constexpr const char* kProjectorInfoFile = "map_projector_info.yaml";
inline constexpr const char* kCellDirectory = "pointcloud_map.pcd";

// Limits on what a reader accepts: a metadata file is a list of cells, not a map.
inline constexpr std::uint64_t kMaxYamlBytes = std::uint64_t{64} << 20;
inline constexpr std::size_t kMaxCells = 1'000'000;
inline constexpr double kMaxResolutionM = 10'000.0;

struct CellEntry {
  std::string file;  // a bare file name, as Autoware matches it
  double x_min_m = 0.0, y_min_m = 0.0;
};

struct CellMetadata {
  double x_resolution_m = 20.0, y_resolution_m = 20.0;
  std::vector<CellEntry> cells;
};

// The projector types fleetmap reads and writes: Autoware's names.
enum class ProjectorType { kLocal, kLocalCartesian, kLocalCartesianUTM, kMgrs, kTransverseMercator };
const char* projector_type_name(ProjectorType type);

struct ProjectorInfo {
  ProjectorType type = ProjectorType::kLocalCartesian;
  std::string vertical_datum = "WGS84";
  double latitude_deg = 0.0, longitude_deg = 0.0, altitude_m = 0.0;
};

// The YAML texts. The metadata's corners are written as integers (Autoware's
// loader parses them as int): kInvalidArgument for a corner that is not one.
Result<std::string> metadata_yaml(const CellMetadata& metadata);
std::string projector_info_yaml(const ProjectorInfo& info);

// Readers (yaml-cpp). Errors name the file: kNotFound when it is missing,
// kInvalidArgument for bad YAML, a missing or mistyped key, a file name with
// a path in it, a resolution out of (0, 10 km], two files on one cell, or a
// cell off the grid the first cell and the resolutions define.
Result<CellMetadata> read_metadata(const std::string& path);
Result<ProjectorInfo> read_projector_info(const std::string& path);

}  // namespace fleetmap::autoware
