// TileStore: the storage interface every backend implements (SQLite embedded,
// PostgreSQL for fleets). Callers (mapserver, api, repair, tools) only see
// this header; backends are created by storage/open_store.hpp from a URI.
//
// Model
// - A store holds any number of maps, each named and georeferenced (MapInfo).
// - A tile's geometry lives in append-only versions 1, 2, 3 ... Each version
//   has a state: proposed (awaiting review), published (part of the map) or
//   rejected. The published head of a tile is its newest published version.
// - Each publication (a version becoming the head) takes the next value of the
//   map's revision counter, so "what changed since revision R" is a range scan.
// - A commit names the head it was based on (std::nullopt: "this tile must not
//   exist yet"). If the head moved on, the commit is refused with kAborted and
//   nothing is written. Publishing a proposed version re-checks the same rule.
// - Validity (score + evidence) lives beside the versions: changing it never
//   changes a blob or its content hash.
//
// Thread safety: implementations are safe to call from many threads at once.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "storage/status.hpp"
#include "storage/tile_key.hpp"

namespace fleetmap {

using MapId = std::int64_t;

struct GeoOrigin {
  double lat_deg = 0.0;
  double lon_deg = 0.0;
  double alt_m = 0.0;
};

struct MapInfo {
  MapId id = 0;  // assigned by the store
  std::string name;
  // The metric map frame: local east-north-up tangent plane at `origin`.
  std::string frame = "enu";
  GeoOrigin origin;
  double tile_size_m = 20.0;
  double quantization_m = 0.001;
  std::int64_t created_unix_ms = 0;  // assigned by the store
  std::string description;
};

enum class VersionSource { kSurvey, kRepair, kManual };
enum class VersionState { kProposed, kPublished, kRejected };

const char* to_string(VersionSource source);
const char* to_string(VersionState state);
std::optional<VersionSource> parse_version_source(const std::string& text);
std::optional<VersionState> parse_version_state(const std::string& text);

struct TileVersionInfo {
  TileKey key;
  std::int64_t version = 0;                    // 1, 2, 3 ... per tile
  std::optional<std::int64_t> parent_version;  // the head it was based on
  std::string author;
  VersionSource source = VersionSource::kSurvey;
  VersionState state = VersionState::kProposed;
  std::int64_t created_unix_ms = 0;
  std::string message;
  std::uint64_t point_count = 0;
  std::string content_hash;  // lowercase hex SHA-256 of the blob: the ETag
  std::uint64_t blob_bytes = 0;
  std::optional<std::int64_t> revision;     // map revision at which it was published
  std::optional<std::int64_t> rollback_of;  // set when its content copies an older version
  std::string evidence_json;                // free-form JSON attached by the committer
};

struct TileBlob {
  TileVersionInfo info;
  std::string bytes;  // an encoded tile (storage/tile_codec.hpp)
};

struct CommitRequest {
  TileKey key;
  std::optional<std::int64_t> based_on_version;  // nullopt: the tile must have no head
  std::string blob;                              // encoded tile; its hash is computed by the store
  std::uint64_t point_count = 0;
  std::string author;
  VersionSource source = VersionSource::kSurvey;
  // kPublished makes it the head at once; kProposed waits for publish_version.
  VersionState state = VersionState::kPublished;
  std::string message;
  std::string evidence_json;
};

struct TileValidity {
  TileKey key;
  double score = 1.0;  // [0, 1]; 1 = the map matches the world
  bool flagged = false;
  std::string evidence_json;  // what the score was computed from
  std::int64_t updated_unix_ms = 0;
};

// Evidence from one robot about one tile, as the localizer judged it while
// driving (issue: mismatch detection). Reports are append-only; `report_uid`
// is chosen by the sender so that a retried upload is never stored twice.
struct MismatchReport {
  std::int64_t id = 0;  // assigned by the store
  std::string report_uid;
  TileKey key;
  std::string robot_id;
  std::int64_t observed_unix_ms = 0;
  std::int64_t received_unix_ms = 0;  // assigned by the store
  std::int64_t tile_version = 0;      // the version the robot localized against
  std::uint64_t points_in_tile = 0;
  double inlier_ratio = 1.0;                // scan points that fit the tile's distributions
  double unexplained_ratio = 0.0;           // scan points where the map has nothing
  double free_space_violation_ratio = 0.0;  // map points the lidar saw through
  double pose_disagreement_m = 0.0;         // NDT vs GNSS/IMU prediction
  double pose_std_m = 0.0;                  // robot pose uncertainty when observed
  std::string author;                       // the token that uploaded it
  std::string detail_json;
};

enum class Role { kReader, kRobot, kOperator, kAdmin };
const char* to_string(Role role);
std::optional<Role> parse_role(const std::string& text);

// An API token as stored: only the SHA-256 of the secret is kept.
struct ApiToken {
  std::int64_t id = 0;  // assigned by the store
  std::string name;     // unique, shown in version history as the author
  Role role = Role::kReader;
  std::string secret_sha256_hex;
  std::int64_t created_unix_ms = 0;
  std::optional<std::int64_t> revoked_unix_ms;
};

// An inclusive key range [min, max] in both axes.
struct TileKeyRange {
  TileKey min;
  TileKey max;
};

// A group of writes that land together or not at all. Destroying a batch that
// was not committed rolls it back: nothing it wrote is visible afterwards.
class TileWriteBatch {
 public:
  virtual ~TileWriteBatch() = default;
  virtual Result<TileVersionInfo> commit(const CommitRequest& request) = 0;
  virtual Status finish() = 0;  // make every write durable and visible
};

// A batch whose map is created inside it (TileStore::begin_batch_with_new_map).
struct NewMapBatch {
  MapInfo map;  // as stored, id assigned
  std::unique_ptr<TileWriteBatch> batch;
};

class TileStore {
 public:
  virtual ~TileStore() = default;

