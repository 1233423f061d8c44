// The TileStore conformance suite: every behaviour storage/tile_store.hpp
// promises, written once (tile_store_conformance.cpp) and run against every
// backend. A backend's test binary instantiates it with a factory:
//
//   INSTANTIATE_TEST_SUITE_P(Sqlite, TileStoreConformanceTest,
//                            ::testing::Values(BackendParam{"sqlite", make_sqlite_backend}),
//                            backend_param_name);
//
// Backend-specific behaviour (schema migrations, file formats, connection
// pools, crash safety, locking scope) stays in the backend's own test file.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "storage/tile_store.hpp"

namespace fleetmap::testing {

// One backend under test: a fresh, empty store per test case, handles on it,
// and raw SQL that bypasses the store (to inspect or corrupt what it wrote).
class TileStoreBackend {
 public:
  virtual ~TileStoreBackend() = default;

  // Prepares an empty store (a new file, a new schema). "" on success, else why not.
  virtual std::string prepare() = 0;
  // A handle on the prepared store. Several handles stand for several
  // processes or servers; `lock_timeout_ms` bounds a write's wait for a lock
  // another handle holds. nullptr (with a test failure) if it cannot open.
  virtual std::unique_ptr<TileStore> open(int lock_timeout_ms) = 0;
  // Drops what prepare() made.
  virtual void cleanup() = 0;

  // Raw SQL (the statements used by the suite are valid in both dialects).
  virtual void exec(const std::string& sql) = 0;
  virtual std::int64_t int_value(const std::string& sql) = 0;
  virtual std::string first_column_rows(const std::string& sql) = 0;  // one row per line
  // The single row of tile_blobs: read it, overwrite it.
  virtual std::string stored_blob() = 0;
  virtual void set_stored_blob(const std::string& bytes) = 0;
  // The plan of list_heads' key-range query, and the substrings that prove
  // it searches tile_heads' primary key instead of scanning the table.
  virtual std::string key_range_plan() = 0;
  virtual std::vector<std::string> key_range_plan_markers() = 0;
};

struct BackendParam {
  std::string name;
  std::function<std::unique_ptr<TileStoreBackend>()> make;
};

inline std::string backend_param_name(const ::testing::TestParamInfo<BackendParam>& info) { return info.param.name; }

// A fresh store with map "campus" (origin 48.1, 11.5, 520 m; 20 m tiles).
class TileStoreConformanceTest : public ::testing::TestWithParam<BackendParam> {
 protected:
  void SetUp() override;
  void TearDown() override;

  // Another handle on the same store: a restart, a second process or server.
  std::unique_ptr<TileStore> open_handle(int lock_timeout_ms = 5000) { return backend_->open(lock_timeout_ms); }
  std::int64_t count(const std::string& table) { return backend_->int_value("SELECT count(*) FROM " + table); }

  std::unique_ptr<TileStoreBackend> backend_;
  std::unique_ptr<TileStore> store_;
  MapId map_ = 0;
};

// After a backend migrated a version-1 store holding map "old" (created at
// 42 ms): checks the old data reads back and every later table works
// (tokens, validity, commits). Returns the old map's id (0 on failure).
MapId expect_usable_after_migration_from_version_1(TileStore& store);

}  // namespace fleetmap::testing
