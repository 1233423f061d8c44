#include "storage/sha256.hpp"

#include <openssl/evp.h>

#include <cassert>

namespace fleetmap {

namespace {

std::string to_hex(const unsigned char* digest, unsigned int digest_len) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex(2 * digest_len, '0');
  for (unsigned int i = 0; i < digest_len; ++i) {
    hex[2 * i] = kHex[digest[i] >> 4];
    hex[2 * i + 1] = kHex[digest[i] & 0x0F];
  }
  return hex;
}

}  // namespace

std::string sha256_hex(std::string_view bytes) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int digest_len = 0;
  // EVP_Digest only fails on allocation failure or a missing provider; both
  // are environment bugs, not input errors. An empty string then matches no
  // stored hash, so a failure can never pass as a valid content hash.
  const int ok = EVP_Digest(bytes.data(), bytes.size(), digest, &digest_len, EVP_sha256(), nullptr);
  assert(ok == 1 && digest_len == 32);
  if (ok != 1) return {};
  return to_hex(digest, digest_len);
}

// As above, EVP failures here are environment bugs; an empty digest then
// never equals a real one, so a verification fails rather than passes.
Sha256Stream::Sha256Stream() : ctx_(EVP_MD_CTX_new()) {
  const int ok = ctx_ != nullptr ? EVP_DigestInit_ex(static_cast<EVP_MD_CTX*>(ctx_), EVP_sha256(), nullptr) : 0;
  assert(ok == 1);
  (void)ok;
}

Sha256Stream::~Sha256Stream() { EVP_MD_CTX_free(static_cast<EVP_MD_CTX*>(ctx_)); }

void Sha256Stream::update(std::string_view bytes) {
  if (ctx_ != nullptr) EVP_DigestUpdate(static_cast<EVP_MD_CTX*>(ctx_), bytes.data(), bytes.size());
}

std::string Sha256Stream::finish_hex() {
  auto* ctx = static_cast<EVP_MD_CTX*>(ctx_);
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int digest_len = 0;
  if (ctx == nullptr || EVP_DigestFinal_ex(ctx, digest, &digest_len) != 1) return {};
  EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr);
  return to_hex(digest, digest_len);
}

}  // namespace fleetmap
