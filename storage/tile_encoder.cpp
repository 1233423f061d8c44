// encode_tile (storage/tile_codec.hpp): points in Morton order, delta/zigzag
// varints per axis, the first lossless intensity mode that fits, one zstd frame.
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

// --- Morton order ---

// Spreads the low 21 bits of v so that bit i lands at bit 3i.
std::uint64_t spread_bits_3(std::uint64_t v) {
  v &= 0x1FFFFF;
  v = (v | v << 32) & 0x1F00000000FFFFull;
  v = (v | v << 16) & 0x1F0000FF0000FFull;
  v = (v | v << 8) & 0x100F00F00F00F00Full;
  v = (v | v << 4) & 0x10C30C30C30C30C3ull;
  v = (v | v << 2) & 0x1249249249249249ull;
  return v;
}

// Right shift that brings a value range [0, span] into 21 bits, so that the
// curve key stays exact for tiles (20 m = 20000 steps needs 15 bits) and
// degrades to a coarser but still local order for unusual extents.
int shift_for_span(std::uint64_t span) {
  int shift = 0;
  while ((span >> shift) > 0x1FFFFF) ++shift;
  return shift;
}

struct ZstdCCtxDeleter {
  void operator()(ZSTD_CCtx* c) const { ZSTD_freeCCtx(c); }
};

// One compression context per thread, reused across calls: zstd contexts are
// costly to create and not thread-safe to share. Encoders run on a few
// threads (an import's TBB workers, a repair), so this stays small.
ZSTD_CCtx* thread_cctx() {
  thread_local std::unique_ptr<ZSTD_CCtx, ZstdCCtxDeleter> ctx(ZSTD_createCCtx());
  return ctx.get();
}

bool is_integer_intensity(float v) { return v >= 0.0f && v <= 65535.0f && std::floor(v) == v; }

std::string point_text(std::size_t i, const TilePoint& p) {
  return "point " + std::to_string(i) + " (" + std::to_string(p.x_m) + ", " + std::to_string(p.y_m) + ", " +
         std::to_string(p.z_m) + ")";
}

char* write_varint(char* out, std::uint64_t v) {
  while (v >= 0x80) {
    *out++ = static_cast<char>((v & 0x7F) | 0x80);
    v >>= 7;
  }
  *out++ = static_cast<char>(v);
  return out;
}

// The sorted distinct intensities when there are at most kMaxPaletteSize of
// them (lidar reflectance is often a few dozen levels, e.g. KITTI's 0.01
// steps), else empty.
std::vector<float> intensity_palette(const std::vector<TilePoint>& points) {
  std::vector<float> palette;
  for (const TilePoint& p : points) {
    const auto it = std::lower_bound(palette.begin(), palette.end(), p.intensity);
    if (it != palette.end() && *it == p.intensity) continue;
    if (palette.size() == kMaxPaletteSize) return {};
    palette.insert(it, p.intensity);
  }
  return palette;
}

std::vector<std::uint32_t> identity_order(std::size_t n) {
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  return order;
}

struct SortItem {
  std::uint64_t morton;
  std::uint32_t intensity_bits;
  std::uint32_t index;
};

// Orders items by (morton, intensity_bits) with an LSD radix sort: stable
// byte passes from the tie-breaker's low byte up to the curve key's high
// byte, all twelve histograms gathered in one read, and passes where every
// item has the same byte skipped (the high bytes of a 20 m tile's key, a
// constant intensity). Several times faster than a comparison sort here.
void radix_sort_by_key(std::vector<SortItem>& items) {
  constexpr int kPasses = 12;  // 4 bytes of intensity, then 8 of the key
  auto byte_of = [](const SortItem& it, int pass) -> std::size_t {
    return pass < 4 ? (it.intensity_bits >> (8 * pass)) & 0xFFu
                    : static_cast<std::size_t>((it.morton >> (8 * (pass - 4))) & 0xFFu);
  };
  const std::size_t n = items.size();
  if (n < 2) return;
  std::vector<std::array<std::uint32_t, 256>> histogram(kPasses);
  for (const SortItem& it : items) {
    for (int pass = 0; pass < kPasses; ++pass) ++histogram[pass][byte_of(it, pass)];
  }
  std::vector<SortItem> scratch(n);
  for (int pass = 0; pass < kPasses; ++pass) {
    auto& count = histogram[pass];
    if (count[byte_of(items[0], pass)] == n) continue;  // all equal: order unchanged
    std::uint32_t sum = 0;
    for (auto& c : count) sum += std::exchange(c, sum);
    for (const SortItem& it : items) scratch[count[byte_of(it, pass)]++] = it;
    items.swap(scratch);
  }
}

