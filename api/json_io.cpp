#include "api/json_io.hpp"

#include <cmath>
#include <limits>

namespace fleetmap::api {
namespace {

using nlohmann::json;

// Small typed readers that turn a wrong or missing field into a clear Status
// instead of nlohmann's type_error exception.
template <typename T>
Status read_field(const json& j, const char* name, T& out, bool required) {
  const auto it = j.find(name);
  if (it == j.end() || it->is_null()) {
    return required ? InvalidArgument(std::string("missing field '") + name + "'") : Status::Ok();
  }
  if constexpr (std::is_same_v<T, std::string>) {
    if (!it->is_string()) return InvalidArgument(std::string("field '") + name + "' must be a string");
    out = it->template get<std::string>();
  } else if constexpr (std::is_same_v<T, bool>) {
    if (!it->is_boolean()) return InvalidArgument(std::string("field '") + name + "' must be a boolean");
    out = it->template get<bool>();
  } else if constexpr (std::is_floating_point_v<T>) {
    if (!it->is_number()) return InvalidArgument(std::string("field '") + name + "' must be a number");
    out = it->template get<T>();
    if (!std::isfinite(out)) return InvalidArgument(std::string("field '") + name + "' must be finite");
  } else {
    static_assert(std::is_integral_v<T>);
    if (!it->is_number_integer()) return InvalidArgument(std::string("field '") + name + "' must be an integer");
    if constexpr (std::is_unsigned_v<T>) {
      if (it->is_number_unsigned()) {
        out = static_cast<T>(it->template get<std::uint64_t>());
      } else {
        const auto v = it->template get<std::int64_t>();
        if (v < 0) return InvalidArgument(std::string("field '") + name + "' must be >= 0");
        out = static_cast<T>(v);
      }
    } else {
      if (it->is_number_unsigned() &&
          it->template get<std::uint64_t>() > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) {
        return InvalidArgument(std::string("field '") + name + "' is too large");
      }
      const auto v = it->template get<std::int64_t>();
      if (v < static_cast<std::int64_t>(std::numeric_limits<T>::min()) ||
          v > static_cast<std::int64_t>(std::numeric_limits<T>::max())) {
        return InvalidArgument(std::string("field '") + name + "' is out of range");
      }
      out = static_cast<T>(v);
    }
  }
  return Status::Ok();
}

Status read_key(const json& j, TileKey& key) {
  if (!j.is_object()) return InvalidArgument("expected a JSON object");
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "ix", key.ix, true));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "iy", key.iy, true));
  if (!key.valid()) return InvalidArgument("tile key out of range");
  return Status::Ok();
}

json optional_int(const std::optional<std::int64_t>& v) { return v ? json(*v) : json(nullptr); }

Status read_optional_int(const json& j, const char* name, std::optional<std::int64_t>& out) {
  const auto it = j.find(name);
  if (it == j.end() || it->is_null()) {
    out.reset();
    return Status::Ok();
  }
  std::int64_t v = 0;
  FLEETMAP_RETURN_IF_ERROR(read_field(j, name, v, true));
  out = v;
  return Status::Ok();
}

}  // namespace

json to_json(const TileKey& key) { return {{"ix", key.ix}, {"iy", key.iy}}; }

json to_json(const MapInfo& info) {
  return {{"id", info.id},
          {"name", info.name},
          {"frame", info.frame},
          {"origin", {{"lat_deg", info.origin.lat_deg}, {"lon_deg", info.origin.lon_deg}, {"alt_m", info.origin.alt_m}}},
          {"tile_size_m", info.tile_size_m},
          {"quantization_m", info.quantization_m},
          {"created_unix_ms", info.created_unix_ms},
          {"description", info.description}};
}

json to_json(const TileVersionInfo& info) {
  return {{"ix", info.key.ix},
          {"iy", info.key.iy},
          {"version", info.version},
          {"parent_version", optional_int(info.parent_version)},
          {"author", info.author},
          {"source", to_string(info.source)},
          {"state", to_string(info.state)},
          {"created_unix_ms", info.created_unix_ms},
          {"message", info.message},
          {"point_count", info.point_count},
          {"content_hash", info.content_hash},
          {"blob_bytes", info.blob_bytes},
          {"revision", optional_int(info.revision)},
          {"rollback_of", optional_int(info.rollback_of)},
          {"evidence_json", info.evidence_json}};
}

