// The rules of the tile version ledger, written once for every TileStore
// backend (SQLite, PostgreSQL): optimistic concurrency on the head, and what a
// commit, a publication, a rejection and a rollback write. The backends differ
// only in their SQL, which each supplies as a `Ledger`: a small object bound to
// one open transaction, with these members (all run inside that transaction,
// which the caller rolls back on any error):
//
//   Result<MapInfo> lock_map(MapId)            the map; locked against other
//                                              writers where the backend needs it
//   Result<std::optional<std::int64_t>> head_version(MapId, TileKey)
//   Result<TileVersionInfo> load_version(MapId, TileKey, std::int64_t version)
//                                              kNotFound names the map or version
//   Result<std::int64_t> next_version_number(MapId, TileKey)
//   Result<std::int64_t> take_revision(MapId)  the map's next revision
//   Status set_head(MapId, TileKey, std::int64_t version)
//   Result<std::int64_t> put_blob(const std::string& content_hash, const std::string& bytes)
//                                              the blob row (one per content hash)
//   Result<std::int64_t> blob_id(MapId, TileKey, std::int64_t version)
//   Status insert_version(MapId, const TileVersionInfo&, std::int64_t blob_id)
//   Status mark_published(MapId, TileKey, std::int64_t version, std::int64_t revision,
//                         const std::string& reviewer, std::int64_t now_unix_ms)
//   Status mark_rejected(MapId, TileKey, std::int64_t version, const std::string& reviewer,
//                        const std::string& reason, std::int64_t now_unix_ms)
//
// A template rather than a virtual interface: the calls sit inside each
// backend's transaction code and inline into it.
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>

#include "storage/status.hpp"
#include "storage/store_validation.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::ledger {

inline std::string version_text(const std::optional<std::int64_t>& v) { return v ? std::to_string(*v) : "none"; }

// A review or rollback request's own fields, checked before any database work.
inline Status validate_review(TileKey key, const std::string& author, const std::string& note, const char* what) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_RETURN_IF_ERROR(validate_author(author));
  if (note.size() > kMaxMessageBytes) return InvalidArgument(std::string(what) + " too long");
  return Status::Ok();
}

// The optimistic-concurrency rule: a write names the head it saw.
template <typename Ledger>
Status check_based_on(Ledger& db, MapId map, TileKey key, const std::optional<std::int64_t>& based_on,
                      const char* what) {
  FLEETMAP_ASSIGN_OR_RETURN(const auto head, db.head_version(map, key));
  if (head != based_on) {
    return Aborted(std::string(what) + " conflict on tile " + key_text(key) + ": the head is version " +
                   version_text(head) + ", the request was based on version " + version_text(based_on) +
                   "; re-read the tile and retry on the current head");
  }
  return Status::Ok();
}

// A new version from a checked commit request (check_commit_request).
template <typename Ledger>
Result<TileVersionInfo> commit_version(Ledger& db, MapId map, const CommitRequest& request,
                                       const CheckedCommit& checked) {
  FLEETMAP_ASSIGN_OR_RETURN(const MapInfo info, db.lock_map(map));
  if (std::fabs(checked.header.quantization_m - info.quantization_m) > 1e-12 * info.quantization_m) {
    return InvalidArgument("commit blob is quantized at " + std::to_string(checked.header.quantization_m) +
                           " m, map '" + info.name + "' uses " + std::to_string(info.quantization_m) + " m");
  }
  FLEETMAP_RETURN_IF_ERROR(check_tile_extent(checked.extent, info.tile_size_m, request.key));
  FLEETMAP_RETURN_IF_ERROR(check_based_on(db, map, request.key, request.based_on_version, "commit"));

  TileVersionInfo v;
  v.key = request.key;
  FLEETMAP_ASSIGN_OR_RETURN(v.version, db.next_version_number(map, request.key));
  v.parent_version = request.based_on_version;
  v.author = request.author;
  v.source = request.source;
  v.state = request.state;
  v.created_unix_ms = now_unix_ms();
  v.message = request.message;
  v.point_count = request.point_count;
  v.content_hash = checked.content_hash;
  v.blob_bytes = request.blob.size();
  v.evidence_json = request.evidence_json;
  FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t blob_id, db.put_blob(checked.content_hash, request.blob));
  if (v.state == VersionState::kPublished) {
    FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t revision, db.take_revision(map));
    v.revision = revision;
  }
  FLEETMAP_RETURN_IF_ERROR(db.insert_version(map, v, blob_id));
  if (v.state == VersionState::kPublished) FLEETMAP_RETURN_IF_ERROR(db.set_head(map, v.key, v.version));
  return v;
}

