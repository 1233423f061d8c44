// LZF decompression, the codec of PCD's binary_compressed payloads.
//
// LZF (Marc Lehmann's liblzf format) is a byte stream of control bytes:
//   ctrl < 32      a literal run: the next ctrl + 1 bytes are copied as they are;
//   ctrl >= 32     a back reference: length (ctrl >> 5) + 2 (7 means "add the
//                  next byte"), distance ((ctrl & 31) << 8 | next byte) + 1
//                  back from the current output position; it may overlap.
// Written here from the format description so that decoding can check every
// bound: a corrupt payload is a kDataLoss, never a read or write out of range.
#pragma once

#include <cstddef>
#include <cstdint>

#include "storage/status.hpp"

namespace fleetmap {

// Decompresses `in` into exactly `out_size` bytes at `out`. Fails if the
// stream is malformed or does not produce exactly `out_size` bytes.
Status lzf_decompress(const std::uint8_t* in, std::size_t in_size, std::uint8_t* out, std::size_t out_size);

}  // namespace fleetmap
