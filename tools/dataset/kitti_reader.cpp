#include "tools/dataset/kitti_reader.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cmath>

#include "tools/dataset/internal/le_bytes.hpp"
#include "tools/dataset/internal/read_file.hpp"

namespace fleetmap::dataset {

namespace {
constexpr double kPi = 3.14159265358979323846;
}  // namespace

LidarRingModel hdl64e_ring_model() {
  LidarRingModel m;
  m.model = "Velodyne HDL-64E (KITTI)";
  for (int k = 31; k >= 0; --k) m.elevations_deg.push_back(-8.8333 - 0.5 * k);  // lower block, ascending
  for (int k = 31; k >= 0; --k) m.elevations_deg.push_back(2.0 - k / 3.0);      // upper block
  m.azimuth_resolution_deg = 0.09;
  m.min_range_m = 0.9;
  m.max_range_m = 120.0;
  m.sweep_period_s = 0.1;
  return m;
}

int nearest_ring(const LidarRingModel& rings, double elevation_deg) {
  const auto& e = rings.elevations_deg;
  auto it = std::lower_bound(e.begin(), e.end(), elevation_deg);
  if (it == e.begin()) return 0;
  if (it == e.end()) return static_cast<int>(e.size()) - 1;
  const auto hi = static_cast<int>(it - e.begin());
  return (elevation_deg - e[static_cast<std::size_t>(hi - 1)] < e[static_cast<std::size_t>(hi)] - elevation_deg) ? hi - 1 : hi;
}

Result<LidarScan> read_kitti_bin(const std::string& path, const KittiScanOptions& o) {
  if (o.rings.elevations_deg.empty()) return InvalidArgument("kitti: empty ring model");
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return NotFound("cannot open " + path);
  if (!S_ISREG(st.st_mode)) return InvalidArgument(path + ": not a regular file");
  if (static_cast<std::uint64_t>(st.st_size) > o.max_file_bytes) {
    return InvalidArgument(path + ": " + std::to_string(st.st_size) + " bytes is more than a KITTI scan's limit of " +
                           std::to_string(o.max_file_bytes));
  }
  FLEETMAP_ASSIGN_OR_RETURN(const std::string bytes, internal::read_whole_file(path));
  if (bytes.size() % 16 != 0) {
    return DataLoss(path + ": " + std::to_string(bytes.size()) +
                    " bytes is not a whole number of 16-byte points (x, y, z, reflectance float32): truncated?");
  }
  const std::size_t n = bytes.size() / 16;
  LidarScan scan;
  scan.stamp_s = o.stamp_s;
  scan.points.reserve(n);
  double start_azimuth = 0.0;
  bool have_start = false;
  for (std::size_t i = 0; i < n; ++i) {
    const char* p = bytes.data() + 16 * i;
    const float x = internal::get_f32(p), y = internal::get_f32(p + 4), z = internal::get_f32(p + 8);
    const float reflectance = internal::get_f32(p + 12);
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z) || !std::isfinite(reflectance)) {
      return InvalidArgument(path + ": point " + std::to_string(i) + " (byte " + std::to_string(16 * i) +
                             ") has a non-finite value");
    }
    if (o.skip_zero_points && x == 0.0f && y == 0.0f && z == 0.0f) continue;
    const double horizontal = std::hypot(static_cast<double>(x), static_cast<double>(y));
    const double elevation_deg = std::atan2(static_cast<double>(z), horizontal) * 180.0 / kPi;
    const double azimuth = std::atan2(static_cast<double>(y), static_cast<double>(x));
    if (!have_start) {
      start_azimuth = azimuth;
      have_start = true;
    }
    // Clockwise rotation: azimuth decreases with time.
    double swept = std::fmod(start_azimuth - azimuth, 2.0 * kPi);
    if (swept < 0.0) swept += 2.0 * kPi;
    LidarPoint lp;
    lp.x_m = x;
    lp.y_m = y;
    lp.z_m = z;
    lp.intensity = std::clamp(reflectance, 0.0f, 1.0f) * 255.0f;
    lp.ring = static_cast<std::uint16_t>(nearest_ring(o.rings, elevation_deg));
    lp.time_offset_s = static_cast<float>(swept / (2.0 * kPi) * o.sweep_period_s);
    scan.points.push_back(lp);
  }
  return scan;
}

}  // namespace fleetmap::dataset