// Morton curve of the quantized cell, ties broken by the full value so that
// the blob (and so its content hash) does not depend on input order.
std::vector<std::uint32_t> spatial_order(const std::vector<std::array<std::int32_t, 3>>& q, const TileCloud& cloud) {
  const std::size_t n = q.size();
  if (n < 2) return identity_order(n);
  std::array<std::int64_t, 3> lo{}, hi{};
  lo.fill(std::numeric_limits<std::int64_t>::max());
  hi.fill(std::numeric_limits<std::int64_t>::min());
  for (const auto& v : q) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min<std::int64_t>(lo[a], v[a]);
      hi[a] = std::max<std::int64_t>(hi[a], v[a]);
    }
  }
  std::array<int, 3> shift{};
  for (int a = 0; a < 3; ++a) shift[a] = shift_for_span(static_cast<std::uint64_t>(hi[a] - lo[a]));
  // With no shift the curve key is injective on cells, so equal keys mean
  // equal coordinates and only the intensity can break the tie.
  const bool exact_key = shift[0] == 0 && shift[1] == 0 && shift[2] == 0;
  std::vector<SortItem> items(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t code = 0;
    for (int a = 0; a < 3; ++a) code |= spread_bits_3(static_cast<std::uint64_t>(q[i][a] - lo[a]) >> shift[a]) << a;
    std::uint32_t bits = 0;
    if (cloud.has_intensity) std::memcpy(&bits, &cloud.points[i].intensity, 4);
    items[i] = {code, bits, static_cast<std::uint32_t>(i)};
  }
  if (exact_key) {
    radix_sort_by_key(items);
  } else {
    std::sort(items.begin(), items.end(), [&](const SortItem& a, const SortItem& b) {
      if (a.morton != b.morton) return a.morton < b.morton;
      if (q[a.index] != q[b.index]) return q[a.index] < q[b.index];
      if (a.intensity_bits != b.intensity_bits) return a.intensity_bits < b.intensity_bits;
      return a.index < b.index;  // identical points: any order gives the same bytes
    });
  }
  std::vector<std::uint32_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = items[i].index;
  return order;
}

// Viewpoints as (x, y, z quantized like the points, range float32 bits,
// elevations in hundredths of a degree, beam count).
Result<std::vector<std::array<std::int32_t, 7>>> quantize_viewpoints(const std::vector<TileViewpoint>& viewpoints,
                                                                     double step) {
  if (viewpoints.size() > kMaxTileViewpoints) {
    return InvalidArgument("tile has " + std::to_string(viewpoints.size()) + " viewpoints, limit is " +
                           std::to_string(kMaxTileViewpoints));
  }
  std::vector<std::array<std::int32_t, 7>> q(viewpoints.size());
  for (std::size_t i = 0; i < viewpoints.size(); ++i) {
    const TileViewpoint& v = viewpoints[i];
    const float xyz[3] = {v.x_m, v.y_m, v.z_m};
    for (int a = 0; a < 3; ++a) {
      const double scaled = std::nearbyint(static_cast<double>(xyz[a]) / step);
      if (!std::isfinite(xyz[a]) || std::fabs(scaled) > kMaxQuantized) {
        return InvalidArgument("viewpoint " + std::to_string(i) +
                               " has a coordinate that is not finite or out of range");
      }
      q[i][a] = static_cast<std::int32_t>(scaled);
    }
    if (!std::isfinite(v.max_range_m) || v.max_range_m <= 0.0f) {
      return InvalidArgument("viewpoint " + std::to_string(i) + " has a range that is not finite and positive");
    }
    std::uint32_t bits = 0;
    std::memcpy(&bits, &v.max_range_m, 4);
    q[i][3] = static_cast<std::int32_t>(bits);
    if (!(v.min_elevation_deg >= -90.0f && v.min_elevation_deg < v.max_elevation_deg && v.max_elevation_deg <= 90.0f)) {
      return InvalidArgument("viewpoint " + std::to_string(i) + " needs -90 <= min elevation < max elevation <= 90");
    }
    q[i][4] = static_cast<std::int32_t>(std::lround(v.min_elevation_deg * 100.0f));
    q[i][5] = static_cast<std::int32_t>(std::lround(v.max_elevation_deg * 100.0f));
    if (v.beams == 1 || v.beams > kMaxViewpointBeams) {
      return InvalidArgument("viewpoint " + std::to_string(i) + " needs 0 (unknown) or 2.." +
                             std::to_string(kMaxViewpointBeams) + " beams");
    }
    q[i][6] = static_cast<std::int32_t>(v.beams);
  }
  return q;
}

}  // namespace

