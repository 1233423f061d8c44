// A repair's confirmation of a tile's head (issue 16, "the loop closes"):
// the repair engine rebuilt a flagged tile from a recording and found that
// the head explains the recording at least as well as the rebuild
// (repair/head_confirmation.hpp). Then the flag was false: the head is
// re-validated rather than replaced, and its validity starts fresh.
//
// The confirmation is a validity event like an operator's verdict
// (mapserver/validity_updater.hpp): score 1, not flagged, evidence
//   {"source": "repair", "outcome": "confirmed", "tile_version": V,
//    "author": ..., "at_unix_ms": ..., "evidence": {the comparison, the run}}
// and reports of version V received before it no longer count. The validity
// updater carries it forward in its own evidence ("repair_confirmation"), so
// the comparison that cleared the flag stays readable in `fleetmap tiles
// validity` until the head changes (a new version starts fresh anyway).
//
// Thread safety: as the store's.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

inline constexpr const char* kRepairConfirmationSource = "repair";
inline constexpr const char* kRepairConfirmationOutcome = "confirmed";
// The confirmation's evidence is kept whole in every later fusion's evidence: bounded.
inline constexpr std::size_t kMaxConfirmationEvidenceBytes = 64 * 1024;

// Writes the confirmation of `head_version`. kAborted when the tile's head is
// no longer head_version (the comparison was made on another head);
// kNotFound when the tile has no head; kInvalidArgument when `evidence_json`
// is not a JSON object, is larger than kMaxConfirmationEvidenceBytes, or the
// author is empty. `now_unix_ms` 0: the system clock.
Result<TileValidity> confirm_tile_head(TileStore& store, MapId map, TileKey key, std::int64_t head_version,
                                       const std::string& author, const std::string& evidence_json,
                                       std::int64_t now_unix_ms = 0);

// The confirmation a stored validity records for `head_version`, as
// {"at_unix_ms", "tile_version", "author", "evidence"}: written by
// confirm_tile_head or carried forward by the updater ("repair_confirmation").
// nullopt for anything else, or for another version.
std::optional<std::string> repair_confirmation_of(const TileValidity& stored, std::int64_t head_version);

}  // namespace fleetmap
