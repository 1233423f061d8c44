#include "storage/tile_codec.hpp"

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

namespace fleetmap {
namespace {

constexpr char kMagic[8] = {'F', 'M', 'T', 'I', 'L', 'E', '\0', '\1'};

enum Flags : std::uint16_t {
  kHasIntensity = 1u << 0,
  kIntegerIntensity = 1u << 1,  // delta/zigzag varints of integers in [0, 65535]
  kPaletteIntensity = 1u << 2,  // <= 256 distinct floats: a palette plus one index byte per point
  kHasViewpoints = 1u << 3,     // a fifth stream: where the tile was seen from
  kViewpointBeams = 1u << 4,    // ...with each sensor's beam count
};
constexpr std::uint16_t kKnownFlags =
    kHasIntensity | kIntegerIntensity | kPaletteIntensity | kHasViewpoints | kViewpointBeams;
constexpr std::size_t kMaxPaletteSize = 256;

// Header field offsets (see the layout in tile_codec.hpp).
constexpr std::size_t kOffVersion = 8;
constexpr std::size_t kOffFlags = 10;
constexpr std::size_t kOffIx = 12;
constexpr std::size_t kOffIy = 16;
constexpr std::size_t kOffCount = 20;
constexpr std::size_t kOffQuant = 24;
constexpr std::size_t kOffPayloadBytes = 32;
constexpr std::size_t kOffRawBytes = 36;
constexpr std::size_t kOffPayloadCrc = 40;
constexpr std::size_t kOffHeaderCrc = 44;
static_assert(kOffHeaderCrc + 4 == kTileHeaderBytes, "header layout");

constexpr std::size_t kStreamCount = 4;  // x, y, z, intensity (+ viewpoints when flagged)
constexpr std::size_t kStreamTableBytes = 4 * kStreamCount;
constexpr std::size_t kViewpointBytes = 20;
constexpr std::size_t kViewpointBeamBytes = 24;  // with kViewpointBeams
// Worst cases per point: a delta of two int32 values spans 2^32, zigzag 2^33,
// i.e. 5 varint bytes; an integer intensity delta in [-65535, 65535] zigzags
// below 2^17, i.e. 3 bytes; a float intensity is 4 bytes; a palette costs one
// byte per point plus at most 1 + 4 * 256 bytes for the palette itself.
constexpr std::uint64_t kMaxAxisBytesPerPoint = 5;
constexpr std::uint64_t kMaxIntensityBytesPerPoint = 4;
constexpr std::uint64_t kMaxRawBytesPerPoint = 3 * kMaxAxisBytesPerPoint + kMaxIntensityBytesPerPoint;

constexpr double kMaxQuantized = static_cast<double>(std::numeric_limits<std::int32_t>::max());

// --- little-endian byte access (no alignment or host-endianness assumptions) ---

void put_u16(char* p, std::uint16_t v) {
  p[0] = static_cast<char>(v & 0xFF);
  p[1] = static_cast<char>(v >> 8);
}
void put_u32(char* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<char>((v >> (8 * i)) & 0xFF);
}
void put_u64(char* p, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<char>((v >> (8 * i)) & 0xFF);
}
std::uint16_t get_u16(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return static_cast<std::uint16_t>(u[0] | (u[1] << 8));
}
std::uint32_t get_u32(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return static_cast<std::uint32_t>(u[0]) | static_cast<std::uint32_t>(u[1]) << 8 |
         static_cast<std::uint32_t>(u[2]) << 16 | static_cast<std::uint32_t>(u[3]) << 24;
}
std::uint64_t get_u64(const char* p) {
  return static_cast<std::uint64_t>(get_u32(p)) | static_cast<std::uint64_t>(get_u32(p + 4)) << 32;
}

// --- zigzag + LEB128 varints (Protocol Buffers' encoding of signed integers) ---

std::uint64_t zigzag(std::int64_t v) {
  return (static_cast<std::uint64_t>(v) << 1) ^ static_cast<std::uint64_t>(v >> 63);
}
std::int64_t unzigzag(std::uint64_t u) { return static_cast<std::int64_t>(u >> 1) ^ -static_cast<std::int64_t>(u & 1); }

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
struct ZstdDCtxDeleter {
  void operator()(ZSTD_DCtx* d) const { ZSTD_freeDCtx(d); }
};

// One compression context per thread, reused across calls: zstd contexts are
// costly to create and not thread-safe to share. Encoders run on a few
// threads (an import's TBB workers, a repair), so this stays small.
ZSTD_CCtx* thread_cctx() {
  thread_local std::unique_ptr<ZSTD_CCtx, ZstdCCtxDeleter> ctx(ZSTD_createCCtx());
  return ctx.get();
}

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

bool quantization_in_range(double q) { return std::isfinite(q) && q >= kMinQuantizationM && q <= kMaxQuantizationM; }

bool is_integer_intensity(float v) { return v >= 0.0f && v <= 65535.0f && std::floor(v) == v; }

std::string point_text(std::size_t i, const TilePoint& p) {
  return "point " + std::to_string(i) + " (" + std::to_string(p.x_m) + ", " + std::to_string(p.y_m) + ", " +
         std::to_string(p.z_m) + ")";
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

enum class IntensityMode { kNone, kInteger, kPalette, kFloatPlanes };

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
