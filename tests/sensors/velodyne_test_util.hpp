// Velodyne sweeps simulated with the sensor's own firing timing: every laser
// of every firing slot cast from a fixed pose into a simulated world, the
// beam's azimuth advancing with its firing time (constant rotation), through
// the simulator's measurement model (range noise, detection, dropouts). Such
// a sweep is exactly what a real sensor would packetise, so encoding and
// decoding it must give it back within the packet format's resolution.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "sensors/velodyne_model.hpp"
#include "tests/sim/sim_test_util.hpp"
#include "tools/sim/lidar_model.hpp"

namespace fleetmap::sensors::testing {

struct SimulatedFiring {
  double time_s = 0.0;       // absolute
  double azimuth_deg = 0.0;  // Velodyne azimuth (clockwise), unwrapped
  int laser = 0;
  double range_m = 0.0;
  float intensity = 0.0f;
};

// A room with walls and a ceiling around the origin: nearly every ray returns.
inline sim::World velodyne_room() {
  using sim::testing::make_box;
  return sim::testing::flat_world(40.0, {make_box({18.5, 0, 5}, {0.5, 20, 12}), make_box({-12.5, 0, 5}, {0.5, 20, 12}),
                                         make_box({0, 14.5, 5}, {20, 0.5, 12}), make_box({0, -21.5, 5}, {20, 0.5, 12}),
                                         make_box({4, 3, 1}, {1, 1, 1}), make_box({0, 0, 9.5}, {20, 22, 0.5})});
}

// `sequences` firing sequences from `first_firing_s` at `azimuth0_deg`,
// rotating at `rate_hz`; the lidar sits 1.5 m above the floor.
inline std::vector<SimulatedFiring> simulate_velodyne_firings(const sim::RayCaster& scene, VelodyneModel model,
                                                              double first_firing_s, double azimuth0_deg,
                                                              double rate_hz, int sequences, std::uint64_t seed) {
  const VelodyneModelSpec& spec = velodyne_spec(model);
  sim::LidarConfig measurement = sim::vlp16_config();
  measurement.max_range_m = 120.0;
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  const Eigen::Vector3d origin(0.0, 0.0, 1.5);
  std::vector<SimulatedFiring> out;
  for (int s = 0; s < sequences; ++s) {
    for (int l = 0; l < spec.lasers; ++l) {
      SimulatedFiring f;
      f.laser = l;
      f.time_s = first_firing_s + s * spec.sequence_period_us * 1e-6 +
                 (velodyne_firing_offset_us(spec, 0, l, false) - velodyne_firing_offset_us(spec, 0, 0, false)) * 1e-6;
      f.azimuth_deg = azimuth0_deg + 360.0 * rate_hz * (f.time_s - first_firing_s) +
                      spec.azimuth_offset_deg[static_cast<std::size_t>(l)];
      const double el = spec.elevation_deg[static_cast<std::size_t>(l)] * kDeg, az = f.azimuth_deg * kDeg;
      const Eigen::Vector3d dir(std::cos(el) * std::cos(az), -std::cos(el) * std::sin(az), std::sin(el));
      const std::uint64_t key = static_cast<std::uint64_t>(s) * 64 + static_cast<std::uint64_t>(l);
      const sim::RayHit hit = scene.cast(origin, dir, 125.0, sim::ray_context(seed, key, f.time_s));
      double range = 0.0;
      float intensity = 0.0f;
      if (!sim::measure_return(measurement, hit, seed, key, range, intensity)) continue;
      f.range_m = range;
      f.intensity = std::round(intensity);
      out.push_back(f);
    }
  }
  return out;
}

// The firings as one lidar scan stamped at the first one.
inline LidarScan firings_to_scan(const std::vector<SimulatedFiring>& firings, VelodyneModel model) {
  const VelodyneModelSpec& spec = velodyne_spec(model);
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  LidarScan scan;
  scan.stamp_s = firings.empty() ? 0.0 : firings.front().time_s;
  for (const SimulatedFiring& f : firings) {
    const double el = spec.elevation_deg[static_cast<std::size_t>(f.laser)] * kDeg, az = f.azimuth_deg * kDeg;
    LidarPoint p;
    p.x_m = static_cast<float>(f.range_m * std::cos(el) * std::cos(az));
    p.y_m = static_cast<float>(-f.range_m * std::cos(el) * std::sin(az));
    p.z_m = static_cast<float>(f.range_m * std::sin(el));
    p.intensity = f.intensity;
    p.ring = spec.ring[static_cast<std::size_t>(f.laser)];
    p.time_offset_s = static_cast<float>(f.time_s - scan.stamp_s);
    scan.points.push_back(p);
  }
  return scan;
}

}  // namespace fleetmap::sensors::testing
