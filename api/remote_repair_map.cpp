#include "api/remote_repair_map.hpp"

#include "api/auth.hpp"
#include "api/json_io.hpp"
#include "api/percent_encoding.hpp"
#include "storage/sha256.hpp"

namespace fleetmap::api {
namespace {

// cpp-httplib's server refuses request lines above this (CPPHTTPLIB_REQUEST_URI_MAX_LENGTH);
// a commit's evidence travels in the query, so it is checked before sending.
constexpr std::size_t kMaxRequestUri = 8192;

std::string key_text(TileKey key) { return std::to_string(key.ix) + "," + std::to_string(key.iy); }

std::string version_text(std::optional<std::int64_t> v) { return v ? "v" + std::to_string(*v) : "no head"; }

// 401 and 403 on a write, in words an operator can act on.
Status write_refused(const HttpResponse& response, const std::string& what, const std::string& token,
                     const std::string& token_name) {
  const Status server = status_from_response(response, what);
  if (response.status == 401) {
    return Unauthenticated(what + ": the server refused " +
                           (token.empty() ? std::string("an anonymous write: give an operator token with --token or "
                                                        "$FLEETMAP_TOKEN")
                                          : std::string("the token (unknown or revoked)")) +
                           " (" + server.message() + ")");
  }
  if (response.status == 403) {
    return PermissionDenied(what + ": token" + (token_name.empty() ? std::string() : " '" + token_name + "'") +
                            " may not write: committing and publishing repaired tiles needs the operator role (" +
                            server.message() + ")");
  }
  return server;
}

Result<nlohmann::json> body_json(const HttpResponse& response, const std::string& what) {
  auto j = parse_json(response.body);
  if (!j.ok()) return DataLoss(what + ": the server's answer is not JSON: " + j.status().message());
  return std::move(*j);
}

}  // namespace

RemoteRepairMap::RemoteRepairMap(RemoteRepairMapSettings settings, std::unique_ptr<TileClient> tiles,
                                 std::unique_ptr<HttpTransport> transport)
    : settings_(std::move(settings)),
      tiles_(std::move(tiles)),
      transport_(std::move(transport)),
      map_path_("/api/v1/maps/" + settings_.map_name) {}

Result<std::unique_ptr<RemoteRepairMap>> RemoteRepairMap::connect(RemoteRepairMapSettings settings) {
  if (settings.map_name.empty()) return InvalidArgument("remote repair map: a map name is required");
  HttpTransportSettings ts;
  ts.server_url = settings.server_url;
  ts.token = settings.token;
  ts.connect_timeout_s = settings.connect_timeout_s;
  ts.request_timeout_s = settings.request_timeout_s;
  ts.max_attempts = settings.max_attempts;
  ts.backoff_initial_s = settings.backoff_initial_s;
  ts.backoff_max_s = settings.backoff_max_s;
  // Reads after a commit (head, history, find_landed) see the commit even
  // when the server reads from a standby.
  ts.read_your_writes = true;
  FLEETMAP_ASSIGN_OR_RETURN(auto transport, HttpTransport::create(ts));

  TileClientSettings cs;
  cs.server_url = settings.server_url;
  cs.map_name = settings.map_name;
  cs.token = settings.token;
  cs.memory_cache_bytes = settings.memory_cache_bytes;
  cs.revalidate_after_s = settings.revalidate_after_s;
  // A repair judges against the server or not at all: every fetch asks it
  // (no offline grace period), and verify_reads_current() reports a fetch
  // that was answered from the cache instead.
  cs.offline_probe_interval_s = 0.0;
  cs.connect_timeout_s = settings.connect_timeout_s;
  cs.request_timeout_s = settings.request_timeout_s;
  cs.max_attempts = settings.max_attempts;
  cs.backoff_initial_s = settings.backoff_initial_s;
  cs.backoff_max_s = settings.backoff_max_s;
  cs.prefetch_corridor_m = 0.0;
  FLEETMAP_ASSIGN_OR_RETURN(auto tiles, TileClient::connect(std::move(cs)));
  return std::unique_ptr<RemoteRepairMap>(
      new RemoteRepairMap(std::move(settings), std::move(tiles), std::move(transport)));
}

std::string RemoteRepairMap::tile_path(TileKey key) const {
  return map_path_ + "/tiles/" + std::to_string(key.ix) + "/" + std::to_string(key.iy);
}

std::string RemoteRepairMap::describe() const { return "map '" + settings_.map_name + "' on " + settings_.server_url; }

Result<std::optional<TileVersionInfo>> RemoteRepairMap::head(TileKey key) {
  const std::string what = "head of tile " + key_text(key);
  FLEETMAP_ASSIGN_OR_RETURN(const HttpResponse r, transport_->get(tile_path(key)));
  if (r.status == 404) return std::optional<TileVersionInfo>();
  if (r.status != 200) return status_from_response(r, what);
  FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, body_json(r, what));
  FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo info, version_info_from_json(j));
  return std::optional<TileVersionInfo>(std::move(info));
}

