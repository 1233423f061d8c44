// The checks every StoreTransfer backend applies to imported rows, written
// once so SQLite and PostgreSQL refuse the same imports with the same words
// (storage/store_transfer.hpp says what an import guarantees).
#pragma once

#include <cstdint>
#include <string>

#include "storage/sha256.hpp"
#include "storage/status.hpp"
#include "storage/store_transfer.hpp"
#include "storage/store_validation.hpp"

namespace fleetmap::transfer {

// The progress table, the same in both backends' SQL dialects.
inline constexpr const char* kProgressTableSql =
    "CREATE TABLE IF NOT EXISTS migration_progress (job TEXT NOT NULL, stage TEXT NOT NULL, "
    "cursor TEXT NOT NULL, PRIMARY KEY (job, stage))";

// A version's bytes must be the ones its row names: the copy is verified by
// content hash at the moment it is written, not only at the end.
inline Status check_version_blob(const VersionWithBlob& v) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(v.record.info.key));
  if (v.blob.size() != v.record.info.blob_bytes || sha256_hex(v.blob) != v.record.info.content_hash) {
    return DataLoss("version " + std::to_string(v.record.info.version) + " of tile " + key_text(v.record.info.key) +
                    ": its blob does not match the row's size and content hash");
  }
  return Status::Ok();
}

// A version already in the destination must be the same row (a replayed batch).
inline Status check_same_version(const VersionRecord& given, const std::string& stored_hash,
                                 const std::string& stored_state, const std::optional<std::int64_t>& stored_revision) {
  if (stored_hash == given.info.content_hash && stored_state == to_string(given.info.state) &&
      stored_revision == given.info.revision) {
    return Status::Ok();
  }
  return FailedPrecondition("the destination already holds a different version " + std::to_string(given.info.version) +
                            " of tile " + key_text(given.info.key) +
                            " (another store's data?); migrate into an empty store");
}

inline Status different_row(const std::string& what) {
  return FailedPrecondition("the destination already holds a different " + what +
                            " (another store's data?); migrate into an empty store");
}

// The georeference and identity a resumed map must share with its source.
inline bool same_map(const MapInfo& a, const MapInfo& b) {
  return a.id == b.id && a.name == b.name && a.frame == b.frame && a.origin.lat_deg == b.origin.lat_deg &&
         a.origin.lon_deg == b.origin.lon_deg && a.origin.alt_m == b.origin.alt_m && a.tile_size_m == b.tile_size_m &&
         a.quantization_m == b.quantization_m && a.created_unix_ms == b.created_unix_ms &&
         a.description == b.description;
}

}  // namespace fleetmap::transfer
