// The tile blob's reader (storage/tile_codec.hpp): header checks, bounded
// varint streams, and a small pool of zstd decoders and their buffers.
#include <zstd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

#include "storage/crc32c.hpp"
#include "storage/internal/tile_format.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {
namespace {

using namespace tile_format;  // NOLINT(google-build-using-namespace): the format's own names

// Reads varints from a bounded span; every read is checked against the end.
class VarintReader {
 public:
  VarintReader(const char* begin, std::size_t size)
      : p_(reinterpret_cast<const unsigned char*>(begin)), end_(p_ + size) {}

  // False on a varint running past the end or longer than 10 bytes.
  bool next(std::uint64_t& value) {
    std::uint64_t v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (p_ == end_) return false;
      const unsigned char byte = *p_++;
      v |= static_cast<std::uint64_t>(byte & 0x7F) << shift;
      if ((byte & 0x80) == 0) {
        value = v;
        return true;
      }
    }
    return false;
  }
  bool at_end() const { return p_ == end_; }

 private:
  const unsigned char* p_;
  const unsigned char* end_;
};

struct ZstdDCtxDeleter {
  void operator()(ZSTD_DCtx* d) const { ZSTD_freeDCtx(d); }
};

// What one decode needs besides its output: a zstd context and the buffer the
// payload inflates into.
struct TileDecoder {
  std::unique_ptr<ZSTD_DCtx, ZstdDCtxDeleter> dctx{ZSTD_createDCtx()};
  std::string raw;
};

// Decoders are reused through one small process-wide pool, not one per
// thread: a server decodes commits on any of its many worker threads, and
// per-thread scratch would pin (threads x largest tile) for the life of the
// process. A decoder that finds the pool full, or grew past the retained
// size, is freed instead.
class TileDecoderPool {
 public:
  std::unique_ptr<TileDecoder> take() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!idle_.empty()) {
        std::unique_ptr<TileDecoder> d = std::move(idle_.back());
        idle_.pop_back();
        return d;
      }
    }
    return std::make_unique<TileDecoder>();
  }

  void give_back(std::unique_ptr<TileDecoder> d) {
    if (d->dctx == nullptr) return;
    if (d->raw.capacity() > kMaxRetainedTileDecodeBytes) std::string().swap(d->raw);
    std::lock_guard<std::mutex> lock(mutex_);
    if (idle_.size() < kMaxIdleTileDecoders) idle_.push_back(std::move(d));
  }

  TileDecoderPoolStats stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    TileDecoderPoolStats s;
    s.idle_decoders = idle_.size();
    for (const auto& d : idle_) s.retained_scratch_bytes += d->raw.capacity();
    return s;
  }

 private:
  mutable std::mutex mutex_;
  std::vector<std::unique_ptr<TileDecoder>> idle_;
};

TileDecoderPool& decoder_pool() {
  static TileDecoderPool pool;
  return pool;
}

