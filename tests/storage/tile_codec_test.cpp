#include "storage/tile_codec.hpp"

#include <gtest/gtest.h>
#include <zstd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "storage/crc32c.hpp"

namespace fleetmap {
namespace {

// Which intensity encoding a generated cloud should exercise.
enum class IntensityKind { kInteger, kFewLevels, kAnyFloat };

// Points scattered in a tile-sized box, seeded.
TileCloud random_tile_cloud(std::size_t n, bool with_intensity, IntensityKind intensity_mode, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> xy(0.0f, 20.0f);
  std::uniform_real_distribution<float> z(-3.0f, 25.0f);
  std::uniform_real_distribution<float> intensity(0.0f, 255.0f);
  TileCloud cloud;
  cloud.key = {-12, 345};
  cloud.has_intensity = with_intensity;
  for (std::size_t i = 0; i < n; ++i) {
    TilePoint p{xy(rng), xy(rng), z(rng), 0.0f};
    if (with_intensity) {
      p.intensity = intensity_mode == IntensityKind::kInteger ? std::floor(intensity(rng))
                    : intensity_mode == IntensityKind::kFewLevels
                        ? static_cast<float>(std::floor(intensity(rng) / 2.55f)) * 0.01f  // KITTI-like
                        : intensity(rng);
    }
    cloud.points.push_back(p);
  }
  return cloud;
}

// The tolerance of one coordinate: half a step for quantization plus the
// rounding of the decoded value back to float.
double tolerance(float v, double step) {
  const float ulp = std::nextafter(std::fabs(v), std::numeric_limits<float>::infinity()) - std::fabs(v);
  return step / 2.0 + static_cast<double>(ulp);
}

void expect_close(const TilePoint& want, const TilePoint& got, double step, bool with_intensity, std::size_t i) {
  EXPECT_LE(std::fabs(static_cast<double>(want.x_m) - static_cast<double>(got.x_m)), tolerance(want.x_m, step))
      << "point " << i;
  EXPECT_LE(std::fabs(static_cast<double>(want.y_m) - static_cast<double>(got.y_m)), tolerance(want.y_m, step))
      << "point " << i;
  EXPECT_LE(std::fabs(static_cast<double>(want.z_m) - static_cast<double>(got.z_m)), tolerance(want.z_m, step))
      << "point " << i;
  if (with_intensity) {
    EXPECT_EQ(want.intensity, got.intensity) << "point " << i;  // lossless
  }
}

// Sorts a copy of the points by their quantized cell (then intensity), the
// order-free identity of a point in the codec's model of a tile as a set.
std::vector<TilePoint> sorted_by_cell(std::vector<TilePoint> pts, double step) {
  auto cell = [step](const TilePoint& p) {
    return std::make_tuple(std::llround(static_cast<double>(p.x_m) / step),
                           std::llround(static_cast<double>(p.y_m) / step),
                           std::llround(static_cast<double>(p.z_m) / step), p.intensity);
  };
  std::sort(pts.begin(), pts.end(), [&](const TilePoint& a, const TilePoint& b) { return cell(a) < cell(b); });
  return pts;
}

void expect_round_trip(const TileCloud& cloud, const TileCodecOptions& options) {
  auto blob = encode_tile(cloud, options);
  ASSERT_TRUE(blob.ok()) << blob.status();
  auto decoded = decode_tile(*blob);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->key, cloud.key);
  EXPECT_EQ(decoded->has_intensity, cloud.has_intensity);
  ASSERT_EQ(decoded->points.size(), cloud.points.size());
  const double step = options.quantization_m;
  if (options.preserve_order) {
    for (std::size_t i = 0; i < cloud.points.size(); ++i) {
      expect_close(cloud.points[i], decoded->points[i], step, cloud.has_intensity, i);
    }
  } else {
    const auto want = sorted_by_cell(cloud.points, step);
    const auto got = sorted_by_cell(decoded->points, step);
    for (std::size_t i = 0; i < want.size(); ++i) expect_close(want[i], got[i], step, cloud.has_intensity, i);
  }
  auto header = peek_tile_header(*blob);
  ASSERT_TRUE(header.ok()) << header.status();
  EXPECT_EQ(header->key, cloud.key);
  EXPECT_EQ(header->point_count, cloud.points.size());
  EXPECT_EQ(header->quantization_m, step);
  EXPECT_EQ(header->has_intensity, cloud.has_intensity);
  EXPECT_EQ(header->format_version, kTileFormatVersion);
}

class TileCodecRoundTrip : public ::testing::TestWithParam<std::tuple<std::size_t, int, bool>> {};

TEST_P(TileCodecRoundTrip, WithinHalfAStep) {
  const auto [n, intensity_mode, preserve_order] = GetParam();
  const TileCloud cloud =
      random_tile_cloud(n, intensity_mode > 0, static_cast<IntensityKind>(std::max(0, intensity_mode - 1)),
                        42u + static_cast<unsigned>(n));
  TileCodecOptions options;
  options.preserve_order = preserve_order;
  expect_round_trip(cloud, options);
  options.quantization_m = 0.01;
  expect_round_trip(cloud, options);
}

// Point counts x intensity (0 none, 1 integer, 2 palette, 3 float) x preserve_order.
INSTANTIATE_TEST_SUITE_P(Sizes, TileCodecRoundTrip,
                         ::testing::Combine(::testing::Values(0u, 1u, 5u, 2000u), ::testing::Values(0, 1, 2, 3),
                                            ::testing::Bool()));

TEST(TileCodec, FewIntensityLevelsUseAPaletteAndStayExact) {
  const TileCloud levels = random_tile_cloud(3000, true, IntensityKind::kFewLevels, 11);
  const TileCloud floats = random_tile_cloud(3000, true, IntensityKind::kAnyFloat, 11);
  expect_round_trip(levels, {});
  const std::size_t palette_bytes = encode_tile(levels).value().size();
  const std::size_t float_bytes = encode_tile(floats).value().size();
  EXPECT_LT(palette_bytes + 3000, float_bytes);  // at least a byte per point saved
  // 256 distinct values still fit a palette, 257 do not (and stay exact).
  for (int distinct : {256, 257}) {
    TileCloud cloud = random_tile_cloud(600, true, IntensityKind::kAnyFloat, 3);
    for (std::size_t i = 0; i < cloud.points.size(); ++i)
      cloud.points[i].intensity = 0.5f + static_cast<float>(i % distinct);
    expect_round_trip(cloud, {});
  }
}

TEST(TileCodec, DecodeRefusesMorePointsThanTheReaderAccepts) {
  // 100k identical points compress to a few hundred bytes: a small upload can
  // still be a large allocation, so readers of untrusted blobs cap the count.
  TileCloud cloud;
  cloud.points.assign(100000, TilePoint{1, 1, 1, 0});
  const std::string blob = encode_tile(cloud).value();
  EXPECT_LT(blob.size(), 2000u);
  TileDecodeOptions limit;
  limit.max_points = 99999;
  auto refused = decode_tile(blob, limit);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kResourceExhausted);
  limit.max_points = 100000;
  EXPECT_TRUE(decode_tile(blob, limit).ok());
}

