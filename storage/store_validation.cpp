#include "storage/store_validation.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace fleetmap {
namespace {

Status check_text(const std::string& text, const char* field, std::size_t max_bytes, bool required) {
  if (required && text.empty()) return InvalidArgument(std::string(field) + " must not be empty");
  if (text.size() > max_bytes) {
    return InvalidArgument(std::string(field) + " is " + std::to_string(text.size()) + " bytes, limit is " +
                           std::to_string(max_bytes));
  }
  return Status::Ok();
}

Status check_unit_interval(double value, const char* field) {
  if (!std::isfinite(value) || value < 0.0 || value > 1.0) {
    return InvalidArgument(std::string(field) + " must be within [0, 1], got " + std::to_string(value));
  }
  return Status::Ok();
}

Status check_non_negative(double value, const char* field) {
  if (!std::isfinite(value) || value < 0.0) {
    return InvalidArgument(std::string(field) + " must be finite and >= 0, got " + std::to_string(value));
  }
  return Status::Ok();
}

bool is_lower_hex(const std::string& s) {
  for (char c : s) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

}  // namespace

std::string key_text(TileKey key) { return "(" + std::to_string(key.ix) + "," + std::to_string(key.iy) + ")"; }

Status verify_stored_blob(const TileVersionInfo& info, const std::string& bytes) {
  const std::string where = "stored blob of tile " + key_text(info.key) + " version " + std::to_string(info.version);
  if (bytes.size() != info.blob_bytes) {
    return DataLoss(where + " is " + std::to_string(bytes.size()) + " bytes, expected " + std::to_string(info.blob_bytes));
  }
  auto header = peek_tile_header(bytes);
  if (!header.ok()) return DataLoss(where + " is corrupt: " + header.status().message());
  if (header->key != info.key || header->point_count != info.point_count) {
    return DataLoss(where + " holds another tile's data");
  }
  return Status::Ok();
}

std::int64_t now_unix_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

Status validate_key(TileKey key) {
  if (!key.valid()) {
    std::string text = "tile key (" + std::to_string(key.ix) + "," + std::to_string(key.iy) + ") out of range";
    return InvalidArgument(text + " (|ix|, |iy| <= " + std::to_string(TileKey::kMaxTileIndex) + ")");
  }
  return Status::Ok();
}

Status validate_map_name(const std::string& name) {
  if (name.empty() || name.size() > 64) return InvalidArgument("map name must be 1..64 characters");
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
                    c == '_' || c == '-';
    if (!ok) return InvalidArgument("map name '" + name + "' may only use letters, digits, '.', '_' and '-'");
  }
  return Status::Ok();
}

Status validate_map_info(const MapInfo& info) {
  FLEETMAP_RETURN_IF_ERROR(validate_map_name(info.name));
  FLEETMAP_RETURN_IF_ERROR(check_text(info.frame, "map frame", kMaxNameBytes, true));
  FLEETMAP_RETURN_IF_ERROR(check_text(info.description, "map description", kMaxMessageBytes, false));
  const GeoOrigin& o = info.origin;
  if (!std::isfinite(o.lat_deg) || o.lat_deg < -90.0 || o.lat_deg > 90.0) {
    return InvalidArgument("origin latitude must be within [-90, 90] degrees");
  }
  if (!std::isfinite(o.lon_deg) || o.lon_deg < -180.0 || o.lon_deg > 180.0) {
    return InvalidArgument("origin longitude must be within [-180, 180] degrees");
  }
  if (!std::isfinite(o.alt_m) || std::fabs(o.alt_m) > 1.0e5) {
    return InvalidArgument("origin altitude must be finite and within 100 km of the ellipsoid");
  }
  if (!std::isfinite(info.tile_size_m) || info.tile_size_m <= 0.0 || info.tile_size_m > 10000.0) {
    return InvalidArgument("tile_size_m must be within (0, 10000]");
  }
  if (!std::isfinite(info.quantization_m) || info.quantization_m < kMinQuantizationM ||
      info.quantization_m > kMaxQuantizationM) {
    return InvalidArgument("quantization_m must be within [" + std::to_string(kMinQuantizationM) + ", " +
                           std::to_string(kMaxQuantizationM) + "]");
  }
  return Status::Ok();
}

Status validate_author(const std::string& author) { return check_text(author, "author", kMaxNameBytes, true); }