// Header checks shared by peek and decode. `blob` is at least kTileHeaderBytes.
Result<TileBlobHeader> parse_header(std::string_view blob) {
  if (blob.size() < kTileHeaderBytes) {
    return DataLoss("tile blob truncated: " + std::to_string(blob.size()) + " bytes, the header alone needs " +
                    std::to_string(kTileHeaderBytes));
  }
  const char* h = blob.data();
  if (std::memcmp(h, kMagic, sizeof(kMagic)) != 0) {
    return InvalidArgument("not a fleetmap tile blob (bad magic)");
  }
  const std::uint32_t stored_header_crc = get_u32(h + kOffHeaderCrc);
  if (crc32c(std::string_view(h, kOffHeaderCrc)) != stored_header_crc) {
    return DataLoss("tile blob header checksum mismatch (corrupt header)");
  }
  TileBlobHeader header;
  header.format_version = get_u16(h + kOffVersion);
  if (header.format_version != kTileFormatVersion) {
    return InvalidArgument("unsupported tile format version " + std::to_string(header.format_version) +
                           " (this build reads version " + std::to_string(kTileFormatVersion) + ")");
  }
  const std::uint16_t flags = get_u16(h + kOffFlags);
  const bool mode_flag_without_intensity =
      (flags & (kIntegerIntensity | kPaletteIntensity)) && !(flags & kHasIntensity);
  const bool two_modes = (flags & kIntegerIntensity) && (flags & kPaletteIntensity);
  const bool beams_without_viewpoints = (flags & kViewpointBeams) && !(flags & kHasViewpoints);
  if ((flags & ~kKnownFlags) != 0 || mode_flag_without_intensity || two_modes || beams_without_viewpoints) {
    char hex[8];
    std::snprintf(hex, sizeof(hex), "0x%04x", static_cast<unsigned>(flags));
    return InvalidArgument(std::string("unsupported tile flags ") + hex);
  }
  header.has_intensity = (flags & kHasIntensity) != 0;
  header.has_viewpoints = (flags & kHasViewpoints) != 0;
  header.viewpoint_beams = (flags & kViewpointBeams) != 0;
  header.key.ix = static_cast<std::int32_t>(get_u32(h + kOffIx));
  header.key.iy = static_cast<std::int32_t>(get_u32(h + kOffIy));
  if (!header.key.valid()) return DataLoss("tile blob has an out-of-range key");
  header.point_count = get_u32(h + kOffCount);
  if (header.point_count > kMaxTilePoints) {
    return InvalidArgument("tile blob claims " + std::to_string(header.point_count) + " points, limit is " +
                           std::to_string(kMaxTilePoints));
  }
  std::uint64_t quant_bits = get_u64(h + kOffQuant);
  std::memcpy(&header.quantization_m, &quant_bits, sizeof(double));
  if (!quantization_in_range(header.quantization_m)) {
    return DataLoss("tile blob has an invalid quantization step");
  }
  header.payload_bytes = get_u32(h + kOffPayloadBytes);
  header.raw_bytes = get_u32(h + kOffRawBytes);
  const std::uint64_t actual_payload = blob.size() - kTileHeaderBytes;
  if (header.payload_bytes != actual_payload) {
    return DataLoss("tile blob " + std::string(actual_payload < header.payload_bytes ? "truncated" : "oversized") +
                    ": payload is " + std::to_string(actual_payload) + " bytes, header says " +
                    std::to_string(header.payload_bytes));
  }
  // Decompression bomb guard: the raw size is bounded by the point count.
  const std::uint64_t n = header.point_count;
  const std::uint64_t viewpoint_table = header.has_viewpoints ? 4 : 0;
  const std::uint64_t record = header.viewpoint_beams ? kViewpointBeamBytes : kViewpointBytes;
  const std::uint64_t max_raw = kStreamTableBytes + n * kMaxRawBytesPerPoint +
                                (header.has_intensity ? 1 + 4 * kMaxPaletteSize : 0) +
                                (header.has_viewpoints ? viewpoint_table + record * kMaxTileViewpoints : 0);
  const std::uint64_t min_raw = kStreamTableBytes + n * 3 + (header.has_intensity ? n : 0) +
                                (header.has_viewpoints ? viewpoint_table + record : 0);
  if (header.raw_bytes > max_raw || header.raw_bytes < min_raw) {
    return DataLoss("tile blob raw size " + std::to_string(header.raw_bytes) + " is impossible for " +
                    std::to_string(n) + " points");
  }
  if (crc32c(blob.substr(kTileHeaderBytes)) != get_u32(h + kOffPayloadCrc)) {
    return DataLoss("tile blob payload checksum mismatch (corrupt payload)");
  }
  return header;
}

// Decodes one delta/zigzag/varint axis stream into `n` floats written with
// `stride` (so x, y, z land in TilePoint fields directly).
bool decode_axis(const char* data, std::size_t size, std::size_t n, double step, float* out, std::size_t stride) {
  VarintReader reader(data, size);
  std::int64_t q = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t u = 0;
    // A valid delta spans less than 2^33, so its zigzag is below 2^34;
    // refusing larger ones first keeps the sum below from overflowing.
    if (!reader.next(u) || u >= (std::uint64_t{1} << 34)) return false;
    q += unzigzag(u);
    if (q > std::numeric_limits<std::int32_t>::max() || q < -std::numeric_limits<std::int32_t>::max()) return false;
    out[i * stride] = static_cast<float>(static_cast<double>(q) * step);
  }
  return reader.at_end();
}

}  // namespace

Result<TileBlobHeader> peek_tile_header(std::string_view blob) { return parse_header(blob); }

