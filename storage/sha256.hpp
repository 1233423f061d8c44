// SHA-256 content hashes (the ETag of a tile blob, the stored form of API
// token secrets), computed by OpenSSL's EVP interface.
#pragma once

#include <string>
#include <string_view>

namespace fleetmap {

// Lowercase hex SHA-256 of arbitrary bytes (64 characters).
std::string sha256_hex(std::string_view bytes);

}  // namespace fleetmap