template <typename Ledger>
Result<TileVersionInfo> load_proposed(Ledger& db, MapId map, TileKey key, std::int64_t version, const char* action) {
  FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo v, db.load_version(map, key, version));
  if (v.state != VersionState::kProposed) {
    return FailedPrecondition("version " + std::to_string(version) + " of tile " + key_text(key) + " is " +
                              to_string(v.state) + "; only a proposed version can be " + action);
  }
  return v;
}

// A proposal becomes the head, if the head is still the version it was based on.
template <typename Ledger>
Result<TileVersionInfo> publish_proposed(Ledger& db, MapId map, TileKey key, std::int64_t version,
                                         const std::string& reviewer) {
  FLEETMAP_RETURN_IF_ERROR(db.lock_map(map).status());
  FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo v, load_proposed(db, map, key, version, "published"));
  FLEETMAP_RETURN_IF_ERROR(check_based_on(db, map, key, v.parent_version, "publish"));
  FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t revision, db.take_revision(map));
  FLEETMAP_RETURN_IF_ERROR(db.mark_published(map, key, version, revision, reviewer, now_unix_ms()));
  FLEETMAP_RETURN_IF_ERROR(db.set_head(map, key, version));
  v.state = VersionState::kPublished;
  v.revision = revision;
  return v;
}

template <typename Ledger>
Result<TileVersionInfo> reject_proposed(Ledger& db, MapId map, TileKey key, std::int64_t version,
                                        const std::string& reviewer, const std::string& reason) {
  // The lock keeps a concurrent publish of the same proposal from racing.
  FLEETMAP_RETURN_IF_ERROR(db.lock_map(map).status());
  FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo v, load_proposed(db, map, key, version, "rejected"));
  FLEETMAP_RETURN_IF_ERROR(db.mark_rejected(map, key, version, reviewer, reason, now_unix_ms()));
  v.state = VersionState::kRejected;
  return v;
}

// A new published version with the content of an earlier published one.
template <typename Ledger>
Result<TileVersionInfo> restore_published(Ledger& db, MapId map, TileKey key, std::int64_t to_version,
                                          std::int64_t based_on_version, const std::string& author,
                                          const std::string& message) {
  FLEETMAP_RETURN_IF_ERROR(db.lock_map(map).status());
  FLEETMAP_ASSIGN_OR_RETURN(const TileVersionInfo target, db.load_version(map, key, to_version));
  if (!target.revision) {
    return FailedPrecondition("version " + std::to_string(to_version) + " of tile " + key_text(key) +
                              " was never published; only published content can be restored");
  }
  FLEETMAP_RETURN_IF_ERROR(check_based_on(db, map, key, based_on_version, "rollback"));
  if (based_on_version == to_version) {
    return FailedPrecondition("version " + std::to_string(to_version) + " of tile " + key_text(key) +
                              " is already the head");
  }
  // Same blob row (deduplicated by hash): a rollback copies no bytes.
  FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t blob_id, db.blob_id(map, key, to_version));
  TileVersionInfo v = target;
  FLEETMAP_ASSIGN_OR_RETURN(v.version, db.next_version_number(map, key));
  v.parent_version = based_on_version;
  v.author = author;
  v.source = VersionSource::kManual;
  v.state = VersionState::kPublished;
  v.created_unix_ms = now_unix_ms();
  v.message = message;
  v.rollback_of = to_version;
  v.evidence_json.clear();
  FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t revision, db.take_revision(map));
  v.revision = revision;
  FLEETMAP_RETURN_IF_ERROR(db.insert_version(map, v, blob_id));
  FLEETMAP_RETURN_IF_ERROR(db.set_head(map, key, v.version));
  return v;
}

}  // namespace fleetmap::ledger
