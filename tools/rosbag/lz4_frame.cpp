#include "tools/rosbag/lz4_frame.hpp"

#include <lz4frame.h>

#include <memory>

namespace fleetmap::rosbag {

Status lz4_frame_decompress(std::string_view in, char* out, std::size_t out_size, const std::string& fail) {
  LZ4F_dctx* raw = nullptr;
  if (LZ4F_isError(LZ4F_createDecompressionContext(&raw, LZ4F_VERSION))) return Internal(fail + "no context");
  std::unique_ptr<LZ4F_dctx, decltype(&LZ4F_freeDecompressionContext)> ctx(raw, &LZ4F_freeDecompressionContext);
  std::size_t out_pos = 0, in_pos = 0;
  for (;;) {
    std::size_t out_n = out_size - out_pos, in_n = in.size() - in_pos;
    const std::size_t hint = LZ4F_decompress(ctx.get(), out + out_pos, &out_n, in.data() + in_pos, &in_n, nullptr);
    if (LZ4F_isError(hint)) return DataLoss(fail + LZ4F_getErrorName(hint));
    out_pos += out_n;
    in_pos += in_n;
    if (hint == 0) break;  // frame complete
    if (in_n == 0 && out_n == 0) return DataLoss(fail + "the frame ends early or is larger than stated");
  }
  if (out_pos != out_size) return DataLoss(fail + "size differs from the stated uncompressed size");
  return Status::Ok();
}

}  // namespace fleetmap::rosbag
