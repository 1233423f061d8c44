#include "storage/sha256.hpp"

#include <openssl/evp.h>

#include <cassert>

namespace fleetmap {

std::string sha256_hex(std::string_view bytes) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int digest_len = 0;
  // EVP_Digest only fails on allocation failure or a missing provider; both
  // are environment bugs, not input errors. An empty string then matches no
  // stored hash, so a failure can never pass as a valid content hash.
  const int ok = EVP_Digest(bytes.data(), bytes.size(), digest, &digest_len, EVP_sha256(), nullptr);
  assert(ok == 1 && digest_len == 32);
  if (ok != 1) return {};
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex(2 * digest_len, '0');
  for (unsigned int i = 0; i < digest_len; ++i) {
    hex[2 * i] = kHex[digest[i] >> 4];
    hex[2 * i + 1] = kHex[digest[i] & 0x0F];
  }
  return hex;
}

}  // namespace fleetmap
