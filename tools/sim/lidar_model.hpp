// A spinning multi-beam lidar (Velodyne VLP-16 by default) simulated against a RayCaster.
//
// The sensor is described by data, not constants: a list of beam elevations
// (ring 0 = lowest, as in localizer/sensor_data.hpp), the number of firing
// columns per revolution and the rotation rate. One sweep covers one
// revolution starting at the sweep's stamp: column c fires at
// stamp + c / (columns * rate), laser k of a column a further
// k * laser_firing_interval_s later. Each ray is cast from the lidar pose at
// its own firing time (motion distortion, as a real spinning lidar has) and
// the point is reported in the lidar frame of that same instant.
//
// Measurement model, per ray:
//  - range: true range + N(0, range_noise_std_m), returns below min_range_m
//    or beyond max_range_m are missing;
//  - detection: the returned power ~ reflectivity * cos(incidence) / range^2
//    (Lambertian target, the lidar equation) must exceed the power of a
//    `detection_reflectivity_at_max_range` target at max_range_m, with a soft
//    (logistic) edge: dark, far or grazing surfaces (glass, far asphalt)
//    drop out as they do on real sensors;
//  - random dropouts with `dropout_probability` on top;
//  - intensity: 255 * reflectivity * cos(incidence) with multiplicative noise,
//    clamped to [0, 255] (a calibrated-reflectivity style value).
// All noise is counter-based on (seed, ray index): results do not depend on
// threads (see tools/sim/random.hpp). The scene's own draws (foliage depth,
// glass, tools/sim/raycaster.hpp) come from the same ray index on a stream
// of the sweep's seed, with the ray's firing time for the foliage's sway.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <nlohmann/json_fwd.hpp>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/sim/actors.hpp"
#include "tools/sim/raycaster.hpp"

namespace fleetmap::sim {

struct LidarConfig {
  std::string model = "VLP-16";
  std::vector<double> beam_elevations_deg;  // ring order, ascending; ring = index
  int columns_per_sweep = 1800;             // 0.2 deg azimuth step at 10 Hz
  double rotation_rate_hz = 10.0;
  bool clockwise = true;                    // seen from above, as Velodynes spin
  double start_azimuth_deg = 180.0;         // of column 0, from the lidar x axis, CCW positive
  double laser_firing_interval_s = 2.304e-6;
  double min_range_m = 0.5;
  double max_range_m = 100.0;
  double range_noise_std_m = 0.02;
  double dropout_probability = 0.01;
  double detection_reflectivity_at_max_range = 0.10;
  double detection_softness = 0.15;         // relative width of the logistic edge
  double intensity_noise_fraction = 0.05;

  std::size_t rays_per_sweep() const {
    return beam_elevations_deg.size() * static_cast<std::size_t>(columns_per_sweep);
  }
  double sweep_period_s() const { return 1.0 / rotation_rate_hz; }
  double azimuth_step_deg() const { return 360.0 / columns_per_sweep; }
};

// `beams` elevations evenly from min to max (VLP-16: 16, -15, +15 -> 2 deg steps).
LidarConfig make_uniform_lidar(const std::string& model, int beams, double elevation_min_deg,
                               double elevation_max_deg, int columns_per_sweep, double rotation_rate_hz,
                               double max_range_m, double range_noise_std_m);
LidarConfig vlp16_config();        // the run's sensor
LidarConfig survey_lidar_config(); // a denser 32-beam mapping lidar (-25..+15 deg, 0.2 deg, 1 cm noise)

// kInvalidArgument naming the bad field (no beams, unsorted, |elev| >= 90,
// non-positive rate/columns, min >= max range, negative noise, p outside [0,1]).
Status validate(const LidarConfig& config);

// The sensor description as stored in the dataset's metadata, and back.
nlohmann::json lidar_config_to_json(const LidarConfig& config);
Result<LidarConfig> lidar_config_from_json(const nlohmann::json& j);

// Unit direction of (ring, column) in the lidar frame (x forward, y left, z up).
Eigen::Vector3d beam_direction(const LidarConfig& config, int ring, int column);
// Firing time of (ring, column) after the sweep's stamp.
double firing_offset_s(const LidarConfig& config, int ring, int column);

// The measurement model above applied to one true hit: false when the
// return is missing (out of range, not detected, dropped); else the noisy
// range and the intensity. `ray_key` identifies the ray uniquely under `seed`
// (its noise is a function of both). Shared by the run's lidar and the survey.
bool measure_return(const LidarConfig& config, const RayHit& hit, std::uint64_t seed, std::uint64_t ray_key,
                    double& range_m, float& intensity);

// Pose of the lidar in the map frame at absolute time t_s. Called serially
// (never from worker threads), `pose_samples` + 1 times per sweep, at equally
// spaced times covering the sweep; poses in between are interpolated
// (lerp + slerp), which is exact enough at 100 Hz pose rates.
using LidarPoseFunction = std::function<Eigen::Isometry3d(double t_s)>;

struct SweepStats {
  std::size_t rays = 0;
  std::size_t returns = 0;       // points emitted
  std::size_t actor_returns = 0; // of which on moving actors
};

// Owns scratch buffers so sweeps allocate nothing once warmed up.
// Thread safety: one simulate() at a time per instance; it runs the rays of
// a sweep in parallel itself (TBB), deterministically.
class LidarSimulator {
 public:
  // `config` must pass validate() (asserted).
  explicit LidarSimulator(LidarConfig config, int pose_samples = 20);

  const LidarConfig& config() const { return config_; }

  // One revolution starting at stamp_s. `actors` (with the `world` they move
  // in, for their ground height) may be null: no moving actors. The points of
  // `out` are in firing order (column-major, rings ascending within a column),
  // missing returns left out; out.stamp_s = stamp_s.
  SweepStats simulate(const RayCaster& scene, const World* world, const std::vector<MovingActor>* actors,
                      const LidarPoseFunction& T_map_lidar, double stamp_s, std::uint64_t noise_seed,
                      LidarScan& out);

 private:
  struct RayResult {
    LidarPoint point;
    bool valid = false;
    bool on_actor = false;
  };
  LidarConfig config_;
  int pose_samples_;
  std::vector<double> cos_elevation_, sin_elevation_;  // per ring
  std::vector<double> cos_azimuth_, sin_azimuth_;      // per column
  double max_tan_elevation_ = 0.0;
  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> pose_knots_;
  struct NearActor {
    std::uint32_t index = 0;  // into the actors vector
    double ground_z = 0.0;    // under it at mid-sweep (actors do not cross curbs)
  };
  std::vector<NearActor> near_actors_;
  std::vector<RayResult> results_;
};

// Convenience for one-off sweeps (tests): a fresh simulator, one sweep.
LidarScan simulate_sweep(const RayCaster& scene, const LidarConfig& config, const LidarPoseFunction& T_map_lidar,
                         double stamp_s, std::uint64_t noise_seed, const World* world = nullptr,
                         const std::vector<MovingActor>* actors = nullptr);

}  // namespace fleetmap::sim