Result<std::string> encode_tile(const TileCloud& cloud, const TileCodecOptions& options) {
  if (!quantization_in_range(options.quantization_m)) {
    return InvalidArgument("quantization_m must be within [" + std::to_string(kMinQuantizationM) + ", " +
                           std::to_string(kMaxQuantizationM) + "] m");
  }
  if (options.zstd_level < 1 || options.zstd_level > ZSTD_maxCLevel()) {
    return InvalidArgument("zstd_level must be within [1, " + std::to_string(ZSTD_maxCLevel()) + "]");
  }
  if (!cloud.key.valid()) return InvalidArgument("tile key out of range");
  if (cloud.points.size() > kMaxTilePoints) {
    return InvalidArgument("tile has " + std::to_string(cloud.points.size()) + " points, limit is " +
                           std::to_string(kMaxTilePoints));
  }
  const std::size_t n = cloud.points.size();
  const double step = options.quantization_m;
  using QuantizedViewpoints = std::vector<std::array<std::int32_t, 7>>;
  FLEETMAP_ASSIGN_OR_RETURN(const QuantizedViewpoints viewpoints, quantize_viewpoints(cloud.viewpoints, step));
  const bool viewpoint_beams =
      std::any_of(viewpoints.begin(), viewpoints.end(), [](const auto& v) { return v[6] != 0; });
  const std::size_t viewpoint_bytes = viewpoint_beams ? kViewpointBeamBytes : kViewpointBytes;

  // Quantize, refusing what cannot be represented (never wrap).
  std::vector<std::array<std::int32_t, 3>> q(n);
  bool integer_intensity = cloud.has_intensity;
  for (std::size_t i = 0; i < n; ++i) {
    const TilePoint& p = cloud.points[i];
    const float xyz[3] = {p.x_m, p.y_m, p.z_m};
    for (int a = 0; a < 3; ++a) {
      if (!std::isfinite(xyz[a])) return InvalidArgument("non-finite coordinate at " + point_text(i, p));
      const double scaled = std::nearbyint(static_cast<double>(xyz[a]) / step);
      if (std::fabs(scaled) > kMaxQuantized) {
        return InvalidArgument("coordinate out of range at " + point_text(i, p) +
                               ": |v| / quantization_m exceeds 2^31-1");
      }
      q[i][a] = static_cast<std::int32_t>(scaled);
    }
    if (cloud.has_intensity) {
      if (!std::isfinite(p.intensity)) return InvalidArgument("non-finite intensity at " + point_text(i, p));
      integer_intensity = integer_intensity && is_integer_intensity(p.intensity);
    }
  }
  const std::vector<float> palette =
      cloud.has_intensity && !integer_intensity ? intensity_palette(cloud.points) : std::vector<float>();
  const IntensityMode mode = !cloud.has_intensity ? IntensityMode::kNone
                             : integer_intensity  ? IntensityMode::kInteger
                             : !palette.empty()   ? IntensityMode::kPalette
                                                  : IntensityMode::kFloatPlanes;
  const std::vector<std::uint32_t> order = options.preserve_order ? identity_order(n) : spatial_order(q, cloud);

  // Raw payload: stream table, then the streams, written through a cursor
  // into a buffer sized for the worst case (no per-byte reallocation).
  const std::size_t table_bytes = kStreamTableBytes + (viewpoints.empty() ? 0 : 4);
  std::string raw(
      table_bytes + n * kMaxRawBytesPerPoint + 1 + 4 * kMaxPaletteSize + viewpoint_bytes * viewpoints.size(), '\0');
  char* out = raw.data() + table_bytes;
  std::array<std::uint32_t, kStreamCount> stream_bytes{};
  for (int a = 0; a < 3; ++a) {
    char* const start = out;
    std::int64_t prev = 0;
    for (std::uint32_t i : order) {
      out = write_varint(out, zigzag(static_cast<std::int64_t>(q[i][a]) - prev));
      prev = q[i][a];
    }
    stream_bytes[a] = static_cast<std::uint32_t>(out - start);
  }
  char* const intensity_start = out;
  switch (mode) {
    case IntensityMode::kNone: break;
    case IntensityMode::kInteger: {
      std::int64_t prev = 0;
      for (std::uint32_t i : order) {
        const auto v = static_cast<std::int64_t>(cloud.points[i].intensity);
        out = write_varint(out, zigzag(v - prev));
        prev = v;
      }
      break;
    }
    case IntensityMode::kPalette: {
      // [count - 1 : u8][count x f32][one u8 index per point]
      *out++ = static_cast<char>(palette.size() - 1);
      for (float v : palette) {
        std::uint32_t bits = 0;
        std::memcpy(&bits, &v, 4);
        put_u32(out, bits);
        out += 4;
      }
      for (std::uint32_t i : order) {
        const float v = cloud.points[i].intensity;
        const auto it = std::lower_bound(palette.begin(), palette.end(), v);
        *out++ = static_cast<char>(it - palette.begin());
      }
      break;
    }
    case IntensityMode::kFloatPlanes: {
      for (std::size_t k = 0; k < n; ++k) {
        std::uint32_t bits = 0;
        std::memcpy(&bits, &cloud.points[order[k]].intensity, 4);
        for (std::size_t b = 0; b < 4; ++b) out[b * n + k] = static_cast<char>((bits >> (8 * b)) & 0xFF);
      }
      out += 4 * n;
      break;
    }
  }
  stream_bytes[3] = static_cast<std::uint32_t>(out - intensity_start);
  for (const auto& v : viewpoints) {
    for (std::size_t c = 0; c < 4; ++c) put_u32(out + 4 * c, static_cast<std::uint32_t>(v[c]));
    put_u16(out + 16, static_cast<std::uint16_t>(static_cast<std::int16_t>(v[4])));
    put_u16(out + 18, static_cast<std::uint16_t>(static_cast<std::int16_t>(v[5])));
    if (viewpoint_beams) {
      put_u16(out + 20, static_cast<std::uint16_t>(v[6]));
      put_u16(out + 22, 0);
    }
    out += viewpoint_bytes;
  }
  raw.resize(static_cast<std::size_t>(out - raw.data()));
  for (std::size_t s = 0; s < kStreamCount; ++s) put_u32(raw.data() + 4 * s, stream_bytes[s]);
  if (!viewpoints.empty()) {
    put_u32(raw.data() + kStreamTableBytes, static_cast<std::uint32_t>(viewpoint_bytes * viewpoints.size()));
  }

  std::string blob(kTileHeaderBytes + ZSTD_compressBound(raw.size()), '\0');
  ZSTD_CCtx* cctx = thread_cctx();
  if (cctx == nullptr) return Internal("zstd: cannot create a compression context");
  ZSTD_CCtx_reset(cctx, ZSTD_reset_session_and_parameters);
  ZSTD_CCtx_setParameter(cctx, ZSTD_c_compressionLevel, options.zstd_level);
  ZSTD_CCtx_setParameter(cctx, ZSTD_c_contentSizeFlag, 1);
  const std::size_t compressed =
      ZSTD_compress2(cctx, blob.data() + kTileHeaderBytes, blob.size() - kTileHeaderBytes, raw.data(), raw.size());
  if (ZSTD_isError(compressed))
    return Internal(std::string("zstd compression failed: ") + ZSTD_getErrorName(compressed));
  blob.resize(kTileHeaderBytes + compressed);

  char* h = blob.data();
  std::memcpy(h, kMagic, sizeof(kMagic));
  put_u16(h + kOffVersion, kTileFormatVersion);
  std::uint16_t flags = 0;
  if (mode != IntensityMode::kNone) flags |= kHasIntensity;
  if (mode == IntensityMode::kInteger) flags |= kIntegerIntensity;
  if (mode == IntensityMode::kPalette) flags |= kPaletteIntensity;
  if (!viewpoints.empty()) flags |= kHasViewpoints;
  if (viewpoint_beams) flags |= kViewpointBeams;
  put_u16(h + kOffFlags, flags);
  put_u32(h + kOffIx, static_cast<std::uint32_t>(cloud.key.ix));
  put_u32(h + kOffIy, static_cast<std::uint32_t>(cloud.key.iy));
  put_u32(h + kOffCount, static_cast<std::uint32_t>(n));
  std::uint64_t quant_bits = 0;
  std::memcpy(&quant_bits, &step, sizeof(double));
  put_u64(h + kOffQuant, quant_bits);
  put_u32(h + kOffPayloadBytes, static_cast<std::uint32_t>(compressed));
  put_u32(h + kOffRawBytes, static_cast<std::uint32_t>(raw.size()));
  put_u32(h + kOffPayloadCrc, crc32c(std::string_view(h + kTileHeaderBytes, compressed)));
  put_u32(h + kOffHeaderCrc, crc32c(std::string_view(h, kOffHeaderCrc)));
  return blob;
}

}  // namespace fleetmap
