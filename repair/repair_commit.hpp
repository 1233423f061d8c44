// Committing a rebuilt tile: always as a *proposed* version first (source =
// repair, based on the head it replaces, the validation figures attached as
// evidence), then published only when the gate said so and the caller
// allows it. The store's optimistic concurrency does the rest:
//  - the commit names the head the repair replaced; if another commit moved
//    the head meanwhile, the store refuses it (kAborted). The repair does not
//    depend on the old head's content (it is rebuilt from sweeps), so it is
//    retried on the new head, at most max_retries times, and the evidence
//    says which head it finally replaced. With max_retries = 0 the conflict
//    is returned to the caller.
//  - publishing re-checks the head; a conflict there leaves the version
//    proposed for an operator.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "storage/tile_cloud.hpp"
#include "storage/tile_codec.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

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
};

struct RepairCommitOutcome {
  TileVersionInfo proposed;                  // as committed
  std::optional<TileVersionInfo> published;  // when it became the head
  int conflict_retries = 0;
  std::optional<std::int64_t> replaced_version;  // the head it was finally based on
  std::string publish_error;                 // why publishing failed (it stays proposed)
};

// kAborted when the head moved more than max_retries times; kInvalidArgument
// for a cloud the codec refuses; other store errors as they come.
Result<RepairCommitOutcome> commit_repair(TileStore& store, MapId map, const RepairCommitRequest& request);

}  // namespace fleetmap
