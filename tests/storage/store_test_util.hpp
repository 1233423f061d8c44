// Helpers shared by the storage tests: temp dirs, seeded tile blobs, and raw
// SQL access to a store's file (to inspect or corrupt what the store wrote).
#pragma once

#include <sqlite3.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>

#include "storage/tile_codec.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::testing {

// A fresh directory under the system temp dir, removed with its contents.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "fleetmap_storage_XXXXXX").string();
    char* made = ::mkdtemp(pattern.data());
    EXPECT_NE(made, nullptr);
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

// An encoded tile of `n` seeded random points for `key` (1 mm quantization).
inline std::string make_blob(TileKey key, std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> xy(0.0f, 20.0f);
  TileCloud cloud;
  cloud.key = key;
  for (std::size_t i = 0; i < n; ++i) cloud.points.push_back({xy(rng), xy(rng), xy(rng) * 0.1f, 0.0f});
  auto blob = encode_tile(cloud);
  EXPECT_TRUE(blob.ok()) << blob.status();
  return blob.ok() ? *blob : std::string();
}

inline CommitRequest make_commit(TileKey key, std::optional<std::int64_t> based_on, unsigned seed,
                                 std::size_t n = 50, VersionState state = VersionState::kPublished) {
  CommitRequest r;
  r.key = key;
  r.based_on_version = based_on;
  r.blob = make_blob(key, n, seed);
  r.point_count = n;
  r.author = "tester";
  r.source = VersionSource::kSurvey;
  r.state = state;
  r.message = "seed " + std::to_string(seed);
  return r;
}

// Direct SQL on a database file, bypassing the store.
class RawDb {
 public:
  explicit RawDb(const std::string& path) {
    EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr), SQLITE_OK);
    sqlite3_busy_timeout(db_, 5000);
  }
  ~RawDb() { sqlite3_close_v2(db_); }
  RawDb(const RawDb&) = delete;
  RawDb& operator=(const RawDb&) = delete;

  void exec(const std::string& sql) {
    char* error = nullptr;
    const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error);
    EXPECT_EQ(rc, SQLITE_OK) << sql << ": " << (error ? error : "");
    sqlite3_free(error);
  }
  std::int64_t int_value(const std::string& sql) {
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
    std::int64_t v = -1;
    if (stmt != nullptr && sqlite3_step(stmt) == SQLITE_ROW) v = sqlite3_column_int64(stmt, 0);
    sqlite3_finalize(stmt);
    return v;
  }
  std::string text_rows(const std::string& sql) {  // every row's columns joined, one per line
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
    std::string out;
    while (stmt != nullptr && sqlite3_step(stmt) == SQLITE_ROW) {
      for (int c = 0; c < sqlite3_column_count(stmt); ++c) {
        const auto* t = sqlite3_column_text(stmt, c);
        out += (t ? reinterpret_cast<const char*>(t) : "NULL");
        out += c + 1 < sqlite3_column_count(stmt) ? "|" : "\n";
      }
    }
    sqlite3_finalize(stmt);
    return out;
  }
  // Replaces a blob column value of one row.
  void set_blob(const std::string& update_sql_with_one_param, const std::string& bytes) {
    sqlite3_stmt* stmt = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db_, update_sql_with_one_param.c_str(), -1, &stmt, nullptr), SQLITE_OK);
    sqlite3_bind_blob64(stmt, 1, bytes.data(), bytes.size(), SQLITE_TRANSIENT);
    EXPECT_EQ(sqlite3_step(stmt), SQLITE_DONE);
    sqlite3_finalize(stmt);
  }
  std::string blob_value(const std::string& sql) {
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
    std::string v;
    if (stmt != nullptr && sqlite3_step(stmt) == SQLITE_ROW) {
      v.assign(static_cast<const char*>(sqlite3_column_blob(stmt, 0)), static_cast<std::size_t>(sqlite3_column_bytes(stmt, 0)));
    }
    sqlite3_finalize(stmt);
    return v;
  }

 private:
  sqlite3* db_ = nullptr;
};

}  // namespace fleetmap::testing
