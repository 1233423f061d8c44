#include <gtest/gtest.h>

#include <random>
#include <string>

#include "storage/crc32c.hpp"
#include "storage/sha256.hpp"

namespace fleetmap {
namespace {

TEST(Crc32c, MatchesPublishedCheckValues) {
  // RFC 3720 (iSCSI) B.4 and the standard "123456789" check value.
  EXPECT_EQ(crc32c("123456789"), 0xE3069283u);
  EXPECT_EQ(crc32c(std::string(32, '\0')), 0x8A9136AAu);
  EXPECT_EQ(crc32c(std::string(32, '\xff')), 0x62A8AB43u);
  EXPECT_EQ(crc32c(""), 0u);
}

TEST(Crc32c, ChunkedEqualsWhole) {
  std::string data;
  for (int i = 0; i < 1000; ++i) data.push_back(static_cast<char>(i * 37 + 11));
  for (std::size_t split : {0u, 1u, 7u, 8u, 9u, 500u, 999u, 1000u}) {
    const std::string_view all(data);
    EXPECT_EQ(crc32c(all.substr(split), crc32c(all.substr(0, split))), crc32c(all)) << "split " << split;
  }
}

// crc32c (SSE4.2 where the CPU has it) equals the table version on every
// length around the 8-byte steps, at every alignment, chained or not.
TEST(Crc32c, EqualsTheTableVersionOnRandomBytes) {
  std::mt19937 rng(32);
  std::string data(4096 + 16, '\0');
  for (char& c : data) c = static_cast<char>(rng());
  for (std::size_t offset = 0; offset < 8; ++offset) {
    for (std::size_t length : {0u, 1u, 3u, 7u, 8u, 9u, 15u, 16u, 17u, 63u, 64u, 65u, 1000u, 4096u}) {
      const std::string_view piece = std::string_view(data).substr(offset, length);
      EXPECT_EQ(crc32c(piece), crc32c_by_table(piece)) << offset << " " << length;
      EXPECT_EQ(crc32c(piece, 0x12345678u), crc32c_by_table(piece, 0x12345678u)) << offset << " " << length;
    }
  }
  EXPECT_EQ(crc32c_by_table("123456789"), 0xE3069283u);
}

TEST(Sha256, MatchesFips180Vectors) {
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

}  // namespace
}  // namespace fleetmap
