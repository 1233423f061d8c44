// Wheel odometry: the base's forward speed as the wheel encoders report it,
// with a scale error (worn or mis-specified tyre radius: a few percent) and
// white noise while moving. At rest the encoders read exactly zero.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/sim/trajectory.hpp"

namespace fleetmap::sim {

struct WheelModelConfig {
  double rate_hz = 50.0;
  double scale_error = 0.02;        // measured = (1 + scale_error) * true
  double noise_std_mps = 0.01;
  double at_rest_threshold_mps = 0.005;
};

Status validate(const WheelModelConfig& config);
std::map<std::string, double> wheel_noise_parameters(const WheelModelConfig& config);

// True forward speed of base at t: the map-frame velocity projected on base's x axis.
double true_forward_speed(const Trajectory& trajectory, double t_s);

std::vector<WheelSpeed> simulate_wheel(const Trajectory& trajectory, const WheelModelConfig& config,
                                       std::uint64_t seed);

}  // namespace fleetmap::sim
