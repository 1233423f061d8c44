// SHA-256 content hashes (the ETag of a tile blob, the stored form of API
// token secrets), computed by OpenSSL's EVP interface.
#pragma once

#include <string>
#include <string_view>

namespace fleetmap {

// Lowercase hex SHA-256 of arbitrary bytes (64 characters).
std::string sha256_hex(std::string_view bytes);

// An incremental SHA-256 over many pieces (a digest of a whole store's rows,
// streamed, for `fleetmap migrate`'s verification).
class Sha256Stream {
 public:
  Sha256Stream();
  ~Sha256Stream();
  Sha256Stream(const Sha256Stream&) = delete;
  Sha256Stream& operator=(const Sha256Stream&) = delete;

  void update(std::string_view bytes);
  // Lowercase hex of everything fed so far; the stream starts over afterwards.
  std::string finish_hex();

 private:
  void* ctx_;  // EVP_MD_CTX
};

}  // namespace fleetmap
