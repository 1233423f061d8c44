// Committing a rebuilt tile: always as a *proposed* version first (source =
// repair, based on the head it replaces, the validation figures attached as
// evidence), then published only when the gate said so and the caller
// allows it. The map's optimistic concurrency does the rest:
//  - the commit names the head the repair replaced; if another commit moved
//    the head meanwhile, it is refused (kAborted, HTTP 409). The rebuild does
//    not depend on the old head's content (it comes from sweeps), but its
//    validation and gate read the map around it, so before retrying on the
//    new head the caller's `revalidate` re-runs them against the map as it
//    now is; the retry commits with the fresh evidence and decision. At most
//    max_retries retries; with max_retries = 0 the conflict is returned.
//  - publishing re-checks the head; a conflict there leaves the version
//    proposed for an operator.
//
// Where the repair reads and writes is a RepairMap: the store itself
// (StoreRepairMap, below: `fleetmap repair --db`) or a map server over HTTP
// (api/remote_repair_map.hpp: `fleetmap repair --server`), so the repair
// engine can run on another machine than the map.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mapserver/store_tile_source.hpp"
#include "mapserver/tile_source.hpp"
#include "storage/tile_cloud.hpp"
#include "storage/tile_codec.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

// The versions side of a map, as commit_repair needs it.
class RepairLedger {
 public:
  virtual ~RepairLedger() = default;
  // The published head; nullopt when the tile has none.
  virtual Result<std::optional<TileVersionInfo>> head(TileKey key) = 0;
  // kAborted when request.based_on_version is no longer the head (nothing written).
  virtual Result<TileVersionInfo> commit(const CommitRequest& request) = 0;
  // Proposed -> published; kAborted when the head moved past its parent.
  virtual Result<TileVersionInfo> publish(TileKey key, std::int64_t version, const std::string& author) = 0;
};

// Everything a repair run reads and writes: the ledger, the valid map around
// the broken tiles (anchors, held-out targets, seams), and the flags.
class RepairMap : public RepairLedger {
 public:
  virtual const MapInfo& info() const = 0;
  // The published heads as they are now (no stale cache: validation and the
  // gate must judge against what the fleet is served).
  virtual TileSource& tiles() = 0;
  virtual Result<std::vector<TileValidity>> flagged() = 0;
  // Whether this caller may commit and publish: checked before the rebuild,
  // so a missing right fails in a second rather than after the work.
  virtual Status check_can_commit() = 0;
  // kUnavailable when a tile read since the last call did not reach the map
  // (served from a cache, or failed): the validation it fed is not trusted.
  virtual Status verify_reads_current() = 0;
  // Where the map is, for messages ("map 'sim' in store x.db").
  virtual std::string describe() const = 0;
  // Records that the repair found head `head_version` of `key` right
  // (repair/head_confirmation.hpp): a validity event that clears the flag
  // and starts the tile's validity fresh (mapserver/validity_confirmation.hpp).
  // kAborted when the head moved; kUnimplemented where the map cannot record
  // it (the caller then treats the tile as before: the gate decides).
  virtual Result<TileValidity> confirm_head(TileKey key, std::int64_t head_version, const std::string& author,
                                            const std::string& evidence_json) {
    (void)key, (void)head_version, (void)author, (void)evidence_json;
    return Unimplemented("confirming a head is not supported on " + describe());
  }
};

// RepairLedger over a TileStore (the caller keeps the store alive).
class StoreRepairLedger final : public RepairLedger {
 public:
  StoreRepairLedger(TileStore& store, MapId map) : store_(store), map_(map) {}
  Result<std::optional<TileVersionInfo>> head(TileKey key) override;
  Result<TileVersionInfo> commit(const CommitRequest& request) override;
  Result<TileVersionInfo> publish(TileKey key, std::int64_t version, const std::string& author) override;

 private:
  TileStore& store_;
  MapId map_;
};

// RepairMap over a store the process opened itself.
class StoreRepairMap final : public RepairMap {
 public:
  // kNotFound when the store has no map `map_name`.
  static Result<std::unique_ptr<StoreRepairMap>> open(std::shared_ptr<TileStore> store, const std::string& map_name,
                                                      std::string store_uri = {});

  Result<std::optional<TileVersionInfo>> head(TileKey key) override { return ledger_.head(key); }
  Result<TileVersionInfo> commit(const CommitRequest& request) override { return ledger_.commit(request); }
  Result<TileVersionInfo> publish(TileKey key, std::int64_t version, const std::string& author) override {
    return ledger_.publish(key, version, author);
  }
  const MapInfo& info() const override { return source_->map(); }
  TileSource& tiles() override { return *source_; }
  Result<std::vector<TileValidity>> flagged() override;
  Status check_can_commit() override { return Status::Ok(); }      // whoever opens the file may write it
  Status verify_reads_current() override { return Status::Ok(); }  // every fetch reads the store
  std::string describe() const override;
  Result<TileValidity> confirm_head(TileKey key, std::int64_t head_version, const std::string& author,
                                    const std::string& evidence_json) override;

 private:
  StoreRepairMap(std::shared_ptr<TileStore> store, std::unique_ptr<StoreTileSource> source, std::string uri);
  std::shared_ptr<TileStore> store_;
  std::unique_ptr<StoreTileSource> source_;
  StoreRepairLedger ledger_;
  std::string uri_;
};

// What a re-validation after a conflict decided.
struct RepairRevalidation {
  std::string evidence_json;  // a JSON object, replaces the request's
  bool publish = false;       // the gate's new decision (and publishing allowed)
};

struct RepairCommitRequest {
  TileKey key;
  TileCloud cloud;
  // The head the repair replaces (nullopt: the tile had none).
  std::optional<std::int64_t> based_on_version;
  std::string author;
  std::string message;
  std::string evidence_json;  // a JSON object; "conflict_retries" is added when retried
  bool publish = false;       // the gate passed and publishing is allowed
  int max_retries = 1;
  TileCodecOptions codec;
  // Called with the new head (nullopt: the tile has none now) after a
  // conflict, before the retry. Unset: the first evidence and decision stand.
  std::function<Result<RepairRevalidation>(const std::optional<TileVersionInfo>& new_head)> revalidate;
};

struct RepairCommitOutcome {
  TileVersionInfo proposed;                  // as committed
  std::optional<TileVersionInfo> published;  // when it became the head
  int conflict_retries = 0;
  std::optional<std::int64_t> replaced_version;  // the head it was finally based on
  bool revalidated = false;                      // the evidence and decision are from a re-validation
  std::string publish_error;                     // why publishing failed (it stays proposed)
};

// kAborted when the head moved more than max_retries times; kInvalidArgument
// for a cloud the codec refuses or evidence that is not a JSON object; the
// ledger's and revalidate's errors as they come (nothing was committed then).
Result<RepairCommitOutcome> commit_repair(RepairLedger& ledger, const RepairCommitRequest& request);
Result<RepairCommitOutcome> commit_repair(TileStore& store, MapId map, const RepairCommitRequest& request);

}  // namespace fleetmap
