#include "tools/dataset/scan_codec.hpp"

#include <zstd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "storage/crc32c.hpp"
#include "tools/dataset/internal/le_bytes.hpp"

namespace fleetmap::dataset {

namespace {

using namespace internal;

constexpr char kRecordMagic[4] = {'F', 'M', 'S', 'C'};
constexpr std::uint16_t kFlagZstd = 1;
constexpr double kTwoPi = 6.283185307179586476925286766559;
constexpr double kDegToRad = 0.017453292519943295769236907684886;

std::uint32_t record_crc(std::string_view record) {
  // The checksum covers the whole record except its own 4 bytes at [36, 40).
  std::uint32_t crc = crc32c(record.substr(0, 36));
  return crc32c(record.substr(40), crc);
}

// cos and sin of every 16-bit azimuth code, computed once per process: a
// sweep decodes one azimuth per point, and a table read replaces a sincos
// with the same value (the same expression on the same double).
struct AzimuthTable {
  AzimuthTable() : cos_sin(65536) {
    for (std::size_t code = 0; code < cos_sin.size(); ++code) {
      const double azimuth = static_cast<double>(code) * (kTwoPi / 65536.0);
      cos_sin[code] = {std::cos(azimuth), std::sin(azimuth)};
    }
  }
  std::vector<std::array<double, 2>> cos_sin;
};

const AzimuthTable& azimuth_table() {
  static const AzimuthTable table;  // thread-safe initialisation (C++11 statics)
  return table;
}

// cos and sin of a ring's elevations, one per 8-bit residual code, computed
// when a code first occurs in the ring (a ring uses few of the 256).
class RingElevations {
 public:
  void reset(double nominal_deg, double step_deg) {
    nominal_deg_ = nominal_deg;
    step_deg_ = step_deg;
    known_.fill(0);
  }
  const std::array<double, 2>& cos_sin(std::int8_t residual) {
    const auto code = static_cast<std::uint8_t>(residual);
    if (!known_[code]) {
      const double elevation = (nominal_deg_ + residual * step_deg_) * kDegToRad;
      cos_sin_[code] = {std::cos(elevation), std::sin(elevation)};
      known_[code] = 1;
    }
    return cos_sin_[code];
  }