TEST(TileCodec, DuplicatePointsSurvive) {
  TileCloud cloud;
  cloud.has_intensity = true;
  cloud.points = {{1, 2, 3, 7}, {1, 2, 3, 7}, {1, 2, 3, 9}, {0, 0, 0, 0}};
  expect_round_trip(cloud, {});
}

TEST(TileCodec, CoordinatesNearTheLimitsRoundTripAndBeyondAreRefused) {
  // At 1 mm, quantized values must stay within int32: |v| <= 2147483.647 m.
  // The largest float below that is 2147483.5 (floats are 0.25 m apart there).
  TileCloud cloud;
  cloud.key = {TileKey::kMaxTileIndex, -TileKey::kMaxTileIndex};
  cloud.points = {{2147483.5f, -2147483.5f, 0.0f, 0}, {-2147483.5f, 2147483.5f, 2147483.5f, 0}, {0, 0, 0, 0}};
  expect_round_trip(cloud, {});

  for (float bad : {2147483.75f, -2147483.75f, 1e30f}) {
    TileCloud over = cloud;
    over.points[1].z_m = bad;
    auto blob = encode_tile(over);
    ASSERT_FALSE(blob.ok()) << bad;
    EXPECT_EQ(blob.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(blob.status().message().find("out of range"), std::string::npos) << blob.status();
  }
  // A coarser step moves the limit out: the same point is fine at 1 cm.
  TileCloud over = cloud;
  over.points[1].z_m = 2147483.75f;
  TileCodecOptions coarse;
  coarse.quantization_m = 0.01;
  expect_round_trip(over, coarse);
}

TEST(TileCodec, RefusesNonFiniteInputsAndBadOptions) {
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                    -std::numeric_limits<float>::infinity()}) {
    TileCloud cloud = random_tile_cloud(5, true, IntensityKind::kInteger, 1);
    cloud.points[3].y_m = bad;
    auto blob = encode_tile(cloud);
    ASSERT_FALSE(blob.ok());
    EXPECT_EQ(blob.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(blob.status().message().find("point 3"), std::string::npos) << blob.status();

    cloud = random_tile_cloud(5, true, IntensityKind::kAnyFloat, 1);
    cloud.points[2].intensity = bad;
    EXPECT_EQ(encode_tile(cloud).status().code(), StatusCode::kInvalidArgument);
    cloud.has_intensity = false;  // ignored when the tile has no intensity
    EXPECT_TRUE(encode_tile(cloud).ok());
  }
  TileCloud cloud = random_tile_cloud(5, false, IntensityKind::kAnyFloat, 1);
  for (double step : {0.0, -0.001, 1e-9, 2.0, std::numeric_limits<double>::quiet_NaN()}) {
    TileCodecOptions options;
    options.quantization_m = step;
    EXPECT_EQ(encode_tile(cloud, options).status().code(), StatusCode::kInvalidArgument) << step;
  }
  TileCodecOptions options;
  options.zstd_level = 0;
  EXPECT_EQ(encode_tile(cloud, options).status().code(), StatusCode::kInvalidArgument);
  cloud.key = {TileKey::kMaxTileIndex + 1, 0};
  EXPECT_EQ(encode_tile(cloud).status().code(), StatusCode::kInvalidArgument);
}