json to_json(const TileValidity& v) {
  return {{"ix", v.key.ix},
          {"iy", v.key.iy},
          {"score", v.score},
          {"flagged", v.flagged},
          {"evidence_json", v.evidence_json},
          {"updated_unix_ms", v.updated_unix_ms}};
}

json to_json(const MismatchReport& r) {
  return {{"id", r.id},
          {"report_uid", r.report_uid},
          {"ix", r.key.ix},
          {"iy", r.key.iy},
          {"robot_id", r.robot_id},
          {"observed_unix_ms", r.observed_unix_ms},
          {"received_unix_ms", r.received_unix_ms},
          {"tile_version", r.tile_version},
          {"points_in_tile", r.points_in_tile},
          {"inlier_ratio", r.inlier_ratio},
          {"unexplained_ratio", r.unexplained_ratio},
          {"free_space_violation_ratio", r.free_space_violation_ratio},
          {"pose_disagreement_m", r.pose_disagreement_m},
          {"pose_std_m", r.pose_std_m},
          {"author", r.author},
          {"detail_json", r.detail_json}};
}

json to_json(const ApiToken& t) {
  return {{"id", t.id},
          {"name", t.name},
          {"role", to_string(t.role)},
          {"created_unix_ms", t.created_unix_ms},
          {"revoked_unix_ms", optional_int(t.revoked_unix_ms)}};
}

Result<MapInfo> map_info_from_json(const json& j) {
  if (!j.is_object()) return InvalidArgument("map info must be a JSON object");
  MapInfo info;
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "id", info.id, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "name", info.name, true));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "frame", info.frame, false));
  const auto origin = j.find("origin");
  if (origin == j.end() || !origin->is_object()) return InvalidArgument("missing object 'origin'");
  FLEETMAP_RETURN_IF_ERROR(read_field(*origin, "lat_deg", info.origin.lat_deg, true));
  FLEETMAP_RETURN_IF_ERROR(read_field(*origin, "lon_deg", info.origin.lon_deg, true));
  FLEETMAP_RETURN_IF_ERROR(read_field(*origin, "alt_m", info.origin.alt_m, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "tile_size_m", info.tile_size_m, true));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "quantization_m", info.quantization_m, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "created_unix_ms", info.created_unix_ms, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "description", info.description, false));
  return info;
}

Result<TileVersionInfo> version_info_from_json(const json& j) {
  if (!j.is_object()) return InvalidArgument("version info must be a JSON object");
  TileVersionInfo info;
  FLEETMAP_RETURN_IF_ERROR(read_key(j, info.key));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "version", info.version, true));
  FLEETMAP_RETURN_IF_ERROR(read_optional_int(j, "parent_version", info.parent_version));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "author", info.author, false));
  std::string source = "survey", state = "published";
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "source", source, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "state", state, false));
  const auto parsed_source = parse_version_source(source);
  const auto parsed_state = parse_version_state(state);
  if (!parsed_source) return InvalidArgument("unknown version source '" + source + "'");
  if (!parsed_state) return InvalidArgument("unknown version state '" + state + "'");
  info.source = *parsed_source;
  info.state = *parsed_state;
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "created_unix_ms", info.created_unix_ms, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "message", info.message, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "point_count", info.point_count, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "content_hash", info.content_hash, true));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "blob_bytes", info.blob_bytes, false));
  FLEETMAP_RETURN_IF_ERROR(read_optional_int(j, "revision", info.revision));
  FLEETMAP_RETURN_IF_ERROR(read_optional_int(j, "rollback_of", info.rollback_of));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "evidence_json", info.evidence_json, false));
  return info;
}

Result<TileValidity> validity_from_json(const json& j) {
  TileValidity v;
  FLEETMAP_RETURN_IF_ERROR(read_key(j, v.key));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "score", v.score, true));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "flagged", v.flagged, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "evidence_json", v.evidence_json, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "updated_unix_ms", v.updated_unix_ms, false));
  return v;
}

