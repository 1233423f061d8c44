#include "mapserver/lzf.hpp"

#include <cstring>
#include <string>

namespace fleetmap {

Status lzf_decompress(const std::uint8_t* in, std::size_t in_size, std::uint8_t* out, std::size_t out_size) {
  std::size_t ip = 0;
  std::size_t op = 0;
  while (ip < in_size) {
    const unsigned ctrl = in[ip++];
    if (ctrl < 32) {
      const std::size_t run = ctrl + 1u;
      if (run > in_size - ip) return DataLoss("LZF: literal run past the end of the input");
      if (run > out_size - op) return DataLoss("LZF: literal run past the end of the output");
      std::memcpy(out + op, in + ip, run);
      ip += run;
      op += run;
      continue;
    }
    std::size_t length = ctrl >> 5;
    if (length == 7) {
      if (ip >= in_size) return DataLoss("LZF: truncated back-reference length");
      length += in[ip++];
    }
    length += 2;
    if (ip >= in_size) return DataLoss("LZF: truncated back-reference distance");
    const std::size_t distance = ((static_cast<std::size_t>(ctrl & 0x1fu) << 8) | in[ip++]) + 1u;
    if (distance > op) return DataLoss("LZF: back reference before the start of the output");
    if (length > out_size - op) return DataLoss("LZF: back reference past the end of the output");
    // Byte by byte on purpose: a reference may overlap the bytes it produces
    // (distance < length repeats a pattern), which memcpy/memmove would not.
    const std::uint8_t* ref = out + (op - distance);
    for (std::size_t i = 0; i < length; ++i) out[op + i] = ref[i];
    op += length;
  }
  if (op != out_size) {
    return DataLoss("LZF: payload decompressed to " + std::to_string(op) + " bytes, header says " +
                    std::to_string(out_size));
  }
  return Status::Ok();
}

}  // namespace fleetmap
