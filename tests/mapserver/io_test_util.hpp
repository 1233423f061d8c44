// Helpers shared by the import/export tests: a scratch directory per test,
// file writers for hand-made PCDs, and the real data paths.
#pragma once

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mapserver/point_stream.hpp"

namespace fleetmap::testing {

inline std::string shared_data(const std::string& relative) {
  return std::string(FLEETMAP_SHARED_DATA_DIR) + "/" + relative;
}

#define FLEETMAP_REQUIRE_FILE(path)                                                  \
  do {                                                                               \
    if (!std::filesystem::exists(path)) GTEST_SKIP() << "test data absent: " << (path); \
  } while (0)

// A fresh directory under the build tree, removed at the end of the test.
class ScratchDir {
 public:
  ScratchDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::path(FLEETMAP_BINARY_DIR) / "test_scratch" /
            (std::string(info->test_suite_name()) + "." + info->name());
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

inline void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

// The whole file, "" if unreadable (a tellg-sized read: istreambuf_iterator
// trips GCC 12's -Wnull-dereference).
inline std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  const std::streamoff size = in ? static_cast<std::streamoff>(in.tellg()) : 0;
  std::string bytes(static_cast<std::size_t>(size > 0 ? size : 0), '\0');
  in.seekg(0);
  in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return bytes;
}

inline void write_bytes(const std::string& path, const std::string& header, const std::vector<std::uint8_t>& data) {
  std::ofstream out(path, std::ios::binary);
  out << header;
  out.write(reinterpret_cast<const char*>(data.data()), static_cast<std::streamsize>(data.size()));
}

template <typename T>
void append_value(std::vector<std::uint8_t>& out, T v) {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.insert(out.end(), b, b + sizeof(T));
}

// Points on three orthogonal planes plus noise, seeded: something like a
// street corner, spread over [x0, x0 + extent) x [y0, y0 + extent).
inline std::vector<SourcePoint> street_corner_points(std::size_t n, double x0, double y0, double extent,
                                                     unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<SourcePoint> pts(n);
  for (std::size_t i = 0; i < n; ++i) {
    SourcePoint& p = pts[i];
    const int plane = static_cast<int>(i % 3);
    p.x = x0 + (plane == 1 ? 0.3 * extent : u(rng) * extent);
    p.y = y0 + (plane == 2 ? 0.6 * extent : u(rng) * extent);
    p.z = plane == 0 ? 0.02 * u(rng) : 5.0 * u(rng);
    p.intensity = static_cast<float>(static_cast<int>(u(rng) * 255.0));
  }
  return pts;
}

}  // namespace fleetmap::testing

namespace fleetmap::testing {

// Drains a stream in chunks of `chunk` points.
inline Result<std::vector<SourcePoint>> read_all(PointStream& stream, std::size_t chunk = 1000) {
  std::vector<SourcePoint> all, buf(chunk);
  for (;;) {
    auto got = stream.read(buf.data(), buf.size());
    if (!got.ok()) return got.status();
    if (got.value() == 0) return all;
    all.insert(all.end(), buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(got.value()));
  }
}

}  // namespace fleetmap::testing