TEST(TileCodec, BlobDoesNotDependOnInputOrder) {
  TileCloud tile = random_tile_cloud(500, true, IntensityKind::kInteger, 7);
  // Duplicated points with different intensities exercise the tie-breaks.
  for (std::size_t i = 0; i < 50; ++i)
    tile.points.push_back({tile.points[i].x_m, tile.points[i].y_m, tile.points[i].z_m, 3.0f});
  // A huge extent takes the coarse-curve path (exact ties on the full value).
  TileCloud huge = tile;
  for (TilePoint& p : huge.points) p.x_m *= 1e5f;
  for (const TileCloud* cloud : {&tile, &huge}) {
    TileCloud shuffled = *cloud;
    std::shuffle(shuffled.points.begin(), shuffled.points.end(), std::mt19937(3));
    auto a = encode_tile(*cloud);
    auto b = encode_tile(shuffled);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(*a, *b);
    EXPECT_EQ(sha256_hex(*a), sha256_hex(*b));
    expect_round_trip(*cloud, {});
  }
}

TEST(TileCodec, DecodeIntoReusesTheBufferAndClearsOnFailure) {
  auto blob = encode_tile(random_tile_cloud(100, false, IntensityKind::kAnyFloat, 9));
  ASSERT_TRUE(blob.ok());
  TileCloud out = random_tile_cloud(300, true, IntensityKind::kInteger, 1);
  ASSERT_TRUE(decode_tile_into(*blob, out).ok());
  EXPECT_EQ(out.points.size(), 100u);
  EXPECT_FALSE(out.has_intensity);
  EXPECT_FALSE(decode_tile_into(std::string_view(*blob).substr(0, 60), out).ok());
  EXPECT_TRUE(out.points.empty());
}

