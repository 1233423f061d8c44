// Validity updater: applies the fusion rule (mapserver/validity_fusion.hpp)
// to a store. For each tile it reads the head version and every report of the
// tile, fuses them, and writes the tile's TileValidity (put_validity) with an
// evidence_json saying what the score came from: the rule, the version, the
// report counts, weights, robots, points, the last report id and when/by
// which report the flag was raised.
//
// Called by the server after it stores reports (api/routes_write.cpp), after a
// version is published for a tile (publish, published commit, rollback: the
// new version starts with no reports, so the recomputation resets it), and
// offline by `fleetmap tiles validity --update` for reports the localizer wrote
// straight into a store.
//
// Recomputing from all reports makes every update idempotent: running it
// twice, or for tiles that did not change, writes the same score. Every
// report counts once however many servers fuse its tile.
//
// Durability: the store lists a tile on its fusion backlog in the transaction
// that stores a report for it (or a new head), and a recomputation clears it
// only after writing a fusion that began after the last such write
// (storage/tile_store.hpp). A fusion that fails after the report was
// acknowledged leaves the tile listed; fuse_validity_backlog retries it (the
// server runs it at startup, on a timer and after a failed fusion).
//
// An operator's verdict (PUT .../tiles/{ix}/{iy}/validity, evidence
// {"source": "operator"}) stands until new evidence arrives: reports received
// before it no longer count, and the cut-off is carried forward in this
// rule's evidence ("operator_override") so later recomputations keep it.
//
// Thread safety: safe from many threads; recomputations of one tile are
// serialised within the process. Across processes (several servers on one
// PostgreSQL) a recomputation that saw fewer reports than the stored one
// (smaller last_report_id for the same version) does not overwrite it.
#pragma once

#include <cstddef>
#include <vector>

#include "mapserver/validity_fusion.hpp"
#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

struct TileValidityChange {
  TileValidity validity;  // as written (or as found, when not written)
  TileFusionResult fusion;
  bool was_flagged = false;
  bool written = false;  // false when a concurrent writer had newer evidence
};

struct ValidityUpdateSummary {
  std::vector<TileValidityChange> tiles;  // in the order of the keys given (deduplicated)
  std::size_t flagged = 0;                // tiles flagged after the update
  std::size_t newly_flagged = 0;          // flagged now, not before
  std::size_t unflagged = 0;              // flagged before, not now
};

// Recomputes one tile.
Result<TileValidityChange> recompute_tile_validity(TileStore& store, MapId map, TileKey key,
                                                   const ValidityFusionSettings& settings);

// Recomputes the given tiles (duplicates are recomputed once).
Result<ValidityUpdateSummary> update_tile_validity(TileStore& store, MapId map, std::vector<TileKey> keys,
                                                   const ValidityFusionSettings& settings);

struct BacklogFusionSummary {
  std::size_t fused = 0;   // tiles recomputed (cleared from the backlog unless written to meanwhile)
  std::size_t failed = 0;  // left on the backlog
  Status first_error;      // of the first failed tile
};

// Recomputes the tiles on the map's fusion backlog (TileStore::
// list_fusion_backlog), at most `max_tiles`: what a report upload or a
// publication stored but whose fusion failed (the database went away between
// the two). Several servers may run it at once: the recomputation is
// idempotent and the backlog's generation keeps a tile listed until a fusion
// that saw all of its reports is stored.
Result<BacklogFusionSummary> fuse_validity_backlog(TileStore& store, MapId map, const ValidityFusionSettings& settings,
                                                   std::size_t max_tiles);

// Recomputes every tile that has reports or a stored validity.
Result<ValidityUpdateSummary> update_all_validity(TileStore& store, MapId map, const ValidityFusionSettings& settings);

// The distinct tile keys of a list of reports, sorted.
std::vector<TileKey> report_tile_keys(const std::vector<MismatchReport>& reports);

// Every report of one tile (all pages), ascending id.
Result<std::vector<MismatchReport>> all_reports_of_tile(TileStore& store, MapId map, TileKey key);

}  // namespace fleetmap