Result<MismatchReport> report_from_json(const json& j) {
  MismatchReport r;
  FLEETMAP_RETURN_IF_ERROR(read_key(j, r.key));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "report_uid", r.report_uid, true));
  if (r.report_uid.empty() || r.report_uid.size() > 128) {
    return InvalidArgument("report_uid must be 1..128 characters");
  }
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "robot_id", r.robot_id, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "observed_unix_ms", r.observed_unix_ms, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "tile_version", r.tile_version, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "points_in_tile", r.points_in_tile, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "inlier_ratio", r.inlier_ratio, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "unexplained_ratio", r.unexplained_ratio, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "free_space_violation_ratio", r.free_space_violation_ratio, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "pose_disagreement_m", r.pose_disagreement_m, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "pose_std_m", r.pose_std_m, false));
  FLEETMAP_RETURN_IF_ERROR(read_field(j, "detail_json", r.detail_json, false));
  for (const double ratio : {r.inlier_ratio, r.unexplained_ratio, r.free_space_violation_ratio}) {
    if (ratio < 0.0 || ratio > 1.0) return InvalidArgument("ratios must lie in [0, 1]");
  }
  if (r.pose_disagreement_m < 0.0 || r.pose_std_m < 0.0) return InvalidArgument("distances must be >= 0");
  return r;
}

namespace {

// SAX pass that only counts: refuses what would exceed the limits before the
// DOM pass allocates anything.
class JsonLimitCheck final : public nlohmann::json_sax<json> {
 public:
  explicit JsonLimitCheck(const JsonLimits& limits) : limits_(limits) {}

  bool null() override { return value(); }
  bool boolean(bool) override { return value(); }
  bool number_integer(number_integer_t) override { return value(); }
  bool number_unsigned(number_unsigned_t) override { return value(); }
  bool number_float(number_float_t v, const string_t& text) override {
    return std::isfinite(v) ? value() : out_of_range(text);
  }
  bool string(string_t& s) override { return check_string(s, "string") && value(); }
  bool binary(binary_t&) override { return value(); }
  bool key(string_t& s) override { return check_string(s, "key") && value(); }
  bool start_object(std::size_t) override { return open(); }
  bool end_object() override { return close(); }
  bool start_array(std::size_t) override { return open(); }
  bool end_array() override { return close(); }
  bool parse_error(std::size_t, const std::string& token, const nlohmann::json::exception& e) override {
    if (e.id == kNumberOverflow) return out_of_range(token);
    // Without nlohmann's "[json.exception.parse_error.101] " tag.
    std::string what = e.what();
    const std::size_t tag_end = what.find("] ");
    if (tag_end != std::string::npos) what.erase(0, tag_end + 2);
    return refuse("malformed JSON: " + what);
  }

  const std::string& error() const { return error_; }

 private:
  // nlohmann's out_of_range.406: a number literal beyond a double.
  static constexpr int kNumberOverflow = 406;

  bool out_of_range(const std::string& number) {
    return refuse("JSON number '" + number.substr(0, 32) + (number.size() > 32 ? "...'" : "'") +
                  " is out of range (beyond a double)");
  }
  bool refuse(std::string message) {
    if (error_.empty()) error_ = std::move(message);
    return false;
  }
  bool value() {
    if (++values_ > limits_.max_values) {
      return refuse("JSON document holds more than " + std::to_string(limits_.max_values) + " values");
    }
    return true;
  }
  bool open() {
    if (++depth_ > limits_.max_depth) {
      return refuse("JSON document nests deeper than " + std::to_string(limits_.max_depth) + " levels");
    }
    return value();
  }
  bool close() {
    --depth_;
    return true;
  }
  bool check_string(const string_t& s, const char* what) {
    if (s.size() <= limits_.max_string_bytes) return true;
    return refuse(std::string("JSON ") + what + " longer than " + std::to_string(limits_.max_string_bytes) + " bytes");
  }

  const JsonLimits& limits_;
  std::size_t depth_ = 0;
  std::size_t values_ = 0;
  std::string error_;
};

}  // namespace

Result<json> parse_json(std::string_view text, const JsonLimits& limits) {
  JsonLimitCheck check(limits);
  try {
    if (!json::sax_parse(text, &check)) {
      return InvalidArgument(check.error().empty() ? std::string("malformed JSON") : check.error());
    }
    return json::parse(text);
  } catch (const json::exception& e) {
    // Not expected after the SAX pass, which sees everything the DOM pass does.
    return InvalidArgument(std::string("malformed JSON: ") + e.what());
  }
}

std::string dump_json(const json& j, int indent) { return j.dump(indent, ' ', false, json::error_handler_t::replace); }

}  // namespace fleetmap::api