Result<CheckedCommit> check_commit_request(const CommitRequest& request) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(request.key));
  FLEETMAP_RETURN_IF_ERROR(validate_author(request.author));
  FLEETMAP_RETURN_IF_ERROR(check_text(request.message, "message", kMaxMessageBytes, false));
  FLEETMAP_RETURN_IF_ERROR(check_text(request.evidence_json, "evidence_json", kMaxJsonBytes, false));
  if (request.state == VersionState::kRejected) {
    return InvalidArgument("a commit is either proposed or published, not rejected");
  }
  if (request.based_on_version && *request.based_on_version < 1) {
    return InvalidArgument("based_on_version must be >= 1 (or absent for a new tile)");
  }
  if (request.blob.size() > kMaxStoredBlobBytes) {
    return InvalidArgument("tile blob is " + std::to_string(request.blob.size()) + " bytes, limit is " +
                           std::to_string(kMaxStoredBlobBytes));
  }
  auto header = peek_tile_header(request.blob);
  if (!header.ok()) return InvalidArgument("commit blob rejected: " + header.status().message());
  if (header->key != request.key) {
    return InvalidArgument("commit blob is tile (" + std::to_string(header->key.ix) + "," +
                           std::to_string(header->key.iy) + "), the request names tile (" +
                           std::to_string(request.key.ix) + "," + std::to_string(request.key.iy) + ")");
  }
  if (header->point_count != request.point_count) {
    return InvalidArgument("commit blob holds " + std::to_string(header->point_count) +
                           " points, the request says " + std::to_string(request.point_count));
  }
  // Decoded in full (not only peeked): the points' extent is part of the
  // commit rule, and the payload must inflate to what its header claims.
  auto cloud = decode_tile(request.blob);
  if (!cloud.ok()) return InvalidArgument("commit blob rejected: " + cloud.status().message());
  TilePointExtent extent;
  for (const TilePoint& p : cloud->points) {
    if (extent.empty) {
      extent = {false, p.x_m, p.x_m, p.y_m, p.y_m, p.z_m, p.z_m};
      continue;
    }
    extent.min_x_m = std::min<double>(extent.min_x_m, p.x_m);
    extent.max_x_m = std::max<double>(extent.max_x_m, p.x_m);
    extent.min_y_m = std::min<double>(extent.min_y_m, p.y_m);
    extent.max_y_m = std::max<double>(extent.max_y_m, p.y_m);
    extent.min_z_m = std::min<double>(extent.min_z_m, p.z_m);
    extent.max_z_m = std::max<double>(extent.max_z_m, p.z_m);
  }
  return CheckedCommit{*header, sha256_hex(request.blob), extent};
}

Status check_tile_extent(const TilePointExtent& e, double tile_size_m, TileKey key) {
  if (e.empty) return Status::Ok();
  const double lo = -kTileBoundsMarginM, hi = tile_size_m + kTileBoundsMarginM;
  if (e.min_x_m < lo || e.max_x_m > hi || e.min_y_m < lo || e.max_y_m > hi) {
    return InvalidArgument("commit blob for tile " + key_text(key) + " has points outside the tile: x in [" +
                           std::to_string(e.min_x_m) + ", " + std::to_string(e.max_x_m) + "], y in [" +
                           std::to_string(e.min_y_m) + ", " + std::to_string(e.max_y_m) + "] m from its origin, " +
                           "the tile spans [0, " + std::to_string(tile_size_m) + "] (margin " +
                           std::to_string(kTileBoundsMarginM) + " m)");
  }
  if (e.min_z_m < -kMaxTileZM || e.max_z_m > kMaxTileZM) {
    return InvalidArgument("commit blob for tile " + key_text(key) + " has points with z in [" +
                           std::to_string(e.min_z_m) + ", " + std::to_string(e.max_z_m) + "] m, beyond +-" +
                           std::to_string(kMaxTileZM) + " m of the map origin's height");
  }
  return Status::Ok();
}

Status validate_validity(const TileValidity& validity) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(validity.key));
  FLEETMAP_RETURN_IF_ERROR(check_unit_interval(validity.score, "validity score"));
  return check_text(validity.evidence_json, "validity evidence_json", kMaxJsonBytes, false);
}

Status validate_report(const MismatchReport& r) {
  FLEETMAP_RETURN_IF_ERROR(check_text(r.report_uid, "report_uid", kMaxNameBytes, true));
  FLEETMAP_RETURN_IF_ERROR(validate_key(r.key));
  FLEETMAP_RETURN_IF_ERROR(check_text(r.robot_id, "robot_id", kMaxNameBytes, true));
  FLEETMAP_RETURN_IF_ERROR(check_text(r.author, "report author", kMaxNameBytes, false));
  FLEETMAP_RETURN_IF_ERROR(check_text(r.detail_json, "report detail_json", kMaxJsonBytes, false));
  FLEETMAP_RETURN_IF_ERROR(check_unit_interval(r.inlier_ratio, "inlier_ratio"));
  FLEETMAP_RETURN_IF_ERROR(check_unit_interval(r.unexplained_ratio, "unexplained_ratio"));
  FLEETMAP_RETURN_IF_ERROR(check_unit_interval(r.free_space_violation_ratio, "free_space_violation_ratio"));
  FLEETMAP_RETURN_IF_ERROR(check_non_negative(r.pose_disagreement_m, "pose_disagreement_m"));
  FLEETMAP_RETURN_IF_ERROR(check_non_negative(r.pose_std_m, "pose_std_m"));
  if (r.tile_version < 0) return InvalidArgument("tile_version must be >= 0");
  if (r.points_in_tile > static_cast<std::uint64_t>(INT64_MAX)) return InvalidArgument("points_in_tile too large");
  return Status::Ok();
}

Status validate_token(const ApiToken& token) {
  FLEETMAP_RETURN_IF_ERROR(check_text(token.name, "token name", kMaxNameBytes, true));
  if (token.secret_sha256_hex.size() != 64 || !is_lower_hex(token.secret_sha256_hex)) {
    return InvalidArgument("secret_sha256_hex must be 64 lowercase hex digits (the SHA-256 of the secret)");
  }
  return Status::Ok();
}

}  // namespace fleetmap