Result<std::vector<TileValidity>> RemoteRepairMap::flagged() {
  FLEETMAP_ASSIGN_OR_RETURN(const HttpResponse r, transport_->get(map_path_ + "/flagged"));
  if (r.status != 200) return status_from_response(r, "flagged tiles");
  FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, body_json(r, "flagged tiles"));
  if (!j.is_object() || !j.contains("tiles") || !j["tiles"].is_array()) {
    return DataLoss("flagged tiles: the answer has no 'tiles' array");
  }
  std::vector<TileValidity> out;
  for (const auto& t : j["tiles"]) {
    FLEETMAP_ASSIGN_OR_RETURN(TileValidity v, validity_from_json(t));
    out.push_back(std::move(v));
  }
  return out;
}

Status RemoteRepairMap::check_can_commit() {
  const std::string what = "repair on " + describe();
  if (settings_.token.empty()) {
    return Unauthenticated(what +
                           ": committing repaired tiles needs an operator token: give --token or set "
                           "$FLEETMAP_TOKEN (fleetmap token add NAME --role operator)");
  }
  FLEETMAP_ASSIGN_OR_RETURN(const HttpResponse r, transport_->get("/api/v1/auth/whoami"));
  if (r.status != 200) return write_refused(r, what, settings_.token, {});
  FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, body_json(r, "whoami"));
  if (!j.is_object() || !j.contains("name") || !j["name"].is_string() || !j.contains("role") ||
      !j["role"].is_string()) {
    return DataLoss("whoami: the server's answer names no token");
  }
  token_name_ = j["name"].get<std::string>();
  const std::string role_text = j["role"].get<std::string>();
  const std::optional<Role> role = parse_role(role_text);
  if (!role) return DataLoss("whoami: unknown role '" + role_text + "'");
  if (!role_allows(*role, Role::kOperator)) {
    return PermissionDenied(what + ": token '" + token_name_ + "' has the " + role_text +
                            " role; committing and publishing repaired tiles needs the operator role (use --dry-run "
                            "to rebuild and validate without writing)");
  }
  return Status::Ok();
}

Status RemoteRepairMap::verify_reads_current() {
  const TileClientStats s = tiles_->stats();
  const std::uint64_t not_current = s.failures + s.offline_served;
  const std::uint64_t since = not_current - reads_not_current_seen_;
  reads_not_current_seen_ = not_current;
  if (since == 0) return Status::Ok();
  const TileClientHealth h = tiles_->health();
  return Unavailable(std::to_string(since) + " tile read(s) from " + describe() +
                     " did not reach the server (failed, or answered from the cache)" +
                     (h.last_error.empty() ? std::string() : ": " + h.last_error) +
                     "; the validation is not against the current heads");
}

Result<std::optional<TileVersionInfo>> RemoteRepairMap::find_landed(TileKey key, const std::string& content_hash,
                                                                    std::optional<std::int64_t> parent) {
  FLEETMAP_ASSIGN_OR_RETURN(const HttpResponse r, transport_->get(tile_path(key) + "/history"));
  if (r.status == 404) return std::optional<TileVersionInfo>();
  if (r.status != 200) return status_from_response(r, "history of tile " + key_text(key));
  FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, body_json(r, "history"));
  if (!j.is_object() || !j.contains("versions") || !j["versions"].is_array()) {
    return DataLoss("history of tile " + key_text(key) + ": no 'versions' array");
  }
  for (const auto& v : j["versions"]) {
    FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo info, version_info_from_json(v));
    if (info.content_hash == content_hash && info.parent_version == parent && info.source == VersionSource::kRepair &&
        (token_name_.empty() || info.author == token_name_)) {
      return std::optional<TileVersionInfo>(std::move(info));
    }
  }
  return std::optional<TileVersionInfo>();
}