  // Maps.
  virtual Result<MapInfo> create_map(const MapInfo& info) = 0;  // kAlreadyExists if the name is taken
  virtual Result<MapInfo> map_info(const std::string& name) = 0;
  virtual Result<std::vector<MapInfo>> list_maps() = 0;
  virtual Result<std::int64_t> current_revision(MapId map) = 0;

  // Commits. kAborted when based_on_version is not the current head.
  virtual Result<TileVersionInfo> commit(MapId map, const CommitRequest& request) = 0;
  virtual Result<std::unique_ptr<TileWriteBatch>> begin_batch(MapId map) = 0;
  // A batch that first creates the map (kAlreadyExists if the name is taken):
  // the map becomes visible with the batch's finish(), and a batch destroyed
  // unfinished leaves no map behind, so a failed import of a new map leaves
  // the store as it was.
  virtual Result<NewMapBatch> begin_batch_with_new_map(const MapInfo& info) = 0;
  // Proposed -> published (kAborted if the head moved past its parent).
  virtual Result<TileVersionInfo> publish_version(MapId map, TileKey key, std::int64_t version,
                                                  const std::string& author) = 0;
  virtual Result<TileVersionInfo> reject_version(MapId map, TileKey key, std::int64_t version,
                                                 const std::string& author, const std::string& reason) = 0;
  // A new published version whose content is `to_version`'s, based on `based_on_version`.
  virtual Result<TileVersionInfo> rollback(MapId map, TileKey key, std::int64_t to_version,
                                           std::int64_t based_on_version, const std::string& author,
                                           const std::string& message) = 0;

  // Reads.
  virtual Result<TileVersionInfo> head(MapId map, TileKey key) = 0;  // kNotFound when no head
  virtual Result<TileVersionInfo> version_info(MapId map, TileKey key, std::int64_t version) = 0;
  virtual Result<TileBlob> read_head(MapId map, TileKey key) = 0;
  virtual Result<TileBlob> read_version(MapId map, TileKey key, std::int64_t version) = 0;
  virtual Result<std::vector<TileVersionInfo>> history(MapId map, TileKey key) = 0;  // oldest first
  // Heads of all tiles in `range` (or the whole map), ordered by key. Uses the key index.
  virtual Result<std::vector<TileVersionInfo>> list_heads(MapId map, std::optional<TileKeyRange> range) = 0;
  // Versions published at revisions > `since_revision`, ascending, at most `limit`.
  virtual Result<std::vector<TileVersionInfo>> changes_since(MapId map, std::int64_t since_revision,
                                                             std::size_t limit) = 0;
  virtual Result<std::vector<TileVersionInfo>> list_proposed(MapId map) = 0;

  // Validity, beside the geometry.
  virtual Status put_validity(MapId map, const TileValidity& validity) = 0;
  virtual Result<TileValidity> validity(MapId map, TileKey key) = 0;  // kNotFound if never scored
  virtual Result<std::vector<TileValidity>> list_validity(MapId map, bool flagged_only) = 0;

  // Mismatch reports. add_report with a report_uid already stored returns the
  // stored report unchanged (idempotent retry), not an error.
  virtual Result<MismatchReport> add_report(MapId map, const MismatchReport& report) = 0;
  // Reports with id > after_id, ascending, at most `limit`; optionally of one tile.
  virtual Result<std::vector<MismatchReport>> list_reports(MapId map, std::int64_t after_id, std::optional<TileKey> key,
                                                           std::size_t limit) = 0;

  // The fusion backlog: tiles whose validity may not yet reflect their stored
  // reports or head (mapserver/validity_updater.hpp fuses them). add_report
  // (when it inserts) and a new head on a tile that has a validity list the
  // tile in their own transaction and raise its generation; clearing with the
  // generation read before a fusion began removes the tile only if no such
  // write came since, so nothing acknowledged is ever left unfused.
  virtual Result<std::int64_t> fusion_backlog_generation(MapId map, TileKey key) = 0;  // 0: not listed
  // Listed tiles after `after` (or from the start) in (ix, iy) order, at most `limit`.
  virtual Result<std::vector<TileKey>> list_fusion_backlog(MapId map, std::optional<TileKey> after,
                                                           std::size_t limit) = 0;
  virtual Status clear_fusion_backlog(MapId map, TileKey key, std::int64_t generation) = 0;

  // API tokens (shared by every map in the store).
  virtual Result<ApiToken> add_token(const ApiToken& token) = 0;                  // kAlreadyExists on a taken name
  virtual Result<ApiToken> find_token(const std::string& secret_sha256_hex) = 0;  // kNotFound, or revoked
  virtual Result<std::vector<ApiToken>> list_tokens() = 0;
  virtual Status revoke_token(const std::string& name) = 0;
};

}  // namespace fleetmap
