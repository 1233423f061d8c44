#include "tools/autoware/autoware_layout.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <set>
#include <sstream>
#include <utility>

namespace fleetmap::autoware {

namespace {

namespace fs = std::filesystem;

bool is_whole(double v) { return std::abs(v - std::round(v)) < 1e-9 && std::abs(v) < 9e15; }

// Whole numbers as "20.0" (a float to YAML, as Autoware's examples write
// resolutions), others with every digit.
std::string number_text(double v) {
  std::ostringstream s;
  if (is_whole(v)) {
    s << std::llround(v) << ".0";
  } else {
    s.precision(17);
    s << v;
  }
  return s.str();
}

Result<YAML::Node> load_yaml(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return NotFound("no " + fs::path(path).filename().string() + " at " + path);
  const std::uintmax_t bytes = fs::file_size(path, ec);
  if (ec || bytes > kMaxYamlBytes) {
    return InvalidArgument(path + ": larger than " + std::to_string(kMaxYamlBytes >> 20) + " MiB");
  }
  try {
    YAML::Node root = YAML::LoadFile(path);
    if (!root.IsMap()) return InvalidArgument(path + ": expected a YAML mapping at the top");
    return root;
  } catch (const YAML::Exception& e) {
    return InvalidArgument(path + ": not valid YAML: " + e.what());
  }
}

// A finite number under `key`, or an error naming the file and the key.
Result<double> number_at(const YAML::Node& root, const std::string& key, const std::string& path) {
  const YAML::Node node = root[key];
  if (!node) return InvalidArgument(path + ": missing key '" + key + "'");
  double v = 0.0;
  if (!node.IsScalar() || !YAML::convert<double>::decode(node, v) || !std::isfinite(v)) {
    return InvalidArgument(path + ": '" + key + "' must be a number");
  }
  return v;
}

Result<std::string> string_at(const YAML::Node& root, const std::string& key, const std::string& path) {
  const YAML::Node node = root[key];
  if (!node) return InvalidArgument(path + ": missing key '" + key + "'");
  if (!node.IsScalar()) return InvalidArgument(path + ": '" + key + "' must be a string");
  return node.Scalar();
}

}  // namespace

const char* projector_type_name(ProjectorType type) {
  switch (type) {
    case ProjectorType::kLocal: return "Local";
    case ProjectorType::kLocalCartesian: return "LocalCartesian";
    case ProjectorType::kLocalCartesianUTM: return "LocalCartesianUTM";
    case ProjectorType::kMgrs: return "MGRS";
    case ProjectorType::kTransverseMercator: return "TransverseMercator";
  }
  return "?";
}

Result<std::string> metadata_yaml(const CellMetadata& metadata) {
  std::ostringstream out;
  out << "x_resolution: " << number_text(metadata.x_resolution_m) << "\n"
      << "y_resolution: " << number_text(metadata.y_resolution_m) << "\n";
  for (const CellEntry& c : metadata.cells) {
    if (!is_whole(c.x_min_m) || !is_whole(c.y_min_m)) {
      return InvalidArgument("cell " + c.file + ": Autoware reads a cell's corner as integers, got " +
                             std::to_string(c.x_min_m) + ", " + std::to_string(c.y_min_m));
    }
    out << c.file << ": [" << std::llround(c.x_min_m) << ", " << std::llround(c.y_min_m) << "]\n";
  }
  return out.str();
}

std::string projector_info_yaml(const ProjectorInfo& info) {
  std::ostringstream out;
  out.precision(12);
  out << "projector_type: " << projector_type_name(info.type) << "\n";
  if (info.type == ProjectorType::kLocal) return out.str();
  out << "vertical_datum: " << info.vertical_datum << "\n"
      << "map_origin:\n"
      << "  latitude: " << info.latitude_deg << "  # [deg]\n"
      << "  longitude: " << info.longitude_deg
      << "  # [deg]\n"
      // Autoware's loader sets the altitude to 0; fleetmap reads it back as its map origin's.
      << "  altitude: " << info.altitude_m << "  # [m], ellipsoidal; Autoware's frame starts at height 0\n";
  return out.str();
}

Result<CellMetadata> read_metadata(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const YAML::Node root, load_yaml(path));
  CellMetadata m;
  FLEETMAP_ASSIGN_OR_RETURN(m.x_resolution_m, number_at(root, "x_resolution", path));
  FLEETMAP_ASSIGN_OR_RETURN(m.y_resolution_m, number_at(root, "y_resolution", path));
  for (double r : {m.x_resolution_m, m.y_resolution_m}) {
    if (!(r > 0.0 && r <= kMaxResolutionM)) {
      return InvalidArgument(path + ": x_resolution and y_resolution must be in (0, 10000] m, got " +
                             std::to_string(r));
    }
  }
  std::set<std::pair<long long, long long>> seen;
  for (const auto& entry : root) {
    const std::string key = entry.first.as<std::string>("");
    if (key == "x_resolution" || key == "y_resolution") continue;
    if (m.cells.size() >= kMaxCells) {
      return ResourceExhausted(path + ": more than " + std::to_string(kMaxCells) + " cells");
    }
    if (key.empty() || key.find('/') != std::string::npos || key.find('\\') != std::string::npos || key == "." ||
        key == "..") {
      return InvalidArgument(path + ": '" + key + "' is not a bare PCD file name");
    }
    const YAML::Node v = entry.second;
    CellEntry c;
    c.file = key;
    if (!v.IsSequence() || v.size() != 2 || !YAML::convert<double>::decode(v[0], c.x_min_m) ||
        !YAML::convert<double>::decode(v[1], c.y_min_m) || !std::isfinite(c.x_min_m) || !std::isfinite(c.y_min_m)) {
      return InvalidArgument(path + ": '" + key + "' must be [x_min, y_min], two numbers");
    }
    // On one grid: every corner a whole number of cells from the first one's.
    if (!m.cells.empty()) {
      const double gx = (c.x_min_m - m.cells.front().x_min_m) / m.x_resolution_m;
      const double gy = (c.y_min_m - m.cells.front().y_min_m) / m.y_resolution_m;
      if (std::abs(gx - std::round(gx)) > 1e-6 || std::abs(gy - std::round(gy)) > 1e-6) {
        return InvalidArgument(path + ": the cell of '" + key + "' at [" + std::to_string(c.x_min_m) + ", " +
                               std::to_string(c.y_min_m) + "] is not on the grid of '" + m.cells.front().file +
                               "' with x_resolution " + std::to_string(m.x_resolution_m) + " and y_resolution " +
                               std::to_string(m.y_resolution_m) + " (cells overlap)");
      }
    }
    const auto index =
        std::make_pair(std::llround(c.x_min_m / m.x_resolution_m), std::llround(c.y_min_m / m.y_resolution_m));
    if (!seen.insert(index).second) {
      return InvalidArgument(path + ": '" + key + "' lies on a cell that another file already covers");
    }
    m.cells.push_back(std::move(c));
  }
  if (m.cells.empty()) return InvalidArgument(path + ": lists no PCD file");
  return m;
}

