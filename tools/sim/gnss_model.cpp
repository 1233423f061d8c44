#include "tools/sim/gnss_model.hpp"

#include <algorithm>
#include <cmath>

#include "tools/dataset/stamp_ns.hpp"
#include "tools/sim/random.hpp"

namespace fleetmap::sim {

namespace {

constexpr double kPi = 3.14159265358979323846;

double wrap_angle(double a) {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a < 0.0) a += 2.0 * kPi;
  return a - kPi;
}

// Buildings as circles (centre, radius of their footprint, top above terrain):
// a coarse stand-in for an urban canyon's sky mask.
struct BuildingDisc {
  Eigen::Vector2d center_m;
  double radius_m;
  double height_m;
};

std::vector<BuildingDisc> building_discs(const World& world) {
  std::vector<BuildingDisc> out;
  for (const Primitive& p : world.primitives) {
    if (p.surface != SurfaceClass::kBuilding) continue;
    const Aabb b = primitive_bounds(p);
    const Eigen::Vector2d c(0.5 * (b.min_m.x() + b.max_m.x()), 0.5 * (b.min_m.y() + b.max_m.y()));
    const double r = 0.5 * std::hypot(b.max_m.x() - b.min_m.x(), b.max_m.y() - b.min_m.y());
    out.push_back({c, r, b.max_m.z() - world.terrain_height(c.x(), c.y())});
  }
  return out;
}

double tallest_within(const std::vector<BuildingDisc>& discs, const Eigen::Vector2d& xy, double radius) {
  double tallest = 0.0;
  for (const BuildingDisc& d : discs) {
    if ((d.center_m - xy).norm() - d.radius_m <= radius) tallest = std::max(tallest, d.height_m);
  }
  return tallest;
}

// First-order Gauss-Markov process, started in its stationary distribution.
class GaussMarkov {
 public:
  GaussMarkov(double sigma, double tau_s, double dt_s, Rng& rng)
      : phi_(tau_s > 0.0 ? std::exp(-dt_s / tau_s) : 0.0), sigma_(sigma), x_(sigma * rng.gaussian()) {}
  double value() const { return x_; }
  void step(Rng& rng) { x_ = phi_ * x_ + sigma_ * std::sqrt(1.0 - phi_ * phi_) * rng.gaussian(); }

 private:
  double phi_, sigma_, x_;
};

}  // namespace

Status validate(const GnssModelConfig& c) {
  if (!(c.rate_hz > 0.0)) return InvalidArgument("gnss: rate_hz must be > 0");
  if (!c.steady_bias_enu_m.allFinite() || !std::isfinite(c.heading_offset_rad)) {
    return InvalidArgument("gnss: biases must be finite");
  }
  for (double v : {c.gauss_markov_std_m, c.gauss_markov_tau_s, c.vertical_gauss_markov_std_m, c.white_noise_std_m,
                   c.vertical_white_noise_std_m, c.heading_gauss_markov_std_rad, c.heading_gauss_markov_tau_s,
                   c.heading_white_noise_std_rad, c.multipath_rate_hz, c.outage_interval_s, c.clear_start_s}) {
    if (!(v >= 0.0) || !std::isfinite(v)) return InvalidArgument("gnss: noise parameters must be finite and >= 0");
  }
  if (c.multipath_jump_min_m > c.multipath_jump_max_m || c.multipath_duration_min_s > c.multipath_duration_max_s ||
      c.outage_duration_min_s > c.outage_duration_max_s || c.outage_duration_min_s < 0.0) {
    return InvalidArgument("gnss: min/max ranges are inverted");
  }
  if (!(c.reported_std_m > 0.0) || !(c.reported_heading_std_rad > 0.0)) {
    return InvalidArgument("gnss: reported standard deviations must be > 0");
  }
  return Status::Ok();
}

std::map<std::string, double> gnss_noise_parameters(const GnssModelConfig& c) {
  return {{"steady_bias_east_m", c.steady_bias_enu_m.x()},
          {"steady_bias_north_m", c.steady_bias_enu_m.y()},
          {"steady_bias_up_m", c.steady_bias_enu_m.z()},
          {"heading_offset_rad", c.heading_offset_rad},
          {"gauss_markov_std_m", c.gauss_markov_std_m},
          {"gauss_markov_tau_s", c.gauss_markov_tau_s},
          {"vertical_gauss_markov_std_m", c.vertical_gauss_markov_std_m},
          {"white_noise_std_m", c.white_noise_std_m},
          {"vertical_white_noise_std_m", c.vertical_white_noise_std_m},
          {"heading_gauss_markov_std_rad", c.heading_gauss_markov_std_rad},
          {"heading_gauss_markov_tau_s", c.heading_gauss_markov_tau_s},
          {"heading_white_noise_std_rad", c.heading_white_noise_std_rad},
          {"multipath_building_height_m", c.multipath_building_height_m},
          {"multipath_radius_m", c.multipath_radius_m},
          {"multipath_rate_hz", c.multipath_rate_hz},
          {"multipath_jump_min_m", c.multipath_jump_min_m},
          {"multipath_jump_max_m", c.multipath_jump_max_m},
          {"outage_interval_s", c.outage_interval_s},
          {"outage_duration_min_s", c.outage_duration_min_s},
          {"outage_duration_max_s", c.outage_duration_max_s},
          {"reported_std_m", c.reported_std_m},
          {"reported_heading_std_rad", c.reported_heading_std_rad}};
}

