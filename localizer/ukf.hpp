// ErrorStateUkf: an unscented Kalman filter on the navigation manifold.
//
// Sigma points are drawn in the 18-dimensional error space of nav_state.hpp
// and mapped onto the manifold with ⊞, propagated through the IMU strapdown
// model, and averaged back with ⊟ around the propagated central point
// (Brossard et al., "Unscented Kalman Filtering on Lie Groups", IROS 2017;
// Hertzberg et al., "Integrating generic sensor fusion algorithms with sound
// state representations through encapsulation of manifolds", 2013). No
// Jacobians are written by hand: every measurement model is a plain function
// of a NavState, so adding one (NDT pose, GNSS with bias, wheel speed with
// scale) is a few lines in ukf_measurements.hpp.
//
// Scaled unscented transform (Julier 2002, Wan & van der Merwe 2000) with
// α = 1, β = 2, κ = 0 by default: λ = 0, i.e. the spherical cubature rule,
// whose weights are all positive so the covariance stays positive definite.
//
// Thread safety: none; one filter per thread.
#pragma once

#include <array>
#include <functional>

#include <Eigen/Core>

#include "localizer/nav_state.hpp"
#include "storage/status.hpp"

namespace fleetmap {

// Continuous-time noise densities of the IMU and of the slowly varying states.
struct ImuNoise {
  double gyro_noise_density = 2e-3;          // rad/s/√Hz (white noise on ω)
  double accel_noise_density = 2e-2;         // m/s²/√Hz (white noise on f)
  double gyro_bias_random_walk = 2e-5;       // rad/s²/√Hz
  double accel_bias_random_walk = 2e-4;      // m/s³/√Hz
  double wheel_scale_random_walk = 1e-5;     // 1/√s
  double gnss_bias_random_walk = 0.01;       // m/√s (the bias drifts as satellites move)
};

struct UkfSettings {
  ImuNoise noise;
  double alpha = 1.0;
  double beta = 2.0;
  double kappa = 0.0;
  double gravity_mps2 = 9.80665;  // map frame z up: g = (0, 0, -gravity)
  // Longer IMU gaps are integrated in steps of at most this length, and a
  // single gap longer than max_gap_s is refused (the caller resets instead).
  double max_step_s = 0.02;
  double max_gap_s = 1.0;
  // Floor on every variance, so a state that is not excited (wheel scale
  // without wheel data) keeps the covariance positive definite.
  double min_variance = 1e-12;
};

// Measurement vectors and matrices of up to 6 dimensions, on the stack.
using MeasurementVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1>;
using MeasurementMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;

// h(x) ⊟ z for one state: the residual a state would produce against the
// measurement. Returning the residual rather than h(x) lets models wrap angles
// and compare rotations on the manifold themselves.
using ResidualFunction = std::function<MeasurementVector(const NavState&)>;

struct MeasurementUpdateResult {
  bool accepted = false;
  double nis = 0.0;  // normalised innovation squared: χ²(dim) when consistent
  int dim = 0;
  MeasurementVector innovation;  // z − E[h(x)]
};

class ErrorStateUkf {
 public:
  static constexpr int kSigmaCount = 2 * kErrorStateDim + 1;

  explicit ErrorStateUkf(const UkfSettings& settings = {});

  // Sets the state and its covariance; kInvalidArgument if P is not symmetric
  // positive definite or has non-finite entries.
  Status reset(const NavState& state, const ErrorCovariance& covariance);

  // Integrates one IMU interval ending at `stamp_s`, with angular velocity
  // and specific force already expressed in the base frame. Rejects a
  // non-finite sample or a gap longer than settings.max_gap_s
  // (kOutOfRange); a non-increasing stamp is a no-op.
  Status predict(const Eigen::Vector3d& gyro_base_radps, const Eigen::Vector3d& accel_base_mps2,
                 double stamp_s);

  // One unscented measurement update. `residual` must return vectors of
  // `noise.rows()` entries. If gate_nis > 0 and the innovation's NIS exceeds
  // it, the update is not applied (accepted = false) — an outlier gate.
  MeasurementUpdateResult update(const ResidualFunction& residual, const MeasurementMatrix& noise,
                                 double gate_nis = 0.0);

  const NavState& state() const { return state_; }
  const ErrorCovariance& covariance() const { return covariance_; }
  const UkfSettings& settings() const { return settings_; }
  bool initialized() const { return initialized_; }

  // Inflates chosen error components, e.g. after a GNSS reset or an outage.
  void add_covariance(int index, int size, double variance);

 private:
  // Fills sigma_ with x̂ ⊞ ±columns of chol((n+λ)P); false if P lost definiteness.
  bool draw_sigma_points();
  void propagate_step(NavState& x, const Eigen::Vector3d& gyro, const Eigen::Vector3d& accel,
                      double dt) const;
  void condition_covariance();

  UkfSettings settings_;
  double lambda_ = 0.0;
  double weight_mean0_ = 0.0, weight_cov0_ = 0.0, weight_i_ = 0.0;
  NavState state_;
  ErrorCovariance covariance_ = ErrorCovariance::Identity();
  bool initialized_ = false;
  // Scratch, reused by every predict/update so nothing is allocated per call.
  ErrorCovariance sqrt_covariance_;
  std::array<NavState, kSigmaCount> sigma_;
  std::array<ErrorVector, kSigmaCount> deviation_;
};

}  // namespace fleetmap
