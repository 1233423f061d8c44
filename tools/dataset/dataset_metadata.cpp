#include "tools/dataset/dataset_metadata.hpp"

#include <cmath>
#include <nlohmann/json.hpp>

#include "mapserver/map_frame.hpp"

namespace fleetmap::dataset {

namespace {

using nlohmann::json;

// An antenna further from base than a vehicle is long is a unit or frame mistake.
constexpr double kMaxLeverArmM = 20.0;

json extrinsic_to_json(const Extrinsic& e) {
  const Eigen::Quaterniond q = e.rotation.normalized();
  return json{{"translation_m", {e.translation_m.x(), e.translation_m.y(), e.translation_m.z()}},
              {"rotation_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
}

// A small cursor over the parsed document that turns a missing or mistyped
// key into an error naming the file and the key path ("gnss.rates.imu_hz").
class JsonReader {
 public:
  explicit JsonReader(std::string source) : source_(std::move(source)) {}

  Status error(const std::string& key, const std::string& what) const {
    return InvalidArgument(source_ + ": key '" + key + "': " + what);
  }

  Result<const json*> member(const json& obj, const std::string& key, const std::string& path) const {
    if (!obj.is_object()) return error(path, "parent is not an object");
    auto it = obj.find(key);
    if (it == obj.end()) return error(path, "missing");
    return &*it;
  }

  Result<double> number(const json& obj, const std::string& key, const std::string& path) const {
    FLEETMAP_ASSIGN_OR_RETURN(const json* v, member(obj, key, path));
    if (!v->is_number()) return error(path, "expected a number");
    const double d = v->get<double>();
    if (!std::isfinite(d)) return error(path, "not finite");
    return d;
  }

  double number_or(const json& obj, const std::string& key, double fallback) const {
    auto it = obj.find(key);
    return (it != obj.end() && it->is_number()) ? it->get<double>() : fallback;
  }

  // get_ptr rather than value()/get<bool>(): GCC 12 warns falsely through the latter.
  bool bool_or(const json& obj, const std::string& key, bool fallback) const {
    auto it = obj.find(key);
    if (it == obj.end() || !it->is_boolean()) return fallback;
    const bool* b = it->get_ptr<const bool*>();
    return b != nullptr ? *b : fallback;
  }

  // Seeds are exact 64-bit integers (a double would round them beyond 2^53).
  std::uint64_t u64_or(const json& obj, const std::string& key, std::uint64_t fallback) const {
    auto it = obj.find(key);
    if (it == obj.end() || !it->is_number_unsigned()) return fallback;
    const auto* v = it->get_ptr<const json::number_unsigned_t*>();
    return v != nullptr ? *v : fallback;
  }

  Result<std::vector<double>> numbers(const json& obj, const std::string& key, const std::string& path,
                                      std::size_t expected_size) const {
    FLEETMAP_ASSIGN_OR_RETURN(const json* v, member(obj, key, path));
    if (!v->is_array()) return error(path, "expected an array");
    if (expected_size != 0 && v->size() != expected_size) {
      return error(path, "expected " + std::to_string(expected_size) + " numbers, got " + std::to_string(v->size()));
    }
    std::vector<double> out;
    for (const auto& e : *v) {
      if (!e.is_number()) return error(path, "expected only numbers");
      out.push_back(e.get<double>());
    }
    return out;
  }

  Result<Extrinsic> extrinsic(const json& obj, const std::string& key) const {
    FLEETMAP_ASSIGN_OR_RETURN(const json* e, member(obj, key, key));
    FLEETMAP_ASSIGN_OR_RETURN(auto t, numbers(*e, "translation_m", key + ".translation_m", 3));
    FLEETMAP_ASSIGN_OR_RETURN(auto q, numbers(*e, "rotation_xyzw", key + ".rotation_xyzw", 4));
    Extrinsic out;
    out.translation_m = Eigen::Vector3d(t[0], t[1], t[2]);
    out.rotation = Eigen::Quaterniond(q[3], q[0], q[1], q[2]);
    if (std::abs(out.rotation.norm() - 1.0) > 1e-6) return error(key + ".rotation_xyzw", "not a unit quaternion");
    return out;
  }

 private:
  std::string source_;
};

}  // namespace

Eigen::Isometry3d Extrinsic::as_isometry() const {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = rotation.normalized().toRotationMatrix();
  T.translation() = translation_m;
  return T;
}

int LidarRingModel::points_per_ring() const {
  return azimuth_resolution_deg > 0.0 ? static_cast<int>(std::lround(360.0 / azimuth_resolution_deg)) : 0;
}

LidarRingModel make_16_beam_ring_model() {
  LidarRingModel m;
  m.model = "16-beam, +-15 deg, 2 deg spacing (VLP-16-like)";
  for (int i = 0; i < 16; ++i) m.elevations_deg.push_back(-15.0 + 2.0 * i);
  m.azimuth_resolution_deg = 0.2;
  m.min_range_m = 0.5;
  m.max_range_m = 100.0;
  m.sweep_period_s = 0.1;
  return m;
}

std::string metadata_to_json(const DatasetMetadata& m) {
  json noise = json::object();
  for (const auto& [sensor, params] : m.noise) {
    json p = json::object();
    for (const auto& [name, value] : params) p[name] = value;
    noise[sensor] = p;
  }
  json extrinsics{{"lidar_to_base", extrinsic_to_json(m.lidar_to_base)},
                  {"imu_to_base", extrinsic_to_json(m.imu_to_base)}};
  // Only when set: datasets without a lever arm keep their bytes.
  if (!m.gnss_antenna_in_base_m.isZero(0.0)) {
    const Eigen::Vector3d& a = m.gnss_antenna_in_base_m;
    extrinsics["gnss_antenna_in_base_m"] = {a.x(), a.y(), a.z()};
  }
  json doc{
      {"format", "fleetmap-dataset"},
      {"format_version", m.format_version},
      {"description", m.description},
      {"origin", {{"lat_deg", m.origin.lat_deg}, {"lon_deg", m.origin.lon_deg}, {"alt_m", m.origin.alt_m}}},
      {"frame", "enu"},
      {"start_unix_s", m.start_unix_s},
      {"duration_s", m.duration_s},
      {"rates_hz",
       {{"lidar", m.rates.lidar_hz},
        {"imu", m.rates.imu_hz},
        {"gnss", m.rates.gnss_hz},
        {"wheel", m.rates.wheel_hz},
        {"ground_truth", m.rates.ground_truth_hz}}},
      {"extrinsics", extrinsics},
      {"lidar",
       {{"model", m.lidar.model},
        {"ring_elevations_deg", m.lidar.elevations_deg},
        {"azimuth_resolution_deg", m.lidar.azimuth_resolution_deg},
        {"min_range_m", m.lidar.min_range_m},
        {"max_range_m", m.lidar.max_range_m},
        {"sweep_period_s", m.lidar.sweep_period_s}}},
      {"noise", noise},
      {"scenario",
       {{"simulated", m.scenario.simulated},
        {"seed", m.scenario.seed},
        {"world_seed", m.scenario.world_seed},
        {"laps", m.scenario.laps},
        {"corrupt_regions", m.scenario.corrupt_regions},
        {"changed_regions", m.scenario.changed_regions},
        {"actors", m.scenario.actors},
        {"route_length_m", m.scenario.route_length_m}}},
  };
  return doc.dump(2) + "\n";
}

Result<DatasetMetadata> metadata_from_json(const std::string& text, const std::string& source) {
  json doc = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) return InvalidArgument(source + ": not valid JSON");
  if (!doc.is_object()) return InvalidArgument(source + ": expected a JSON object");
  const JsonReader r(source);
  const auto format = doc.find("format");
  if (format == doc.end() || !format->is_string() || *format->get_ptr<const std::string*>() != "fleetmap-dataset") {
    return r.error("format", "expected \"fleetmap-dataset\"");
  }
  DatasetMetadata m;
  FLEETMAP_ASSIGN_OR_RETURN(const double version, r.number(doc, "format_version", "format_version"));
  m.format_version = static_cast<int>(version);
  if (m.format_version > kDatasetFormatVersion || m.format_version < 1) {
    return r.error("format_version", "unsupported version " + std::to_string(m.format_version) +
                                         " (this build reads up to " + std::to_string(kDatasetFormatVersion) + ")");
  }
  if (auto it = doc.find("description"); it != doc.end() && it->is_string()) m.description = it->get<std::string>();
  // The map frame is east-north-up; nothing converts another convention.
  if (auto it = doc.find("frame"); it != doc.end() && (!it->is_string() || it->get<std::string>() != "enu")) {
    return r.error("frame", "expected \"enu\" (east-north-up; other frames are not supported), got " + it->dump());
  }

  FLEETMAP_ASSIGN_OR_RETURN(const json* origin, r.member(doc, "origin", "origin"));
  FLEETMAP_ASSIGN_OR_RETURN(m.origin.lat_deg, r.number(*origin, "lat_deg", "origin.lat_deg"));
  FLEETMAP_ASSIGN_OR_RETURN(m.origin.lon_deg, r.number(*origin, "lon_deg", "origin.lon_deg"));
  FLEETMAP_ASSIGN_OR_RETURN(m.origin.alt_m, r.number(*origin, "alt_m", "origin.alt_m"));
  m.start_unix_s = r.number_or(doc, "start_unix_s", 0.0);
  FLEETMAP_ASSIGN_OR_RETURN(m.duration_s, r.number(doc, "duration_s", "duration_s"));

  FLEETMAP_ASSIGN_OR_RETURN(const json* rates, r.member(doc, "rates_hz", "rates_hz"));
  FLEETMAP_ASSIGN_OR_RETURN(m.rates.lidar_hz, r.number(*rates, "lidar", "rates_hz.lidar"));
  FLEETMAP_ASSIGN_OR_RETURN(m.rates.imu_hz, r.number(*rates, "imu", "rates_hz.imu"));
  FLEETMAP_ASSIGN_OR_RETURN(m.rates.gnss_hz, r.number(*rates, "gnss", "rates_hz.gnss"));
  FLEETMAP_ASSIGN_OR_RETURN(m.rates.wheel_hz, r.number(*rates, "wheel", "rates_hz.wheel"));
  FLEETMAP_ASSIGN_OR_RETURN(m.rates.ground_truth_hz, r.number(*rates, "ground_truth", "rates_hz.ground_truth"));

  FLEETMAP_ASSIGN_OR_RETURN(const json* ext, r.member(doc, "extrinsics", "extrinsics"));
  FLEETMAP_ASSIGN_OR_RETURN(m.lidar_to_base, r.extrinsic(*ext, "lidar_to_base"));
  FLEETMAP_ASSIGN_OR_RETURN(m.imu_to_base, r.extrinsic(*ext, "imu_to_base"));
  if (ext->contains("gnss_antenna_in_base_m")) {
    FLEETMAP_ASSIGN_OR_RETURN(const auto a,
                              r.numbers(*ext, "gnss_antenna_in_base_m", "extrinsics.gnss_antenna_in_base_m", 3));
    m.gnss_antenna_in_base_m = {a[0], a[1], a[2]};
  }

  FLEETMAP_ASSIGN_OR_RETURN(const json* lidar, r.member(doc, "lidar", "lidar"));
  FLEETMAP_ASSIGN_OR_RETURN(m.lidar.elevations_deg,
                            r.numbers(*lidar, "ring_elevations_deg", "lidar.ring_elevations_deg", 0));
  FLEETMAP_ASSIGN_OR_RETURN(m.lidar.azimuth_resolution_deg,
                            r.number(*lidar, "azimuth_resolution_deg", "lidar.azimuth_resolution_deg"));
  FLEETMAP_ASSIGN_OR_RETURN(m.lidar.max_range_m, r.number(*lidar, "max_range_m", "lidar.max_range_m"));
  m.lidar.min_range_m = r.number_or(*lidar, "min_range_m", 0.0);
  m.lidar.sweep_period_s = r.number_or(*lidar, "sweep_period_s", 1.0 / m.rates.lidar_hz);
  if (auto it = lidar->find("model"); it != lidar->end() && it->is_string()) m.lidar.model = it->get<std::string>();

  if (auto it = doc.find("noise"); it != doc.end()) {
    if (!it->is_object()) return r.error("noise", "expected an object of objects");
    for (const auto& [sensor, params] : it->items()) {
      if (!params.is_object()) return r.error("noise." + sensor, "expected an object");
      for (const auto& [name, value] : params.items()) {
        if (!value.is_number()) return r.error("noise." + sensor + "." + name, "expected a number");
        m.noise[sensor][name] = value.get<double>();
      }
    }
  }
  if (auto it = doc.find("scenario"); it != doc.end() && it->is_object()) {
    const json& s = *it;
    m.scenario.simulated = r.bool_or(s, "simulated", false);
    m.scenario.seed = r.u64_or(s, "seed", 0);
    m.scenario.world_seed = r.u64_or(s, "world_seed", 0);
    m.scenario.laps = static_cast<int>(r.number_or(s, "laps", 1.0));
    m.scenario.corrupt_regions = static_cast<int>(r.number_or(s, "corrupt_regions", 0.0));
    m.scenario.changed_regions = static_cast<int>(r.number_or(s, "changed_regions", 0.0));
    m.scenario.actors = r.bool_or(s, "actors", false);
    m.scenario.route_length_m = r.number_or(s, "route_length_m", 0.0);
  }
  Status valid = validate_metadata(m);
  if (!valid.ok()) return valid.with_context(source);
  return m;
}

Status validate_metadata(const DatasetMetadata& m) {
  FLEETMAP_RETURN_IF_ERROR(validate_wgs84(Wgs84{m.origin.lat_deg, m.origin.lon_deg, m.origin.alt_m}));
  const std::pair<const char*, double> rates[] = {{"lidar", m.rates.lidar_hz},
                                                  {"imu", m.rates.imu_hz},
                                                  {"gnss", m.rates.gnss_hz},
                                                  {"wheel", m.rates.wheel_hz},
                                                  {"ground_truth", m.rates.ground_truth_hz}};
  for (const auto& [name, hz] : rates) {
    if (!(hz > 0.0) || !std::isfinite(hz)) return InvalidArgument(std::string("rate of ") + name + " must be > 0");
  }
  if (!(m.duration_s >= 0.0)) return InvalidArgument("duration_s must be >= 0");
  if (m.lidar.elevations_deg.empty() || m.lidar.elevations_deg.size() > 255) {
    return InvalidArgument("lidar.ring_elevations_deg must list 1..255 rings");
  }
  for (std::size_t i = 1; i < m.lidar.elevations_deg.size(); ++i) {
    if (!(m.lidar.elevations_deg[i] > m.lidar.elevations_deg[i - 1])) {
      return InvalidArgument("lidar.ring_elevations_deg must be strictly ascending (ring 0 = lowest)");
    }
  }
  if (!(m.lidar.max_range_m > 0.0)) return InvalidArgument("lidar.max_range_m must be > 0");
  if (!(m.lidar.azimuth_resolution_deg > 0.0)) return InvalidArgument("lidar.azimuth_resolution_deg must be > 0");
  for (const Extrinsic* e : {&m.lidar_to_base, &m.imu_to_base}) {
    if (!e->translation_m.allFinite() || std::abs(e->rotation.norm() - 1.0) > 1e-6) {
      return InvalidArgument("extrinsics must be finite with unit quaternions");
    }
  }
  if (!m.gnss_antenna_in_base_m.allFinite() || m.gnss_antenna_in_base_m.norm() > kMaxLeverArmM) {
    return InvalidArgument("extrinsics.gnss_antenna_in_base_m must be finite and within " +
                           std::to_string(static_cast<int>(kMaxLeverArmM)) + " m of base");
  }
  return Status::Ok();
}

}  // namespace fleetmap::dataset