double tallest_building_within(const World& world, const Eigen::Vector2d& xy_m, double radius_m) {
  return tallest_within(building_discs(world), xy_m, radius_m);
}

GnssSimulation simulate_gnss(const Trajectory& trajectory, const World& world, const MapFrame& frame,
                             const GnssModelConfig& c, std::uint64_t seed) {
  // Separate streams so that, e.g., changing the outage schedule does not
  // reshuffle the noise.
  Rng noise(derive_seed(seed, 0x474e5353 /* "GNSS" */));
  Rng events(derive_seed(seed, 0x4f555447 /* "OUTG" */));
  const double dt = 1.0 / c.rate_hz;
  const double duration = trajectory.duration_s();
  GnssSimulation out;

  if (c.outage_interval_s > 0.0) {
    double t = c.clear_start_s + c.outage_interval_s * events.uniform(0.3, 1.0);
    while (t < duration) {
      const double length = events.uniform(c.outage_duration_min_s, c.outage_duration_max_s);
      out.outages_s.emplace_back(t, t + length);
      t += length + c.outage_interval_s * events.uniform(0.7, 1.3);
    }
  }

  const std::vector<BuildingDisc> discs = building_discs(world);
  GaussMarkov gm_e(c.gauss_markov_std_m, c.gauss_markov_tau_s, dt, noise);
  GaussMarkov gm_n(c.gauss_markov_std_m, c.gauss_markov_tau_s, dt, noise);
  GaussMarkov gm_u(c.vertical_gauss_markov_std_m, c.gauss_markov_tau_s, dt, noise);
  GaussMarkov gm_h(c.heading_gauss_markov_std_rad, c.heading_gauss_markov_tau_s, dt, noise);
  double multipath_until = -1.0;
  Eigen::Vector3d multipath_offset = Eigen::Vector3d::Zero();
  std::size_t outage = 0;

  const auto count = static_cast<std::size_t>(std::floor(duration * c.rate_hz + 1e-9)) + 1;
  const std::int64_t step_ns = dataset::period_ns(c.rate_hz);  // stamps on an integer-ns clock
  for (std::size_t k = 0; k < count; ++k) {
    const double t = dataset::seconds_from_ns(static_cast<std::int64_t>(k) * step_ns);
    // Every process advances every epoch, fix or not, so outages do not
    // shift the noise of later fixes.
    const Eigen::Vector3d white(c.white_noise_std_m * noise.gaussian(), c.white_noise_std_m * noise.gaussian(),
                                c.vertical_white_noise_std_m * noise.gaussian());
    const double heading_white = c.heading_white_noise_std_rad * noise.gaussian();
    const Eigen::Isometry3d T = trajectory.T_map_base(t);
    const Eigen::Vector2d xy = T.translation().head<2>();
    const bool exposed =
        t >= c.clear_start_s && tallest_within(discs, xy, c.multipath_radius_m) >= c.multipath_building_height_m;
    const double u_start = events.uniform();
    const double u_len = events.uniform(), u_dir = events.uniform(), u_mag = events.uniform();
    if (t >= multipath_until) multipath_offset.setZero();
    if (exposed && t >= multipath_until && u_start < c.multipath_rate_hz * dt) {
      multipath_until =
          t + c.multipath_duration_min_s + u_len * (c.multipath_duration_max_s - c.multipath_duration_min_s);
      const double angle = 2.0 * kPi * u_dir;
      const double mag = c.multipath_jump_min_m + u_mag * (c.multipath_jump_max_m - c.multipath_jump_min_m);
      multipath_offset = Eigen::Vector3d(mag * std::cos(angle), mag * std::sin(angle), 0.5 * mag);
    }
    const bool multipath = t < multipath_until;

    while (outage < out.outages_s.size() && t >= out.outages_s[outage].second) ++outage;
    const bool in_outage = outage < out.outages_s.size() && t >= out.outages_s[outage].first;
    if (!in_outage) {
      const double scale = exposed ? 1.5 : 1.0;  // fewer satellites, worse geometry
      const Eigen::Vector3d error = c.steady_bias_enu_m + Eigen::Vector3d(gm_e.value(), gm_n.value(), gm_u.value()) +
                                    scale * white + (multipath ? multipath_offset : Eigen::Vector3d::Zero());
      const Eigen::Vector3d x_axis = T.linear().col(0);
      const double true_yaw = std::atan2(x_axis.y(), x_axis.x());
      const double heading_error = c.heading_offset_rad + gm_h.value() + scale * heading_white;
      const Wgs84 geo = frame.to_wgs84(T.translation() + error);
      GnssFix fix;
      fix.stamp_s = t;
      fix.lat_deg = geo.lat_deg;
      fix.lon_deg = geo.lon_deg;
      fix.alt_m = geo.alt_m;
      fix.heading_rad = wrap_angle(true_yaw + heading_error);
      fix.heading_valid = true;
      const double report = exposed ? c.reported_std_factor_near_buildings : 1.0;
      fix.position_std_m = c.reported_std_m * report;
      fix.heading_std_rad = c.reported_heading_std_rad * report;
      out.fixes.push_back(fix);
      out.errors.push_back({t, error, heading_error, multipath, exposed});
    }
    gm_e.step(noise);
    gm_n.step(noise);
    gm_u.step(noise);
    gm_h.step(noise);
  }
  return out;
}

}  // namespace fleetmap::sim