// Many threads decoding (a server's workers) share a bounded set of decoders:
// what decoding pins afterwards does not grow with the number of threads,
// and a tile larger than the retained size gives its buffer back.
TEST(TileCodec, DecodeScratchStaysBoundedAcrossManyThreads) {
  auto small = encode_tile(random_tile_cloud(2000, true, IntensityKind::kInteger, 21));
  ASSERT_TRUE(small.ok());
  constexpr int kThreads = 48;
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&] {
      TileCloud out;
      for (int i = 0; i < 20; ++i) {
        if (!decode_tile_into(*small, out).ok() || out.points.size() != 2000u) ++failures;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(failures.load(), 0);
  const TileDecoderPoolStats after_threads = tile_decoder_pool_stats();
  EXPECT_GE(after_threads.idle_decoders, 1u);  // reused, not made per call
  EXPECT_LE(after_threads.idle_decoders, kMaxIdleTileDecoders);
  EXPECT_LE(after_threads.retained_scratch_bytes, kMaxIdleTileDecoders * kMaxRetainedTileDecodeBytes);

  // A tile whose payload inflates past the retained size.
  TileCloud big_cloud = random_tile_cloud(520'000, true, IntensityKind::kAnyFloat, 22);
  auto big = encode_tile(big_cloud);
  ASSERT_TRUE(big.ok());
  auto header = peek_tile_header(*big);
  ASSERT_TRUE(header.ok());
  ASSERT_GT(header->raw_bytes, kMaxRetainedTileDecodeBytes);
  auto decoded = decode_tile(*big);
  ASSERT_TRUE(decoded.ok());
  EXPECT_EQ(decoded->points.size(), big_cloud.points.size());
  EXPECT_LE(tile_decoder_pool_stats().retained_scratch_bytes, kMaxIdleTileDecoders * kMaxRetainedTileDecodeBytes);
  EXPECT_LE(tile_decoder_pool_stats().retained_scratch_bytes, after_threads.retained_scratch_bytes);
}

// --- viewpoints ---

TEST(TileCodec, ViewpointsRoundTripInPathOrder) {
  TileCloud cloud = random_tile_cloud(300, true, IntensityKind::kInteger, 31);
  for (int k = 0; k < 50; ++k) {
    // Out of the tile and in reverse x order: a path passing by, not sorted.
    cloud.viewpoints.push_back({60.0f - 1.7f * static_cast<float>(k), -35.25f, 1.9f, 40.0f + 0.5f * k, -25.0f, 15.0f});
  }
  auto blob = encode_tile(cloud);
  ASSERT_TRUE(blob.ok()) << blob.status();
  ASSERT_TRUE(peek_tile_header(*blob)->has_viewpoints);
  auto decoded = decode_tile(*blob);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->points.size(), cloud.points.size());
  ASSERT_EQ(decoded->viewpoints.size(), cloud.viewpoints.size());
  for (std::size_t k = 0; k < cloud.viewpoints.size(); ++k) {
    EXPECT_NEAR(decoded->viewpoints[k].x_m, cloud.viewpoints[k].x_m, 0.0006) << k;
    EXPECT_NEAR(decoded->viewpoints[k].y_m, cloud.viewpoints[k].y_m, 0.0006) << k;
    EXPECT_NEAR(decoded->viewpoints[k].z_m, cloud.viewpoints[k].z_m, 0.0006) << k;
    EXPECT_EQ(decoded->viewpoints[k].max_range_m, cloud.viewpoints[k].max_range_m) << k;
    EXPECT_EQ(decoded->viewpoints[k].min_elevation_deg, -25.0f) << k;
    EXPECT_EQ(decoded->viewpoints[k].max_elevation_deg, 15.0f) << k;
  }
  // Without viewpoints the blob is the format it always was.
  cloud.viewpoints.clear();
  auto plain = encode_tile(cloud);
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(peek_tile_header(*plain)->has_viewpoints);
  TileCloud reused = *decoded;  // decoding into a cloud that had viewpoints clears them
  ASSERT_TRUE(decode_tile_into(*plain, reused).ok());
  EXPECT_TRUE(reused.viewpoints.empty());
}

TEST(TileCodec, RefusesBadViewpoints) {
  TileCloud cloud = random_tile_cloud(10, false, IntensityKind::kInteger, 32);
  cloud.viewpoints = {{1.0f, 2.0f, 3.0f, 0.0f}};
  EXPECT_EQ(encode_tile(cloud).status().code(), StatusCode::kInvalidArgument);
  cloud.viewpoints = {{std::nanf(""), 2.0f, 3.0f, 50.0f}};
  EXPECT_EQ(encode_tile(cloud).status().code(), StatusCode::kInvalidArgument);
  cloud.viewpoints = {{1.0f, 2.0f, 3.0f, 50.0f, 10.0f, -10.0f}};  // field of view upside down
  EXPECT_EQ(encode_tile(cloud).status().code(), StatusCode::kInvalidArgument);
  cloud.viewpoints.assign(kMaxTileViewpoints + 1, TileViewpoint{1.0f, 1.0f, 1.0f, 50.0f});
  EXPECT_EQ(encode_tile(cloud).status().code(), StatusCode::kInvalidArgument);
  cloud.viewpoints.assign(kMaxTileViewpoints, TileViewpoint{1.0f, 1.0f, 1.0f, 50.0f});
  auto at_limit = encode_tile(cloud);
  ASSERT_TRUE(at_limit.ok()) << at_limit.status();
  EXPECT_EQ(decode_tile(*at_limit)->viewpoints.size(), kMaxTileViewpoints);
}

TEST(TileCodec, ViewpointBeamCountsRoundTripAndOldRecordsStayTwentyBytes) {
  TileCloud cloud = random_tile_cloud(40, true, IntensityKind::kInteger, 34);
  cloud.viewpoints = {{1.0f, 2.0f, 1.9f, 40.0f, -25.0f, 15.0f, 32}, {2.0f, 2.0f, 1.9f, 40.0f, -15.0f, 15.0f, 0}};
  auto with_beams = encode_tile(cloud);
  ASSERT_TRUE(with_beams.ok()) << with_beams.status();
  EXPECT_TRUE(peek_tile_header(*with_beams)->viewpoint_beams);
  auto decoded = decode_tile(*with_beams);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  ASSERT_EQ(decoded->viewpoints.size(), 2u);
  EXPECT_EQ(decoded->viewpoints[0].beams, 32);
  EXPECT_EQ(decoded->viewpoints[1].beams, 0);
  // No viewpoint knows its beams: the 20-byte records of before, and a
  // reader of them gets 0 (unknown).
  cloud.viewpoints[0].beams = 0;
  auto without = encode_tile(cloud);
  ASSERT_TRUE(without.ok());
  EXPECT_FALSE(peek_tile_header(*without)->viewpoint_beams);
  EXPECT_EQ(decode_tile(*without)->viewpoints[0].beams, 0);
  for (const std::uint16_t bad : {std::uint16_t{1}, static_cast<std::uint16_t>(kMaxViewpointBeams + 1)}) {
    cloud.viewpoints[0].beams = bad;
    EXPECT_EQ(encode_tile(cloud).status().code(), StatusCode::kInvalidArgument) << bad;
  }
}

TEST(TileCodec, ViewpointBlobsRejectEveryTruncationAndBitFlip) {
  TileCloud cloud = random_tile_cloud(5, true, IntensityKind::kInteger, 33);
  cloud.viewpoints = {{-3.0f, 4.0f, 1.5f, 80.0f}, {10.0f, 4.0f, 1.5f, 80.0f}};
  for (const std::uint16_t beams : {std::uint16_t{0}, std::uint16_t{16}}) {
    cloud.viewpoints[1].beams = beams;
    const std::string blob = *encode_tile(cloud);
    for (std::size_t len = 0; len < blob.size(); ++len) {
      EXPECT_EQ(decode_tile(std::string_view(blob).substr(0, len)).status().code(), StatusCode::kDataLoss) << len;
    }
    for (std::size_t bit = 0; bit < 8 * blob.size(); ++bit) {
      std::string flipped = blob;
      flipped[bit / 8] = static_cast<char>(flipped[bit / 8] ^ (1 << (bit % 8)));
      EXPECT_FALSE(decode_tile(flipped).ok()) << "bit " << bit << " beams " << beams;
    }
  }
}

// --- corrupt blobs ---

std::string small_blob(IntensityKind kind = IntensityKind::kInteger) {
  auto blob = encode_tile(random_tile_cloud(5, true, kind, 5));
  EXPECT_TRUE(blob.ok());
  return *blob;
}

class TileCodecCorruption : public ::testing::TestWithParam<IntensityKind> {};

TEST_P(TileCodecCorruption, EveryTruncationIsRejected) {
  const std::string blob = small_blob(GetParam());
  for (std::size_t len = 0; len < blob.size(); ++len) {
    const std::string_view cut = std::string_view(blob).substr(0, len);
    auto decoded = decode_tile(cut);
    ASSERT_FALSE(decoded.ok()) << "length " << len;
    EXPECT_EQ(decoded.status().code(), StatusCode::kDataLoss) << decoded.status();
    EXPECT_FALSE(peek_tile_header(cut).ok()) << "length " << len;
  }
  auto extended = decode_tile(blob + '\0');
  ASSERT_FALSE(extended.ok());
  EXPECT_NE(extended.status().message().find("oversized"), std::string::npos) << extended.status();
}

TEST_P(TileCodecCorruption, EverySingleBitFlipIsRejected) {
  // CRC-32C detects every single-bit error, and the two checksums cover every
  // byte of the blob (header fields, then payload), so no flip can pass.
  const std::string blob = small_blob(GetParam());
  for (std::size_t bit = 0; bit < 8 * blob.size(); ++bit) {
    std::string flipped = blob;
    flipped[bit / 8] = static_cast<char>(flipped[bit / 8] ^ (1 << (bit % 8)));
    auto decoded = decode_tile(flipped);
    ASSERT_FALSE(decoded.ok()) << "bit " << bit;
    const StatusCode code = decoded.status().code();
    EXPECT_TRUE(code == StatusCode::kDataLoss || code == StatusCode::kInvalidArgument) << decoded.status();
    EXPECT_FALSE(peek_tile_header(flipped).ok()) << "bit " << bit;
  }
}

INSTANTIATE_TEST_SUITE_P(IntensityModes, TileCodecCorruption,
                         ::testing::Values(IntensityKind::kInteger, IntensityKind::kFewLevels,
                                           IntensityKind::kAnyFloat),
                         [](const ::testing::TestParamInfo<IntensityKind>& param) {
                           switch (param.param) {
                             case IntensityKind::kInteger: return std::string("IntegerIntensity");
                             case IntensityKind::kFewLevels: return std::string("PaletteIntensity");
                             case IntensityKind::kAnyFloat: return std::string("FloatIntensity");
                           }
                           return std::string("Unknown");
                         });

// Builds a blob around arbitrary raw bytes with valid checksums, the way a
// buggy or hostile encoder would: only the codec's semantic checks stand
// between it and the decoder's loops.
std::string forge_blob(const std::string& raw, std::uint32_t point_count, std::uint16_t flags,
                       std::uint16_t version = kTileFormatVersion, std::uint32_t raw_bytes_claim = 0) {
  std::string payload(ZSTD_compressBound(raw.size()), '\0');
  payload.resize(ZSTD_compress(payload.data(), payload.size(), raw.data(), raw.size(), 1));
  std::string h(kTileHeaderBytes, '\0');
  auto put32 = [&](std::size_t off, std::uint32_t v) {
    for (int i = 0; i < 4; ++i) h[off + i] = static_cast<char>((v >> (8 * i)) & 0xFF);
  };
  std::memcpy(h.data(), "FMTILE\0\1", 8);
  h[8] = static_cast<char>(version & 0xFF);
  h[9] = static_cast<char>(version >> 8);
  h[10] = static_cast<char>(flags & 0xFF);
  h[11] = static_cast<char>(flags >> 8);
  put32(12, 0);
  put32(16, 0);
  put32(20, point_count);
  const double step = 0.001;
  std::memcpy(h.data() + 24, &step, 8);
  put32(32, static_cast<std::uint32_t>(payload.size()));
  put32(36, raw_bytes_claim != 0 ? raw_bytes_claim : static_cast<std::uint32_t>(raw.size()));
  put32(40, crc32c(payload));
  put32(44, crc32c(std::string_view(h).substr(0, 44)));
  return h + payload;
}

std::string stream_table(std::uint32_t x, std::uint32_t y, std::uint32_t z, std::uint32_t i) {
  std::string t(16, '\0');
  const std::uint32_t v[4] = {x, y, z, i};
  for (int s = 0; s < 4; ++s)
    for (int b = 0; b < 4; ++b) t[4 * s + b] = static_cast<char>((v[s] >> (8 * b)) & 0xFF);
  return t;
}

TEST(TileCodecForgery, ForgedBlobsWithValidChecksumsAreRejected) {
  // Sanity: the forger makes decodable blobs (two points at the origin).
  auto ok = decode_tile(forge_blob(stream_table(2, 2, 2, 0) + std::string(6, '\0'), 2, 0));
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->points.size(), 2u);
  auto beams =
      decode_tile(forge_blob(stream_table(1, 1, 1, 0) + std::string("\x18\0\0\0", 4) + std::string(3 + 12, '\0') +
                                 std::string("\0\0\x20\x42\x3c\xf6\xdc\x05\x10\0\0\0", 12),
                             1, 24));
  ASSERT_TRUE(beams.ok()) << beams.status();
  ASSERT_EQ(beams->viewpoints.size(), 1u);
  EXPECT_EQ(beams->viewpoints[0].beams, 16);
  EXPECT_EQ(beams->viewpoints[0].min_elevation_deg, -25.0f);

  struct Case {
    const char* what;
    std::string blob;
    const char* message;
  };
  const std::string zeros(6, '\0');
  const Case cases[] = {
      {"wrong version", forge_blob(stream_table(2, 2, 2, 0) + zeros, 2, 0, 2), "version"},
      {"unknown flag", forge_blob(stream_table(2, 2, 2, 0) + zeros, 2, 0x80), "flags"},
      {"too many points", forge_blob(stream_table(2, 2, 2, 0) + zeros, kMaxTilePoints + 1, 0), "limit"},
      {"bomb: raw size far beyond the point count", forge_blob(std::string(100000, '\0'), 2, 0), "impossible"},
      {"raw size claim differs from the frame", forge_blob(stream_table(2, 2, 2, 0) + zeros, 2, 0, 1, 23),
       "does not match"},
      {"stream table does not add up", forge_blob(stream_table(2, 2, 3, 0) + zeros, 2, 0), "add up"},
      {"varint runs off its stream", forge_blob(stream_table(2, 2, 2, 0) + "\x80\x80" + zeros.substr(2), 2, 0),
       "malformed"},
      {"delta leaves int32", forge_blob(stream_table(6, 2, 2, 0) + "\xfe\xff\xff\xff\x1f" + std::string(5, '\0'), 2, 0),
       "malformed"},
      {"intensity out of range", forge_blob(stream_table(1, 1, 1, 3) + std::string(3, '\0') + "\x80\x80\x08", 1, 3),
       "intensity"},
      {"intensity bytes without the flag", forge_blob(stream_table(1, 1, 1, 1) + std::string(4, '\0'), 1, 0),
       "intensity"},
      {"palette index outside the palette",
       forge_blob(stream_table(1, 1, 1, 6) + std::string(3, '\0') + std::string("\0\0\0\0\0\1", 6), 1, 5), "palette"},
      {"viewpoint stream not a whole number of viewpoints",
       forge_blob(stream_table(1, 1, 1, 0) + std::string("\x15\0\0\0", 4) + std::string(3 + 21, '\0'), 1, 8),
       "viewpoint"},
      {"viewpoint with a zero range",
       forge_blob(stream_table(1, 1, 1, 0) + std::string("\x14\0\0\0", 4) + std::string(3 + 20, '\0'), 1, 8),
       "viewpoint"},
      {"viewpoint with one beam",
       forge_blob(stream_table(1, 1, 1, 0) + std::string("\x18\0\0\0", 4) + std::string(3 + 12, '\0') +
                      std::string("\0\0\x20\x42\x3c\xf6\xdc\x05\x01\0\0\0", 12),
                  1, 24),
       "beam count"},
      {"viewpoint beam record with its reserved bytes set",
       forge_blob(stream_table(1, 1, 1, 0) + std::string("\x18\0\0\0", 4) + std::string(3 + 12, '\0') +
                      std::string("\0\0\x20\x42\x3c\xf6\xdc\x05\x10\0\x01\0", 12),
                  1, 24),
       "beam count"},
      {"beam flag without viewpoints", forge_blob(stream_table(2, 2, 2, 0) + zeros, 2, 16), "flags"},
      {"palette and integer flags together", forge_blob(stream_table(1, 1, 1, 1) + std::string(4, '\0'), 1, 7),
       "flags"},
  };
  for (const Case& c : cases) {
    auto decoded = decode_tile(c.blob);
    ASSERT_FALSE(decoded.ok()) << c.what;
    EXPECT_NE(decoded.status().message().find(c.message), std::string::npos) << c.what << ": " << decoded.status();
  }
  std::string bad_magic = small_blob();
  bad_magic[0] = 'X';
  EXPECT_EQ(decode_tile(bad_magic).status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(decode_tile(bad_magic).status().message().find("magic"), std::string::npos);
}

TEST(TileCodecForgery, RandomGarbageNeverCrashes) {
  std::mt19937 rng(1234);
  const std::string valid = small_blob();
  for (int iter = 0; iter < 3000; ++iter) {
    std::string junk;
    const int mode = iter % 3;
    if (mode == 0) {  // pure noise
      junk.resize(rng() % 300);
      for (char& c : junk) c = static_cast<char>(rng());
    } else if (mode == 1) {  // a valid header followed by noise
      junk = valid.substr(0, kTileHeaderBytes);
      junk.resize(kTileHeaderBytes + rng() % 200);
      for (std::size_t i = kTileHeaderBytes; i < junk.size(); ++i) junk[i] = static_cast<char>(rng());
    } else {  // checksummed noise inside a real zstd frame: exercises the stream parser
      std::string raw = stream_table(rng() % 16, rng() % 16, rng() % 16, rng() % 16);
      raw.resize(raw.size() + rng() % 64);
      for (std::size_t i = 16; i < raw.size(); ++i) raw[i] = static_cast<char>(rng());
      junk = forge_blob(raw, rng() % 8, static_cast<std::uint16_t>(rng() % 8));
    }
    auto decoded = decode_tile(junk);
    if (decoded.ok()) {  // only well-formed forged blobs may pass, and then consistently
      EXPECT_EQ(mode, 2);
      for (const TilePoint& p : decoded->points) EXPECT_TRUE(std::isfinite(p.x_m) && std::isfinite(p.intensity));
    }
  }
}

}  // namespace
}  // namespace fleetmap