Result<ProjectorInfo> read_projector_info(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const YAML::Node root, load_yaml(path));
  ProjectorInfo info;
  FLEETMAP_ASSIGN_OR_RETURN(const std::string type, string_at(root, "projector_type", path));
  bool known = false;
  for (ProjectorType t : {ProjectorType::kLocal, ProjectorType::kLocalCartesian, ProjectorType::kLocalCartesianUTM,
                          ProjectorType::kMgrs, ProjectorType::kTransverseMercator}) {
    if (type == projector_type_name(t)) {
      info.type = t;
      known = true;
    }
  }
  if (!known) {
    return InvalidArgument(path + ": unknown projector_type '" + type +
                           "' (Autoware's are Local, LocalCartesian, LocalCartesianUTM, MGRS, TransverseMercator)");
  }
  if (info.type == ProjectorType::kLocal || info.type == ProjectorType::kMgrs) return info;
  FLEETMAP_ASSIGN_OR_RETURN(info.vertical_datum, string_at(root, "vertical_datum", path));
  const YAML::Node origin = root["map_origin"];
  if (!origin || !origin.IsMap()) return InvalidArgument(path + ": missing map_origin (latitude, longitude)");
  FLEETMAP_ASSIGN_OR_RETURN(info.latitude_deg, number_at(origin, "latitude", path));
  FLEETMAP_ASSIGN_OR_RETURN(info.longitude_deg, number_at(origin, "longitude", path));
  if (origin["altitude"]) {
    FLEETMAP_ASSIGN_OR_RETURN(info.altitude_m, number_at(origin, "altitude", path));
  }
  if (std::abs(info.latitude_deg) > 90.0 || std::abs(info.longitude_deg) > 180.0) {
    return InvalidArgument(path + ": map_origin out of range");
  }
  return info;
}

}  // namespace fleetmap::autoware