Result<TileVersionInfo> RemoteRepairMap::commit(const CommitRequest& request) {
  const std::string what = "commit of tile " + key_text(request.key) + " to " + describe();
  std::string path = tile_path(request.key) + "/versions?based_on_version=" +
                     (request.based_on_version ? std::to_string(*request.based_on_version) : std::string("none")) +
                     "&state=" + to_string(request.state) + "&source=" + to_string(request.source);
  if (!request.message.empty()) path += "&message=" + percent_encode(request.message);
  if (!request.evidence_json.empty()) path += "&evidence_json=" + percent_encode(request.evidence_json);
  if (path.size() + 64 > kMaxRequestUri) {
    return InvalidArgument(what + ": the message and evidence take " + std::to_string(path.size()) +
                           " bytes of URL; the server accepts at most " + std::to_string(kMaxRequestUri));
  }
  auto sent = transport_->post(path, request.blob, "application/octet-stream", {}, /*max_attempts=*/1);
  if (!sent.ok()) {
    // No answer: the commit may or may not have landed. Ask the history.
    auto landed = find_landed(request.key, sha256_hex(request.blob), request.based_on_version);
    if (!landed.ok()) {
      return Unavailable(what + ": no answer (" + sent.status().message() + "), and its history cannot be read (" +
                         landed.status().message() + "): whether it landed is unknown; check GET " +
                         tile_path(request.key) + "/history");
    }
    if (*landed) return std::move(**landed);
    return Unavailable(what + ": no answer (" + sent.status().message() + "); not committed");
  }
  const HttpResponse& r = *sent;
  if (r.status == 201) {
    FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, body_json(r, what));
    return version_info_from_json(j);
  }
  if (r.status == 409) {
    std::optional<std::int64_t> now;
    std::string by;
    auto j = parse_json(r.body);
    if (j.ok() && j->is_object() && j->contains("current_head") && (*j)["current_head"].is_object()) {
      auto head = version_info_from_json((*j)["current_head"]);
      if (head.ok()) {
        now = head->version;
        by = head->author;
      }
    }
    return Aborted(what + ": it was based on " + version_text(request.based_on_version) + " but the head is now " +
                   version_text(now) + (by.empty() ? std::string() : " (by " + by + ")"));
  }
  return write_refused(r, what, settings_.token, token_name_);
}

Result<TileVersionInfo> RemoteRepairMap::publish(TileKey key, std::int64_t version, const std::string& /*author*/) {
  const std::string what = "publishing v" + std::to_string(version) + " of tile " + key_text(key) + " on " + describe();
  const std::string version_path = tile_path(key) + "/versions/" + std::to_string(version);
  auto sent = transport_->post(version_path + "/publish", {}, "application/json", {}, /*max_attempts=*/1);
  if (!sent.ok()) {
    // Publishing twice is refused, so a blind re-send could only confuse: ask.
    auto info = transport_->get(version_path);
    if (info.ok() && info->status == 200) {
      auto j = parse_json(info->body);
      if (j.ok()) {
        auto v = version_info_from_json(*j);
        if (v.ok() && v->state == VersionState::kPublished) return std::move(*v);
        if (v.ok()) return Unavailable(what + ": no answer (" + sent.status().message() + "); it stays proposed");
      }
    }
    return Unavailable(what + ": no answer (" + sent.status().message() +
                       "); whether it was published is unknown: check GET " + version_path);
  }
  const HttpResponse& r = *sent;
  if (r.status == 200) {
    FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, body_json(r, what));
    return version_info_from_json(j);
  }
  if (r.status == 409) return Aborted(status_from_response(r, what).message());
  return write_refused(r, what, settings_.token, token_name_);
}

Result<TileValidity> RemoteRepairMap::confirm_head(TileKey key, std::int64_t head_version,
                                                   const std::string& /*author*/, const std::string& evidence_json) {
  const std::string what =
      "confirming v" + std::to_string(head_version) + " of tile " + key_text(key) + " on " + describe();
  auto evidence = parse_json(evidence_json);
  if (!evidence.ok() || !evidence->is_object()) return InvalidArgument(what + ": the evidence must be a JSON object");
  const std::string body = dump_json(nlohmann::json{{"evidence", std::move(*evidence)}});
  FLEETMAP_ASSIGN_OR_RETURN(const HttpResponse r,
                            transport_->post(tile_path(key) + "/versions/" + std::to_string(head_version) + "/confirm",
                                             body, "application/json"));
  if (r.status == 200) {
    FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, body_json(r, what));
    return validity_from_json(j);
  }
  if (r.status == 409) {
    std::optional<std::int64_t> now;
    auto j = parse_json(r.body);
    if (j.ok() && j->is_object() && j->contains("current_head") && (*j)["current_head"].is_object()) {
      if (auto head = version_info_from_json((*j)["current_head"]); head.ok()) now = head->version;
    }
    return Aborted(what + ": the head is now " + version_text(now));
  }
  if (r.status == 401 || r.status == 403) return write_refused(r, what, settings_.token, token_name_);
  return status_from_response(r, what);
}

}  // namespace fleetmap::api
