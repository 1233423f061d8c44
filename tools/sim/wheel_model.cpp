#include "tools/sim/wheel_model.hpp"

#include <cmath>

#include "tools/dataset/stamp_ns.hpp"
#include "tools/sim/random.hpp"

namespace fleetmap::sim {

Status validate(const WheelModelConfig& c) {
  if (!(c.rate_hz > 0.0)) return InvalidArgument("wheel: rate_hz must be > 0");
  if (!std::isfinite(c.scale_error) || c.scale_error <= -1.0) return InvalidArgument("wheel: scale_error must be > -1");
  if (!(c.noise_std_mps >= 0.0) || !(c.at_rest_threshold_mps >= 0.0)) {
    return InvalidArgument("wheel: noise and threshold must be >= 0");
  }
  return Status::Ok();
}

std::map<std::string, double> wheel_noise_parameters(const WheelModelConfig& c) {
  return {{"scale_error", c.scale_error}, {"noise_std_mps", c.noise_std_mps}};
}

double true_forward_speed(const Trajectory& trajectory, double t_s) {
  const FrameKinematics k = trajectory.kinematics(t_s);
  return k.velocity_map_mps.dot(k.T_map_frame.linear().col(0));
}

std::vector<WheelSpeed> simulate_wheel(const Trajectory& trajectory, const WheelModelConfig& c, std::uint64_t seed) {
  Rng rng(derive_seed(seed, 0x5748454c /* "WHEL" */));
  const std::int64_t step_ns = dataset::period_ns(c.rate_hz);  // stamps on an integer-ns clock
  const auto count = static_cast<std::size_t>(std::floor(trajectory.duration_s() * c.rate_hz + 1e-9)) + 1;
  std::vector<WheelSpeed> out;
  out.reserve(count);
  for (std::size_t k = 0; k < count; ++k) {
    const double t = dataset::seconds_from_ns(static_cast<std::int64_t>(k) * step_ns);
    const double v = true_forward_speed(trajectory, t);
    const double n = rng.gaussian();  // drawn every sample: noise does not depend on stops
    const double measured =
        std::abs(v) < c.at_rest_threshold_mps ? 0.0 : (1.0 + c.scale_error) * v + c.noise_std_mps * n;
    out.push_back({t, measured});
  }
  return out;
}

}  // namespace fleetmap::sim
