// Moving a whole tile store to another backend (`fleetmap migrate`), and the
// digest that proves the copy equal.
//
// migrate_store copies, in this order: API tokens, then per map (by name) the
// map row, every tile version with its blob (in (ix, iy, version) order), the
// validity rows, the mismatch reports (by id) and the map's revision counter.
// Each batch is one destination transaction carrying its progress marker
// (storage/store_transfer.hpp), so a run that is killed resumes after its last
// committed batch when started again with the same job, and replayed rows are
// skipped, never doubled.
//
// Memory is bounded by one page of row metadata (batch_rows) plus one
// batch's blobs (batch_bytes, or one blob if a single blob is larger).
//
// At the end both stores are digested and must agree (counts and SHA-256 per
// map, tokens); only then is the progress marker removed. The source should
// be quiescent (servers stopped or read-only): rows written to it during the
// copy make the digests differ and the run fail rather than pass silently.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "storage/status.hpp"
#include "storage/store_transfer.hpp"

namespace fleetmap {

struct MapDigest {
  std::string name;
  std::int64_t revision = 0;
  std::uint64_t versions = 0;
  std::uint64_t heads = 0;
  std::uint64_t validity = 0;
  std::uint64_t reports = 0;
  std::uint64_t blob_bytes = 0;  // sum over versions, as their rows record
  std::string sha256;            // over every row of the map, in a fixed order
};

struct StoreDigest {
  std::vector<MapDigest> maps;  // by name
  std::uint64_t tokens = 0;
  std::string tokens_sha256;
  std::string sha256;  // over all of the above
};

// Reads every row of `store`. With `verify_blobs`, each version's blob is read
// back (checked by the store's CRCs) and its SHA-256 compared with the
// version's content hash: kDataLoss on any difference.
Result<StoreDigest> digest_store(StoreTransfer& store, bool verify_blobs);

struct MigrationOptions {
  std::string job;                              // names the copy's progress marker; required
  std::size_t batch_rows = 256;                 // rows per destination transaction, >= 1
  std::size_t batch_bytes = 32u << 20;          // blob bytes per destination transaction
  std::size_t stop_after_batches = 0;           // > 0: stop with kAborted after that many batches (a kill, for tests)
  bool verify_blobs = true;                     // re-read and hash every blob in the destination at the end
  std::function<void(const std::string&)> log;  // progress lines; may be empty
};

struct MigrationReport {
  std::uint64_t batches = 0;  // destination transactions this run
  std::uint64_t tokens = 0;   // rows sent this run (replayed ones included)
  std::uint64_t versions = 0;
  std::uint64_t validity = 0;
  std::uint64_t reports = 0;
  std::uint64_t blob_bytes = 0;
  std::uint64_t resumed_stages = 0;  // stages that started from an earlier run's marker
  StoreDigest source;
  StoreDigest destination;
};

Result<MigrationReport> migrate_store(StoreTransfer& from, StoreTransfer& to, const MigrationOptions& options);

}  // namespace fleetmap
