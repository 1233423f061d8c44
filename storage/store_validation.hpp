// Input checks shared by every TileStore backend, so SQLite and a later
// PostgreSQL store refuse exactly the same requests with the same messages.
// All return kInvalidArgument (with the offending field named) on bad input.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "storage/status.hpp"
#include "storage/tile_codec.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

// Hard limits on what a store accepts.
inline constexpr std::size_t kMaxStoredBlobBytes = 256u << 20;  // one tile blob
inline constexpr std::size_t kMaxNameBytes = 128;               // map / token / author / robot names, uids
inline constexpr std::size_t kMaxMessageBytes = 64u << 10;      // commit messages, review notes
inline constexpr std::size_t kMaxJsonBytes = 1u << 20;          // evidence / detail JSON

// "(ix,iy)", as every store's messages name a tile.
std::string key_text(TileKey key);

// A blob read back from a database is checked before anyone decodes it: the
// size recorded in its row, intact (both CRCs), and the tile its row says.
// kDataLoss otherwise.
Status verify_stored_blob(const TileVersionInfo& info, const std::string& bytes);

// Milliseconds since the Unix epoch, from the system clock.
std::int64_t now_unix_ms();

Status validate_key(TileKey key);
// Map names appear in URLs and file names: 1..64 characters of [A-Za-z0-9._-].
Status validate_map_name(const std::string& name);
Status validate_map_info(const MapInfo& info);
Status validate_author(const std::string& author);

// How far a committed tile's points may lie outside its square, in metres:
// points are stored relative to the tile origin and belong in
// [0, tile_size_m) on x and y; the margin absorbs float rounding on the
// border and a rebuild's carving slop, and nothing a map should hold lies
// beyond it. z is relative to the map origin's height, within kMaxTileZM.
inline constexpr double kTileBoundsMarginM = 1.0;
inline constexpr double kMaxTileZM = 10'000.0;

// The extent of a tile's points relative to its origin (empty: no points).
struct TilePointExtent {
  bool empty = true;
  double min_x_m = 0, max_x_m = 0, min_y_m = 0, max_y_m = 0, min_z_m = 0, max_z_m = 0;
};

// What a backend needs from a commit after it passed every check that does
// not need the database: the blob's (verified) header, its content hash, and
// the extent of its points (decoded here, outside any transaction).
struct CheckedCommit {
  TileBlobHeader header;
  std::string content_hash;  // lowercase hex SHA-256 of the blob
  TilePointExtent extent;
};
// The blob must be an intact tile (peek_tile_header, then decoded) of the
// request's key and point count, within the size limit; state is proposed or
// published.
Result<CheckedCommit> check_commit_request(const CommitRequest& request);

// kInvalidArgument when a tile's points leave its square of `tile_size_m` by
// more than kTileBoundsMarginM, or |z| exceeds kMaxTileZM. The version ledger
// applies it at every commit, for every backend.
Status check_tile_extent(const TilePointExtent& extent, double tile_size_m, TileKey key);

Status validate_validity(const TileValidity& validity);
Status validate_report(const MismatchReport& report);
Status validate_token(const ApiToken& token);

}  // namespace fleetmap