namespace {

// Decompresses into the decoder's buffer and parses the streams of a blob whose header
// passed parse_header.
Status decode_payload(std::string_view blob, const TileBlobHeader& header, TileDecoder& decoder, TileCloud& out) {
  const std::string_view payload = blob.substr(kTileHeaderBytes);

  // The frame must declare exactly the raw size the (checked) header promised
  // and end exactly at the blob's end; we never allocate more than raw_bytes.
  const unsigned long long frame_size = ZSTD_getFrameContentSize(payload.data(), payload.size());
  if (frame_size != header.raw_bytes) return DataLoss("tile blob payload size does not match its header");
  const std::size_t frame_bytes = ZSTD_findFrameCompressedSize(payload.data(), payload.size());
  if (ZSTD_isError(frame_bytes) || frame_bytes != payload.size()) {
    return DataLoss("tile blob payload is not exactly one zstd frame");
  }
  if (decoder.dctx == nullptr) return Internal("zstd: cannot create a decompression context");
  std::string& raw = decoder.raw;
  raw.resize(header.raw_bytes);
  const std::size_t got =
      ZSTD_decompressDCtx(decoder.dctx.get(), raw.data(), raw.size(), payload.data(), payload.size());
  if (ZSTD_isError(got) || got != header.raw_bytes) {
    return DataLoss(std::string("tile blob payload does not decompress: ") +
                    (ZSTD_isError(got) ? ZSTD_getErrorName(got) : "short output"));
  }

  const std::size_t n = header.point_count;
  std::array<std::uint64_t, kStreamCount> len{};
  const std::size_t table_bytes = kStreamTableBytes + (header.has_viewpoints ? 4 : 0);
  std::uint64_t total = table_bytes;
  for (std::size_t s = 0; s < kStreamCount; ++s) {
    len[s] = get_u32(raw.data() + 4 * s);
    total += len[s];
  }
  const std::uint64_t viewpoint_len = header.has_viewpoints ? get_u32(raw.data() + kStreamTableBytes) : 0;
  total += viewpoint_len;
  if (total != raw.size()) return DataLoss("tile blob stream table does not add up");
  const std::size_t record = header.viewpoint_beams ? kViewpointBeamBytes : kViewpointBytes;
  if (header.has_viewpoints &&
      (viewpoint_len == 0 || viewpoint_len % record != 0 || viewpoint_len / record > kMaxTileViewpoints)) {
    return DataLoss("tile blob viewpoint stream has a bad length");
  }
  for (int a = 0; a < 3; ++a) {
    if (len[a] < n || len[a] > n * kMaxAxisBytesPerPoint) return DataLoss("tile blob axis stream has a bad length");
  }
  const std::uint16_t flags = get_u16(blob.data() + kOffFlags);
  const IntensityMode mode = !header.has_intensity              ? IntensityMode::kNone
                             : (flags & kIntegerIntensity) != 0 ? IntensityMode::kInteger
                             : (flags & kPaletteIntensity) != 0 ? IntensityMode::kPalette
                                                                : IntensityMode::kFloatPlanes;
  const std::uint64_t n64 = n;
  bool intensity_length_ok = false;
  switch (mode) {
    case IntensityMode::kNone: intensity_length_ok = len[3] == 0; break;
    case IntensityMode::kInteger: intensity_length_ok = len[3] >= n64 && len[3] <= 3 * n64; break;
    case IntensityMode::kFloatPlanes: intensity_length_ok = len[3] == 4 * n64; break;
    case IntensityMode::kPalette: {
      const std::uint64_t palette_size =
          len[3] > 0 ? static_cast<unsigned char>(raw[table_bytes + len[0] + len[1] + len[2]]) + 1u : 0u;
      intensity_length_ok = len[3] > 0 && len[3] == 1 + 4 * palette_size + n64;
      break;
    }
  }
  if (!intensity_length_ok) return DataLoss("tile blob intensity stream has a bad length");

  out.points.resize(n);
  const char* stream = raw.data() + table_bytes;
  constexpr std::size_t kStride = sizeof(TilePoint) / sizeof(float);
  static_assert(sizeof(TilePoint) == 4 * sizeof(float), "TilePoint is four packed floats");
  if (n > 0) {
    float* base = &out.points[0].x_m;
    for (int a = 0; a < 3; ++a) {
      if (!decode_axis(stream, len[a], n, header.quantization_m, base + a, kStride)) {
        out.points.clear();
        return DataLoss("tile blob axis stream is malformed");
      }
      stream += len[a];
    }
  }
  switch (mode) {
    case IntensityMode::kNone: break;
    case IntensityMode::kInteger: {
      VarintReader reader(stream, len[3]);
      std::int64_t v = 0;
      for (std::size_t i = 0; i < n; ++i) {
        std::uint64_t u = 0;
        // Deltas of values in [0, 65535] zigzag below 2^17; check before adding.
        if (!reader.next(u) || u >= (std::uint64_t{1} << 17) || (v += unzigzag(u)) < 0 || v > 65535) {
          out.points.clear();
          return DataLoss("tile blob intensity stream is malformed");
        }
        out.points[i].intensity = static_cast<float>(v);
      }
      if (!reader.at_end()) {
        out.points.clear();
        return DataLoss("tile blob intensity stream has trailing bytes");
      }
      break;
    }
    case IntensityMode::kPalette: {
      const std::size_t palette_size = static_cast<unsigned char>(stream[0]) + 1u;
      std::array<float, kMaxPaletteSize> palette{};
      for (std::size_t k = 0; k < palette_size; ++k) {
        const std::uint32_t bits = get_u32(stream + 1 + 4 * k);
        std::memcpy(&palette[k], &bits, 4);
        if (!std::isfinite(palette[k])) {
          out.points.clear();
          return DataLoss("tile blob has a non-finite intensity");
        }
      }
      const auto* index = reinterpret_cast<const unsigned char*>(stream + 1 + 4 * palette_size);
      for (std::size_t i = 0; i < n; ++i) {
        if (index[i] >= palette_size) {
          out.points.clear();
          return DataLoss("tile blob intensity index outside its palette");
        }
        out.points[i].intensity = palette[index[i]];
      }
      break;
    }
    case IntensityMode::kFloatPlanes: {
      const auto* planes = reinterpret_cast<const unsigned char*>(stream);
      for (std::size_t k = 0; k < n; ++k) {
        std::uint32_t bits = 0;
        for (std::size_t b = 0; b < 4; ++b) bits |= static_cast<std::uint32_t>(planes[b * n + k]) << (8 * b);
        std::memcpy(&out.points[k].intensity, &bits, 4);
        if (!std::isfinite(out.points[k].intensity)) {
          out.points.clear();
          return DataLoss("tile blob has a non-finite intensity");
        }
      }
      break;
    }
  }
  if (header.has_viewpoints) {
    const char* v = raw.data() + table_bytes + len[0] + len[1] + len[2] + len[3];
    const std::size_t count = viewpoint_len / record;
    out.viewpoints.resize(count);
    for (std::size_t k = 0; k < count; ++k, v += record) {
      TileViewpoint& vp = out.viewpoints[k];
      vp.x_m = static_cast<float>(static_cast<std::int32_t>(get_u32(v)) * header.quantization_m);
      vp.y_m = static_cast<float>(static_cast<std::int32_t>(get_u32(v + 4)) * header.quantization_m);
      vp.z_m = static_cast<float>(static_cast<std::int32_t>(get_u32(v + 8)) * header.quantization_m);
      const std::uint32_t bits = get_u32(v + 12);
      std::memcpy(&vp.max_range_m, &bits, 4);
      const auto min_cdeg = static_cast<std::int16_t>(get_u16(v + 16));
      const auto max_cdeg = static_cast<std::int16_t>(get_u16(v + 18));
      vp.min_elevation_deg = static_cast<float>(min_cdeg) / 100.0f;
      vp.max_elevation_deg = static_cast<float>(max_cdeg) / 100.0f;
      vp.beams = header.viewpoint_beams ? get_u16(v + 20) : 0;
      if (header.viewpoint_beams && (vp.beams == 1 || vp.beams > kMaxViewpointBeams || get_u16(v + 22) != 0)) {
        out.points.clear();
        out.viewpoints.clear();
        return DataLoss("tile blob has a viewpoint with an invalid beam count");
      }
      if (!std::isfinite(vp.max_range_m) || vp.max_range_m <= 0.0f || min_cdeg < -9000 || min_cdeg >= max_cdeg ||
          max_cdeg > 9000) {
        out.points.clear();
        out.viewpoints.clear();
        return DataLoss("tile blob has a viewpoint with an invalid range or field of view");
      }
    }
  }
  out.key = header.key;
  out.has_intensity = header.has_intensity;
  return Status::Ok();
}

}  // namespace

Status decode_tile_into(std::string_view blob, TileCloud& out, const TileDecodeOptions& options) {
  out.points.clear();
  out.viewpoints.clear();
  out.has_intensity = false;
  FLEETMAP_ASSIGN_OR_RETURN(const TileBlobHeader header, parse_header(blob));
  if (header.point_count > options.max_points) {
    return ResourceExhausted("tile blob holds " + std::to_string(header.point_count) + " points, more than the " +
                             std::to_string(options.max_points) + " this reader accepts");
  }
  std::unique_ptr<TileDecoder> decoder = decoder_pool().take();
  Status status = decode_payload(blob, header, *decoder, out);
  decoder_pool().give_back(std::move(decoder));
  return status;
}

TileDecoderPoolStats tile_decoder_pool_stats() { return decoder_pool().stats(); }

Result<TileCloud> decode_tile(std::string_view blob, const TileDecodeOptions& options) {
  TileCloud cloud;
  FLEETMAP_RETURN_IF_ERROR(decode_tile_into(blob, cloud, options));
  return cloud;
}

}  // namespace fleetmap