 private:
  double nominal_deg_ = 0.0, step_deg_ = 0.0;
  std::array<std::uint8_t, 256> known_{};
  std::array<std::array<double, 2>, 256> cos_sin_;
};

std::string point_context(std::uint32_t scan_index, std::size_t i) {
  return "scan " + std::to_string(scan_index) + " point " + std::to_string(i) + ": ";
}

}  // namespace

ScanQuantization ScanQuantization::for_sensor(double max_range_m, std::vector<double> ring_elevations_deg) {
  ScanQuantization q;
  // Round the step up to 0.5 mm so the file states a readable number; keep
  // 5 % headroom beyond the nominal maximum range.
  const double raw_step = std::max(0.001, max_range_m * 1.05 / 65535.0);
  q.range_step_m = std::ceil(raw_step / 0.0005) * 0.0005;
  q.ring_elevations_deg = std::move(ring_elevations_deg);
  return q;
}

Result<std::string> encode_scan_record(const LidarScan& scan, std::uint32_t scan_index, const ScanQuantization& q,
                                       const ScanEncodeOptions& options) {
  const std::size_t rings = q.ring_elevations_deg.size();
  if (rings == 0 || rings > 255) return InvalidArgument("scan codec: ring table must hold 1..255 rings");
  if (!std::isfinite(scan.stamp_s))
    return InvalidArgument("scan " + std::to_string(scan_index) + ": stamp is not finite");
  if (scan.points.size() > 0xFFFFFFFFull) return InvalidArgument("scan codec: too many points");

  float max_intensity = 0.0f;
  float max_time_s = 0.0f;
  std::vector<std::uint32_t> ring_counts(rings, 0);
  for (std::size_t i = 0; i < scan.points.size(); ++i) {
    const LidarPoint& p = scan.points[i];
    if (!std::isfinite(p.x_m) || !std::isfinite(p.y_m) || !std::isfinite(p.z_m) || !std::isfinite(p.intensity) ||
        !std::isfinite(p.time_offset_s)) {
      return InvalidArgument(point_context(scan_index, i) + "non-finite value");
    }
    if (p.ring >= rings) {
      return InvalidArgument(point_context(scan_index, i) + "ring " + std::to_string(p.ring) + " >= ring count " +
                             std::to_string(rings));
    }
    if (p.intensity < 0.0f || p.time_offset_s < 0.0f) {
      return InvalidArgument(point_context(scan_index, i) + "negative intensity or time offset");
    }
    max_intensity = std::max(max_intensity, p.intensity);
    max_time_s = std::max(max_time_s, p.time_offset_s);
    ++ring_counts[p.ring];
  }
  const float intensity_step = max_intensity > 0.0f ? max_intensity / 255.0f : 1.0f;
  const float time_step_s = max_time_s > 0.0f ? max_time_s / 65535.0f : 1e-6f;

  // Counting sort by ring keeps the order inside each ring.
  std::vector<std::size_t> ring_offset(rings, 0);
  for (std::size_t r = 1; r < rings; ++r) ring_offset[r] = ring_offset[r - 1] + ring_counts[r - 1];

  std::string raw(scan.points.size() * kBytesPerEncodedPoint, '\0');
  for (std::size_t i = 0; i < scan.points.size(); ++i) {
    const LidarPoint& p = scan.points[i];
    const double x = p.x_m, y = p.y_m, z = p.z_m;
    const double horizontal = std::sqrt(x * x + y * y);
    const double range = std::sqrt(horizontal * horizontal + z * z);
    const long q_range = std::lround(range / q.range_step_m);
    if (q_range > 65535) {
      return InvalidArgument(point_context(scan_index, i) + "range " + std::to_string(range) +
                             " m beyond the codec's " + std::to_string(q.max_range_m()) + " m");
    }
    double azimuth = std::atan2(y, x);
    if (azimuth < 0.0) azimuth += kTwoPi;
    const auto q_azimuth = static_cast<std::uint16_t>(std::lround(azimuth / kTwoPi * 65536.0) & 0xFFFF);
    long q_elevation = 0;
    if (range > q.range_step_m) {
      const double elevation_deg = std::atan2(z, horizontal) / kDegToRad;
      q_elevation = std::lround((elevation_deg - q.ring_elevations_deg[p.ring]) / q.elevation_step_deg);
      if (q_elevation < -127 || q_elevation > 127) {
        return InvalidArgument(point_context(scan_index, i) + "elevation " + std::to_string(elevation_deg) +
                               " deg is too far from ring " + std::to_string(p.ring) + "'s nominal " +
                               std::to_string(q.ring_elevations_deg[p.ring]) + " deg");
      }
    }
    const auto q_intensity = static_cast<std::uint64_t>(std::min(255L, std::lround(p.intensity / intensity_step)));
    const auto q_time = static_cast<std::uint64_t>(std::min(65535L, std::lround(p.time_offset_s / time_step_s)));
    const std::uint64_t packed =
        static_cast<std::uint64_t>(q_range) | (static_cast<std::uint64_t>(q_azimuth) << 16) |
        (static_cast<std::uint64_t>(static_cast<std::uint8_t>(static_cast<std::int8_t>(q_elevation))) << 32) |
        (q_intensity << 40) | (q_time << 48);
    char* dst = &raw[ring_offset[p.ring]++ * kBytesPerEncodedPoint];
    for (int b = 0; b < 8; ++b) dst[b] = static_cast<char>((packed >> (8 * b)) & 0xFF);
  }

  std::uint16_t flags = 0;
  std::string payload;
  if (options.compress && !raw.empty()) {
    payload.resize(ZSTD_compressBound(raw.size()));
    const std::size_t n = ZSTD_compress(payload.data(), payload.size(), raw.data(), raw.size(), options.zstd_level);
    if (ZSTD_isError(n)) return Internal(std::string("zstd: ") + ZSTD_getErrorName(n));
    if (n < raw.size()) {
      payload.resize(n);
      flags |= kFlagZstd;
    } else {
      payload = std::move(raw);
    }
  } else {
    payload = std::move(raw);
  }

  std::string record;
  record.reserve(kScanRecordHeaderBytes + 4 * rings + payload.size());
  record.append(kRecordMagic, 4);
  put_u32(record, scan_index);
  put_f64(record, scan.stamp_s);
  put_u32(record, static_cast<std::uint32_t>(scan.points.size()));
  put_u16(record, static_cast<std::uint16_t>(rings));
  put_u16(record, flags);
  put_f32(record, time_step_s);
  put_f32(record, intensity_step);
  put_u32(record, static_cast<std::uint32_t>(payload.size()));
  put_u32(record, 0);  // checksum, filled below
  for (std::uint32_t c : ring_counts) put_u32(record, c);
  record += payload;
  const std::uint32_t crc = record_crc(record);
  for (int b = 0; b < 4; ++b) record[36 + b] = static_cast<char>((crc >> (8 * b)) & 0xFF);
  return record;
}

Result<ScanRecordHeader> peek_scan_record(std::string_view record) {
  if (record.size() < kScanRecordHeaderBytes) return DataLoss("scan record shorter than its header");
  if (record.substr(0, 4) != std::string_view(kRecordMagic, 4)) return DataLoss("scan record has a bad magic");
  ScanRecordHeader h;
  h.scan_index = get_u32(record.data() + 4);
  h.stamp_s = get_f64(record.data() + 8);
  h.point_count = get_u32(record.data() + 16);
  const std::uint32_t rings = get_u16(record.data() + 20);
  const std::uint32_t payload = get_u32(record.data() + 32);
  h.stored_bytes = static_cast<std::uint32_t>(kScanRecordHeaderBytes + 4 * rings + payload);
  return h;
}

Status decode_scan_record(std::string_view record, const ScanQuantization& q, LidarScan* out) {
  FLEETMAP_ASSIGN_OR_RETURN(const ScanRecordHeader header, peek_scan_record(record));
  const std::string where = "scan " + std::to_string(header.scan_index) + ": ";
  const std::size_t rings = get_u16(record.data() + 20);
  const std::uint16_t flags = get_u16(record.data() + 22);
  if (rings != q.ring_elevations_deg.size()) {
    return DataLoss(where + "record has " + std::to_string(rings) + " rings, the file " +
                    std::to_string(q.ring_elevations_deg.size()));
  }
  if (record.size() != header.stored_bytes) {
    return DataLoss(where + "record is " + std::to_string(record.size()) + " bytes, its header says " +
                    std::to_string(header.stored_bytes));
  }
  if (record_crc(record) != get_u32(record.data() + 36)) return DataLoss(where + "checksum mismatch");
  const float time_step_s = get_f32(record.data() + 24);
  const float intensity_step = get_f32(record.data() + 28);

  std::uint64_t counted = 0;
  const char* counts = record.data() + kScanRecordHeaderBytes;
  for (std::size_t r = 0; r < rings; ++r) counted += get_u32(counts + 4 * r);
  if (counted != header.point_count) return DataLoss(where + "ring counts do not add up to the point count");

  const std::string_view payload = record.substr(kScanRecordHeaderBytes + 4 * rings);
  const std::size_t raw_size = static_cast<std::size_t>(header.point_count) * kBytesPerEncodedPoint;
  std::string decompressed;
  std::string_view raw = payload;
  if (flags & kFlagZstd) {
    const unsigned long long content = ZSTD_getFrameContentSize(payload.data(), payload.size());
    if (content != raw_size) return DataLoss(where + "compressed payload has the wrong decoded size");
    decompressed.resize(raw_size);
    const std::size_t n = ZSTD_decompress(decompressed.data(), decompressed.size(), payload.data(), payload.size());
    if (ZSTD_isError(n) || n != raw_size) return DataLoss(where + "zstd payload is corrupt");
    raw = decompressed;
  } else if (payload.size() != raw_size) {
    return DataLoss(where + "payload size does not match the point count");
  }

  out->stamp_s = header.stamp_s;
  out->points.resize(header.point_count);
  std::size_t i = 0;
  const std::vector<std::array<double, 2>>& azimuths = azimuth_table().cos_sin;
  RingElevations elevations;
  for (std::size_t r = 0; r < rings; ++r) {
    const std::uint32_t n = get_u32(counts + 4 * r);
    elevations.reset(q.ring_elevations_deg[r], q.elevation_step_deg);
    for (std::uint32_t k = 0; k < n; ++k, ++i) {
      const std::uint64_t packed = get_u64(raw.data() + i * kBytesPerEncodedPoint);
      const double range = static_cast<double>(packed & 0xFFFF) * q.range_step_m;
      const std::array<double, 2>& azimuth = azimuths[(packed >> 16) & 0xFFFF];
      const auto residual = static_cast<std::int8_t>(static_cast<std::uint8_t>((packed >> 32) & 0xFF));
      const std::array<double, 2>& elevation = elevations.cos_sin(residual);
      const double horizontal = range * elevation[0];
      LidarPoint& p = out->points[i];
      p.x_m = static_cast<float>(horizontal * azimuth[0]);
      p.y_m = static_cast<float>(horizontal * azimuth[1]);
      p.z_m = static_cast<float>(range * elevation[1]);
      p.intensity = static_cast<float>((packed >> 40) & 0xFF) * intensity_step;
      p.ring = static_cast<std::uint16_t>(r);
      p.time_offset_s = static_cast<float>((packed >> 48) & 0xFFFF) * time_step_s;
    }
  }
  return Status::Ok();
}

}  // namespace fleetmap::dataset
