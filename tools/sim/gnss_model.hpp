// A GNSS receiver with dual-antenna heading, as on the paper's delivery robot
// (positions in WGS84 at 5 Hz, plus heading).
//
// Error model, per fix, in the map's east-north-up frame:
//   position = truth + steady bias + Gauss-Markov(σ, τ) + white noise
//              (+ a multipath jump while one is active)
//   heading  = true yaw + steady offset + Gauss-Markov + white noise
// The defaults reproduce the paper's Table I for GNSS: a steady −0.46 m in x
// (east), ~0 in y, σx 0.22 m, σy 0.18 m, and a heading offset of ~1.5° with
// σ ~0.8°. The Gauss-Markov part is the first-order model used for slowly
// varying GNSS errors (e.g. Groves, "Principles of GNSS, Inertial, and
// Multisensor Integrated Navigation Systems", 2nd ed., §14.3.2):
//   x_{k+1} = φ x_k + σ sqrt(1 − φ²) w_k,  φ = exp(−Δt / τ).
// Multipath: while the antenna is within `multipath_radius_m` of a building
// at least `multipath_building_height_m` tall, jumps of a few metres start at
// `multipath_rate_hz` and last a few seconds; the receiver's reported std
// grows there, but less than the true error (as real receivers under-report).
// Outages: fixes are missing for a few seconds, roughly every
// `outage_interval_s` (jittered), never during the first `clear_start_s`.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "localizer/sensor_data.hpp"
#include "mapserver/map_frame.hpp"
#include "storage/status.hpp"
#include "tools/sim/trajectory.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim {

struct GnssModelConfig {
  double rate_hz = 5.0;
  Eigen::Vector3d steady_bias_enu_m = Eigen::Vector3d(-0.46, 0.0, 0.0);
  double heading_offset_rad = 1.5 * 3.14159265358979323846 / 180.0;
  double gauss_markov_std_m = 0.15;        // horizontal, per axis
  double gauss_markov_tau_s = 60.0;
  double vertical_gauss_markov_std_m = 0.4;
  double white_noise_std_m = 0.12;         // horizontal, per axis
  double vertical_white_noise_std_m = 0.3;
  double heading_gauss_markov_std_rad = 0.5 * 3.14159265358979323846 / 180.0;
  double heading_gauss_markov_tau_s = 120.0;
  double heading_white_noise_std_rad = 0.5 * 3.14159265358979323846 / 180.0;
  // Multipath near tall buildings.
  double multipath_building_height_m = 15.0;
  double multipath_radius_m = 25.0;
  double multipath_rate_hz = 0.04;         // jump starts per second while exposed
  double multipath_jump_min_m = 1.0;
  double multipath_jump_max_m = 4.0;
  double multipath_duration_min_s = 2.0;
  double multipath_duration_max_s = 8.0;
  // Outages.
  double outage_interval_s = 150.0;        // mean spacing; 0 = none
  double outage_duration_min_s = 3.0;
  double outage_duration_max_s = 10.0;
  double clear_start_s = 15.0;             // no outage or multipath before this
  // What the receiver reports.
  double reported_std_m = 0.25;
  double reported_heading_std_rad = 0.9 * 3.14159265358979323846 / 180.0;
  double reported_std_factor_near_buildings = 2.0;
};

Status validate(const GnssModelConfig& config);
std::map<std::string, double> gnss_noise_parameters(const GnssModelConfig& config);

// Truth of one fix's error (truth/gnss_error.csv).
struct GnssErrorSample {
  double stamp_s = 0.0;
  Eigen::Vector3d error_enu_m = Eigen::Vector3d::Zero();  // measured - true, map frame
  double heading_error_rad = 0.0;
  bool multipath = false;       // a jump is active
  bool near_tall_building = false;
};

struct GnssSimulation {
  std::vector<GnssFix> fixes;
  std::vector<GnssErrorSample> errors;  // one per fix
  std::vector<std::pair<double, double>> outages_s;  // [start, end) intervals
};

// Height of the tallest building (top above the terrain) whose footprint
// comes within radius_m of (x, y); 0 when none.
double tallest_building_within(const World& world, const Eigen::Vector2d& xy_m, double radius_m);

GnssSimulation simulate_gnss(const Trajectory& trajectory, const World& world, const MapFrame& frame,
                             const GnssModelConfig& config, std::uint64_t seed);

}  // namespace fleetmap::sim
