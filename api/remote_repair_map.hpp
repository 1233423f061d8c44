// RemoteRepairMap: the repair engine's view of a map on a fleetmap server
// (`fleetmap repair --server URL --token T`), so that repairs run on another
// machine than the map, with the server's credentials and rules.
//
// - Reads: the published heads through the robot-side TileClient
//   (api/tile_client.hpp), revalidated with the server on every fetch by
//   default (a 304 costs no body), so anchors, held-out targets and seams are
//   judged against the heads the fleet is served. Flags and heads are the
//   server's GET /flagged and GET /tiles/{ix}/{iy}.
// - Writes: POST /tiles/{ix}/{iy}/versions (based_on_version, state, source,
//   message, evidence_json) and POST .../versions/{v}/publish. The server
//   attributes them to the token's name; both need the operator role, and
//   check_can_commit() asks GET /auth/whoami before any work is done.
// - Confirmations: POST .../versions/{v}/confirm with {"evidence": ...}
//   (api/routes_repair_confirmation.cpp), the operator role too; the server
//   attributes and stamps it. A confirmation is the same verdict on the same
//   head however often it lands, so, unlike a commit, it is retried like a
//   read when no answer came.
// - Failures: a 409 is kAborted (commit_repair re-validates and retries on
//   the new head). Writes are sent once, never blindly re-sent (a re-sent
//   proposal would land twice: proposals do not move the head). When a
//   write gets no answer, the tile's history tells whether it landed (same
//   content hash on the same parent); if the server cannot say either, the
//   error says the outcome is unknown and where to look.
//
// Thread safety: one repair run at a time; not for concurrent callers.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "api/http_transport.hpp"
#include "api/tile_client.hpp"
#include "repair/repair_commit.hpp"

namespace fleetmap::api {

struct RemoteRepairMapSettings {
  std::string server_url;  // http://HOST:PORT
  std::string map_name;
  std::string token;  // bearer secret; commits and publishing need the operator role
  double connect_timeout_s = 2.0;
  double request_timeout_s = 30.0;  // a commit uploads a whole tile
  int max_attempts = 3;             // reads only; writes are sent once
  double backoff_initial_s = 0.05;
  double backoff_max_s = 1.0;
  // How long a fetched head is trusted before the next fetch asks the
  // server again (0: every fetch asks).
  double revalidate_after_s = 0.0;
  std::size_t memory_cache_bytes = 256u << 20;
};

class RemoteRepairMap final : public RepairMap {
 public:
  // Fetches the map's metadata; kUnavailable when the server does not answer,
  // kUnauthenticated / kPermissionDenied / kNotFound as the server says.
  static Result<std::unique_ptr<RemoteRepairMap>> connect(RemoteRepairMapSettings settings);

  Result<std::optional<TileVersionInfo>> head(TileKey key) override;
  Result<TileVersionInfo> commit(const CommitRequest& request) override;
  // `author` is not sent: the server records the token's name.
  Result<TileVersionInfo> publish(TileKey key, std::int64_t version, const std::string& author) override;
  const MapInfo& info() const override { return tiles_->map(); }
  TileSource& tiles() override { return *tiles_; }
  Result<std::vector<TileValidity>> flagged() override;
  // `author` is not sent: the server records the token's name.
  Result<TileValidity> confirm_head(TileKey key, std::int64_t head_version, const std::string& author,
                                    const std::string& evidence_json) override;
  Status check_can_commit() override;
  Status verify_reads_current() override;
  std::string describe() const override;

  // The token's name as the server knows it (after check_can_commit); the
  // author of every version this map commits.
  const std::string& token_name() const { return token_name_; }

 private:
  RemoteRepairMap(RemoteRepairMapSettings settings, std::unique_ptr<TileClient> tiles,
                  std::unique_ptr<HttpTransport> transport);
  std::string tile_path(TileKey key) const;
  // After a write got no answer: the version in the tile's history with this
  // content on this parent, nullopt when there is none; kUnavailable when
  // the history cannot be read either.
  Result<std::optional<TileVersionInfo>> find_landed(TileKey key, const std::string& content_hash,
                                                     std::optional<std::int64_t> parent);

  const RemoteRepairMapSettings settings_;
  std::unique_ptr<TileClient> tiles_;
  std::unique_ptr<HttpTransport> transport_;
  const std::string map_path_;  // /api/v1/maps/<map>
  std::string token_name_;
  std::uint64_t reads_not_current_seen_ = 0;  // TileClient failures + offline_served at the last check
};

}  // namespace fleetmap::api
