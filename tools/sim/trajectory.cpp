#include "tools/sim/trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "tools/dataset/stamp_ns.hpp"

namespace fleetmap::sim {

namespace {

constexpr double kDifferenceStep_s = 0.005;  // central differences for rates

// One nominal lap of the route resampled at equal arc-length steps.
struct LapSamples {
  std::vector<Eigen::Vector2d> position_m;  // smoothed
  std::vector<double> speed_limit_mps;      // 0 = none (route advisory)
  std::vector<double> stop_s;               // dwell at this sample (0 = none)
  std::vector<double> curvature_1pm;        // of the smoothed path
  double ds_m = 0.1;
};

LapSamples resample_route(const World& world, const TrajectoryConfig& c) {
  const auto& route = world.route;
  const std::size_t n = route.size();
  std::vector<double> cumulative(n + 1, 0.0);
  for (std::size_t k = 0; k < n; ++k) {
    cumulative[k + 1] = cumulative[k] + (route[(k + 1) % n].position_m - route[k].position_m).norm();
  }
  const double length = cumulative[n];
  const auto samples = static_cast<std::size_t>(std::max(8.0, std::round(length / c.path_sample_m)));
  LapSamples lap;
  lap.ds_m = length / static_cast<double>(samples);
  std::vector<Eigen::Vector2d> raw(samples);
  lap.speed_limit_mps.assign(samples, 0.0);
  lap.stop_s.assign(samples, 0.0);
  std::size_t seg = 0;
  for (std::size_t i = 0; i < samples; ++i) {
    const double s = static_cast<double>(i) * lap.ds_m;
    while (seg + 1 < n && cumulative[seg + 1] <= s) ++seg;
    const double seg_len = cumulative[seg + 1] - cumulative[seg];
    const double f = seg_len > 0.0 ? (s - cumulative[seg]) / seg_len : 0.0;
    raw[i] = (1.0 - f) * route[seg].position_m + f * route[(seg + 1) % n].position_m;
    const double la = route[seg].speed_limit_mps, lb = route[(seg + 1) % n].speed_limit_mps;
    lap.speed_limit_mps[i] = (la > 0.0 && lb > 0.0) ? std::min(la, lb) : std::max(la, lb);
  }
  for (std::size_t k = 0; k < n; ++k) {
    if (route[k].stop_duration_s <= 0.0) continue;
    const auto i = static_cast<std::size_t>(std::llround(cumulative[k] / lap.ds_m)) % samples;
    lap.stop_s[i] = std::max(lap.stop_s[i], route[k].stop_duration_s);
  }
  // Circular Gaussian smoothing along arc length.
  const double sigma = std::max(1e-9, c.path_smoothing_m / lap.ds_m);
  const int radius = static_cast<int>(std::ceil(3.0 * sigma));
  std::vector<double> weights(2 * radius + 1);
  double total = 0.0;
  for (int k = -radius; k <= radius; ++k) total += weights[k + radius] = std::exp(-0.5 * k * k / (sigma * sigma));
  for (double& w : weights) w /= total;
  lap.position_m.assign(samples, Eigen::Vector2d::Zero());
  const auto ns = static_cast<long>(samples);
  for (long i = 0; i < ns; ++i) {
    for (int k = -radius; k <= radius; ++k) {
      lap.position_m[i] += weights[k + radius] * raw[static_cast<std::size_t>(((i + k) % ns + ns) % ns)];
    }
  }
  lap.curvature_1pm.assign(samples, 0.0);
  for (long i = 0; i < ns; ++i) {
    const Eigen::Vector2d& a = lap.position_m[static_cast<std::size_t>((i + ns - 1) % ns)];
    const Eigen::Vector2d& b = lap.position_m[static_cast<std::size_t>(i)];
    const Eigen::Vector2d& d = lap.position_m[static_cast<std::size_t>((i + 1) % ns)];
    const Eigen::Vector2d u = b - a, v = d - b;
    const double cross = u.x() * v.y() - u.y() * v.x();
    const double turn = std::atan2(cross, u.dot(v));
    lap.curvature_1pm[i] = std::abs(turn) / std::max(1e-9, 0.5 * (u.norm() + v.norm()));
  }
  return lap;
}

// Speed per sample along `laps` laps (forward/backward pass) and the
// resulting piecewise-constant-acceleration timing, sampled on a uniform
// time grid. Returns the unsmoothed v(t_k) and the total time.
struct SpeedPlan {
  std::vector<double> v_grid;  // at k * dt
  double total_s = 0.0;
};

SpeedPlan plan_speed(const LapSamples& lap, int laps, double cruise, const TrajectoryConfig& c, bool make_grid) {
  const std::size_t n = lap.position_m.size();
  // At least 9 samples: resample_route() makes >= 8 per lap, plus the end.
  const std::size_t m_count = std::max<std::size_t>(9, n * static_cast<std::size_t>(laps) + 1);
  std::vector<double> v(m_count, 0.0);
  std::vector<double> depart(m_count, 0.0);
  for (std::size_t m = 0; m < m_count; ++m) {
    const std::size_t i = m % n;
    double limit = cruise;
    if (lap.speed_limit_mps[i] > 0.0) limit = std::min(limit, lap.speed_limit_mps[i]);
    if (lap.curvature_1pm[i] > 1e-6)
      limit = std::min(limit, std::sqrt(c.max_lateral_accel_mps2 / lap.curvature_1pm[i]));
    v[m] = limit;
    if (lap.stop_s[i] > 0.0) v[m] = 0.0;
  }
  v[0] = 0.0;
  v[m_count - 1] = 0.0;
  const double ds = lap.ds_m;
  for (std::size_t m = 1; m < m_count; ++m)
    v[m] = std::min(v[m], std::sqrt(v[m - 1] * v[m - 1] + 2.0 * c.max_accel_mps2 * ds));
  for (std::size_t m = m_count - 1; m-- > 0;)
    v[m] = std::min(v[m], std::sqrt(v[m + 1] * v[m + 1] + 2.0 * c.max_decel_mps2 * ds));

  // Event times: arrival at sample m, departure after its dwell.
  double t = c.start_dwell_s;
  depart[0] = t;
  for (std::size_t m = 1; m < m_count; ++m) {
    t += 2.0 * ds / std::max(0.02, v[m - 1] + v[m]);  // constant acceleration across the step
    if (v[m] == 0.0 && m + 1 < m_count) t += lap.stop_s[m % n];
    depart[m] = t;
  }
  SpeedPlan plan;
  plan.total_s = t + c.end_dwell_s;
  if (!make_grid) return plan;
  const auto k_count = static_cast<std::size_t>(std::ceil(plan.total_s / c.table_dt_s)) + 1;
  plan.v_grid.assign(k_count, 0.0);
  std::size_t m = 1;
  for (std::size_t k = 0; k < k_count; ++k) {
    const double tk = static_cast<double>(k) * c.table_dt_s;
    if (tk < depart[0]) continue;
    while (m < m_count) {
      const double step = 2.0 * ds / std::max(0.02, v[m - 1] + v[m]);
      const double arrive = depart[m - 1] + step;
      if (tk < arrive) {
        const double a = (v[m] - v[m - 1]) / step;
        plan.v_grid[k] = v[m - 1] + a * (tk - depart[m - 1]);
        break;
      }
      if (tk < depart[m]) break;  // dwelling at m: v = 0
      ++m;
    }
  }
  return plan;
}

}  // namespace

Status validate(const TrajectoryConfig& c) {
  if (c.laps < 0) return InvalidArgument("trajectory: laps must be >= 0");
  if (!(c.duration_s >= 0.0)) return InvalidArgument("trajectory: duration_s must be >= 0");
  if (!(c.min_cruise_speed_mps > 0.0) || !(c.max_cruise_speed_mps >= c.min_cruise_speed_mps)) {
    return InvalidArgument("trajectory: need 0 < min_cruise_speed_mps <= max_cruise_speed_mps");
  }
  if (c.cruise_speed_mps < 0.0) return InvalidArgument("trajectory: cruise_speed_mps must be >= 0");
  if (!(c.max_accel_mps2 > 0.0) || !(c.max_decel_mps2 > 0.0) || !(c.max_lateral_accel_mps2 > 0.0)) {
    return InvalidArgument("trajectory: acceleration limits must be > 0");
  }
  if (!(c.path_sample_m > 0.0) || !(c.table_dt_s > 0.0) || c.speed_smoothing_s < 0.0 || c.path_smoothing_m < 0.0) {
    return InvalidArgument("trajectory: sampling steps must be > 0 and smoothing >= 0");
  }
  if (c.start_dwell_s < 0.0 || c.end_dwell_s < 0.0) return InvalidArgument("trajectory: dwell times must be >= 0");
  return Status::Ok();
}

Result<Trajectory> Trajectory::build(const World& world, const TrajectoryConfig& c) {
  FLEETMAP_RETURN_IF_ERROR(validate(c));
  if (world.route.size() < 3) return InvalidArgument("trajectory: the world's route has fewer than 3 waypoints");
  const LapSamples lap = resample_route(world, c);

  Trajectory tr;
  tr.terrain_ = world.terrain;
  tr.control_points_ = lap.position_m;
  tr.sample_m_ = lap.ds_m;
  tr.lap_length_m_ = lap.ds_m * static_cast<double>(lap.position_m.size());
  tr.table_dt_s_ = c.table_dt_s;

  // Cruise speed: bisection on the (monotone) one-lap time.
  double cruise = c.cruise_speed_mps;
  if (cruise <= 0.0) {
    double lo = c.min_cruise_speed_mps, hi = c.max_cruise_speed_mps;
    for (int it = 0; it < 40; ++it) {
      const double mid = 0.5 * (lo + hi);
      (plan_speed(lap, 1, mid, c, false).total_s > c.lap_time_target_s ? lo : hi) = mid;
    }
    cruise = 0.5 * (lo + hi);
  }
  tr.cruise_speed_mps_ = cruise;
  tr.lap_time_s_ = plan_speed(lap, 1, cruise, c, false).total_s;

  int laps = c.laps;
  if (laps == 0) {
    laps = 1;
    if (c.duration_s > 0.0) laps = std::max(1, static_cast<int>(std::ceil(c.duration_s / tr.lap_time_s_)) + 1);
  }
  tr.laps_ = laps;
  SpeedPlan plan = plan_speed(lap, laps, cruise, c, true);

  // Gaussian smoothing of v(t): continuous acceleration. The plan starts and
  // ends at rest, so zero padding is exact.
  std::vector<double> v = plan.v_grid;
  if (c.speed_smoothing_s > 0.0) {
    const double sigma = c.speed_smoothing_s / c.table_dt_s;
    const int radius = static_cast<int>(std::ceil(4.0 * sigma));
    std::vector<double> w(2 * radius + 1);
    double total = 0.0;
    for (int k = -radius; k <= radius; ++k) total += w[k + radius] = std::exp(-0.5 * k * k / (sigma * sigma));
    for (double& x : w) x /= total;
    const auto n = static_cast<long>(v.size());
    for (long i = 0; i < n; ++i) {
      double acc = 0.0;
      for (int k = -radius; k <= radius; ++k) {
        const long j = i + k;
        if (j >= 0 && j < n) acc += w[k + radius] * plan.v_grid[static_cast<std::size_t>(j)];
      }
      v[static_cast<std::size_t>(i)] = acc;
    }
  }
  tr.v_table_mps_ = v;
  tr.s_table_m_.assign(v.size(), 0.0);
  for (std::size_t k = 1; k < v.size(); ++k) {
    tr.s_table_m_[k] = tr.s_table_m_[k - 1] + 0.5 * (v[k - 1] + v[k]) * c.table_dt_s;
  }
  const double natural = static_cast<double>(v.size() - 1) * c.table_dt_s;
  tr.duration_s_ = c.duration_s > 0.0 ? std::min(c.duration_s, natural) : natural;
  return tr;
}

double Trajectory::distance_at(double t_s) const {
  t_s = std::clamp(t_s, 0.0, static_cast<double>(s_table_m_.size() - 1) * table_dt_s_);
  const auto k = std::min(static_cast<std::size_t>(t_s / table_dt_s_), s_table_m_.size() - 2);
  const double tau = t_s - static_cast<double>(k) * table_dt_s_;
  const double a = (v_table_mps_[k + 1] - v_table_mps_[k]) / table_dt_s_;
  return s_table_m_[k] + v_table_mps_[k] * tau + 0.5 * a * tau * tau;
}

double Trajectory::path_speed_at(double t_s) const {
  t_s = std::clamp(t_s, 0.0, static_cast<double>(s_table_m_.size() - 1) * table_dt_s_);
  const auto k = std::min(static_cast<std::size_t>(t_s / table_dt_s_), s_table_m_.size() - 2);
  const double f = (t_s - static_cast<double>(k) * table_dt_s_) / table_dt_s_;
  return (1.0 - f) * v_table_mps_[k] + f * v_table_mps_[k + 1];
}

double Trajectory::distance_m() const { return distance_at(duration_s_); }

Eigen::Vector2d Trajectory::path_position(double s_m) const {
  const auto n = static_cast<long>(control_points_.size());
  const double u = s_m / sample_m_;
  const double fl = std::floor(u);
  const double t = u - fl;
  const long i = static_cast<long>(fl);
  auto P = [&](long j) -> const Eigen::Vector2d& {
    return control_points_[static_cast<std::size_t>(((j % n) + n) % n)];
  };
  const double it = 1.0 - t;
  // Uniform cubic B-spline basis (C2).
  return (it * it * it * P(i - 1) + (3 * t * t * t - 6 * t * t + 4) * P(i) +
          (-3 * t * t * t + 3 * t * t + 3 * t + 1) * P(i + 1) + t * t * t * P(i + 2)) /
         6.0;
}

Eigen::Vector2d Trajectory::path_tangent(double s_m) const {
  const auto n = static_cast<long>(control_points_.size());
  const double u = s_m / sample_m_;
  const double fl = std::floor(u);
  const double t = u - fl;
  const long i = static_cast<long>(fl);
  auto P = [&](long j) -> const Eigen::Vector2d& {
    return control_points_[static_cast<std::size_t>(((j % n) + n) % n)];
  };
  const double it = 1.0 - t;
  return (-it * it * P(i - 1) + (3 * t * t - 4 * t) * P(i) + (-3 * t * t + 2 * t + 1) * P(i + 1) + t * t * P(i + 2)) /
         (2.0 * sample_m_);
}

Eigen::Isometry3d Trajectory::T_map_base(double t_s) const {
  const double s = distance_at(t_s);
  const Eigen::Vector2d xy = path_position(s);
  const Eigen::Vector2d tangent = path_tangent(s);
  const double yaw = std::atan2(tangent.y(), tangent.x());
  const Eigen::Vector2d g = terrain_.gradient(xy.x(), xy.y());
  const Eigen::Vector3d up = Eigen::Vector3d(-g.x(), -g.y(), 1.0).normalized();
  const Eigen::Vector3d forward(std::cos(yaw), std::sin(yaw), 0.0);
  const Eigen::Vector3d x_axis = (forward - forward.dot(up) * up).normalized();
  Eigen::Matrix3d R;
  R.col(0) = x_axis;
  R.col(1) = up.cross(x_axis);
  R.col(2) = up;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = Eigen::Vector3d(xy.x(), xy.y(), terrain_.height(xy.x(), xy.y()));
  return T;
}

PoseStamped Trajectory::pose_at(double t_s) const {
  const Eigen::Isometry3d T = T_map_base(t_s);
  PoseStamped p;
  p.stamp_s = t_s;
  p.position_m = T.translation();
  p.orientation = Eigen::Quaterniond(T.linear()).normalized();
  return p;
}

FrameKinematics Trajectory::kinematics(double t_s, const Eigen::Isometry3d& T_base_frame) const {
  const double h = kDifferenceStep_s;
  const Eigen::Isometry3d Tm = T_map_base(t_s - h) * T_base_frame;
  const Eigen::Isometry3d T0 = T_map_base(t_s) * T_base_frame;
  const Eigen::Isometry3d Tp = T_map_base(t_s + h) * T_base_frame;
  FrameKinematics k;
  k.T_map_frame = T0;
  k.velocity_map_mps = (Tp.translation() - Tm.translation()) / (2.0 * h);
  k.acceleration_map_mps2 = (Tp.translation() - 2.0 * T0.translation() + Tm.translation()) / (h * h);
  const Eigen::AngleAxisd delta(Tm.linear().transpose() * Tp.linear());
  k.angular_velocity_frame_radps = delta.axis() * (delta.angle() / (2.0 * h));
  return k;
}

std::vector<PoseStamped> Trajectory::sample(double rate_hz) const {
  std::vector<PoseStamped> out;
  const auto count = static_cast<std::size_t>(std::floor(duration_s_ * rate_hz + 1e-9)) + 1;
  const std::int64_t step_ns = dataset::period_ns(rate_hz);  // stamps on an integer-ns clock
  out.reserve(count);
  for (std::size_t k = 0; k < count; ++k) {
    out.push_back(pose_at(dataset::seconds_from_ns(static_cast<std::int64_t>(k) * step_ns)));
  }
  return out;
}

}  // namespace fleetmap::sim
