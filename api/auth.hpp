// Bearer-token authentication and role checks for the HTTP API.
//
// Secrets are random 32-byte values shown once (`fleetmap token add`); the
// store keeps only their SHA-256, so a leaked database does not leak tokens.
// Roles are ordered reader < robot < operator < admin and a role grants every
// lower one. Lookups are cached for a short TTL so that a busy server does not
// hit the database on every request; a revocation therefore takes effect
// within `cache_ttl_s` (default 2 s) on a running server.
//
// Thread safety: TokenAuthenticator is safe to call from many threads.
#pragma once

#include <chrono>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::api {

// True when `have` is at least `need` in reader < robot < operator < admin.
bool role_allows(Role have, Role need);

// Token names appear as authors in version history and in HTTP headers:
// 1..64 characters of [A-Za-z0-9._-].
Status validate_token_name(const std::string& name);

// 32 bytes from /dev/urandom as base64url without padding (43 characters).
Result<std::string> generate_token_secret();

// The value stored for a secret: lowercase hex SHA-256.
std::string hash_token_secret(const std::string& secret);

// Extracts the secret from "Bearer <secret>"; kUnauthenticated when malformed.
Result<std::string> parse_bearer(const std::string& authorization_header);

struct AuthSettings {
  double cache_ttl_s = 2.0;
};

class TokenAuthenticator {
 public:
  TokenAuthenticator(TileStore& store, AuthSettings settings);

  // The token behind an Authorization header value: kUnauthenticated if the
  // header is missing/malformed or the secret is unknown or revoked.
  Result<ApiToken> authenticate(const std::string& authorization_header);

  // kPermissionDenied when the token's role is below `need`.
  static Status authorize(const ApiToken& token, Role need);

 private:
  struct CachedToken {
    std::optional<ApiToken> token;  // nullopt: known to be invalid
    std::chrono::steady_clock::time_point fetched;
  };

  TileStore& store_;
  AuthSettings settings_;
  std::mutex mutex_;
  std::unordered_map<std::string, CachedToken> cache_;  // keyed by secret hash
};

}  // namespace fleetmap::api
