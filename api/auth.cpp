#include "api/auth.hpp"

#include <array>
#include <cctype>
#include <fstream>

#include "storage/tile_codec.hpp"

namespace fleetmap::api {

bool role_allows(Role have, Role need) { return static_cast<int>(have) >= static_cast<int>(need); }

Status validate_token_name(const std::string& name) {
  if (name.empty() || name.size() > 64) return InvalidArgument("token name must have 1..64 characters");
  for (const char c : name) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '.' || c == '_' || c == '-';
    if (!ok) return InvalidArgument("token name may only contain [A-Za-z0-9._-]: '" + name + "'");
  }
  return Status::Ok();
}

Result<std::string> generate_token_secret() {
  std::array<unsigned char, 32> bytes{};
  std::ifstream urandom("/dev/urandom", std::ios::binary);
  if (!urandom.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()))) {
    return Unavailable("cannot read /dev/urandom");
  }
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  std::string out;
  std::uint32_t buffer = 0;
  int bits = 0;
  for (const unsigned char b : bytes) {
    buffer = (buffer << 8) | b;
    bits += 8;
    while (bits >= 6) {
      bits -= 6;
      out.push_back(kAlphabet[(buffer >> bits) & 0x3f]);
    }
  }
  if (bits > 0) out.push_back(kAlphabet[(buffer << (6 - bits)) & 0x3f]);
  return out;
}

std::string hash_token_secret(const std::string& secret) { return sha256_hex(secret); }

Result<std::string> parse_bearer(const std::string& header) {
  if (header.empty()) return Unauthenticated("missing Authorization: Bearer <token>");
  static constexpr char kScheme[] = "bearer ";
  if (header.size() <= sizeof(kScheme) - 1) return Unauthenticated("malformed Authorization header");
  for (std::size_t i = 0; i + 1 < sizeof(kScheme); ++i) {
    if (std::tolower(static_cast<unsigned char>(header[i])) != kScheme[i]) {
      return Unauthenticated("Authorization must use the Bearer scheme");
    }
  }
  std::string secret = header.substr(sizeof(kScheme) - 1);
  while (!secret.empty() && (secret.back() == ' ' || secret.back() == '\t')) secret.pop_back();
  while (!secret.empty() && secret.front() == ' ') secret.erase(secret.begin());
  if (secret.empty() || secret.size() > 256) return Unauthenticated("malformed bearer token");
  return secret;
}

TokenAuthenticator::TokenAuthenticator(TileStore& store, AuthSettings settings)
    : store_(store), settings_(settings) {}

Result<ApiToken> TokenAuthenticator::authenticate(const std::string& authorization_header) {
  FLEETMAP_ASSIGN_OR_RETURN(const std::string secret, parse_bearer(authorization_header));
  const std::string hash = hash_token_secret(secret);
  const auto now = std::chrono::steady_clock::now();
  const auto ttl = std::chrono::duration<double>(settings_.cache_ttl_s);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = cache_.find(hash);
    if (it != cache_.end() && now - it->second.fetched < ttl) {
      if (!it->second.token) return Unauthenticated("unknown or revoked token");
      return *it->second.token;
    }
  }
  auto found = store_.find_token(hash);
  if (!found.ok() && found.status().code() != StatusCode::kNotFound) return found.status();
  std::lock_guard<std::mutex> lock(mutex_);
  // Bounded: a flood of random secrets must not grow the cache without limit.
  if (cache_.size() > 4096) cache_.clear();
  if (!found.ok()) {
    cache_[hash] = CachedToken{std::nullopt, now};
    return Unauthenticated("unknown or revoked token");
  }
  cache_[hash] = CachedToken{*found, now};
  return *found;
}

Status TokenAuthenticator::authorize(const ApiToken& token, Role need) {
  if (role_allows(token.role, need)) return Status::Ok();
  return PermissionDenied("token '" + token.name + "' has role " + to_string(token.role) + ", this needs " +
                          to_string(need));
}

}  // namespace fleetmap::api
