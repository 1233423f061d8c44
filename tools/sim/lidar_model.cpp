#include "tools/sim/lidar_model.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <nlohmann/json.hpp>

#include "tools/sim/random.hpp"

namespace fleetmap::sim {
namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
// Nearby actors are few; their primitives at one instant live on the stack.
constexpr std::size_t kMaxActorPrimitives = 96;

// Noise streams of one ray: distinct counters under the same seed.
enum NoiseStream : std::uint64_t { kRangeNoise = 0, kDetection = 1, kDropout = 2, kIntensityNoise = 3 };
std::uint64_t noise_counter(std::uint64_t ray_key, NoiseStream stream) { return ray_key * 8 + stream; }

}  // namespace

LidarConfig make_uniform_lidar(const std::string& model, int beams, double elevation_min_deg, double elevation_max_deg,
                               int columns_per_sweep, double rotation_rate_hz, double max_range_m,
                               double range_noise_std_m) {
  LidarConfig c;
  c.model = model;
  c.beam_elevations_deg.clear();
  for (int k = 0; k < beams; ++k) {
    c.beam_elevations_deg.push_back(
        beams == 1 ? elevation_min_deg : elevation_min_deg + (elevation_max_deg - elevation_min_deg) * k / (beams - 1));
  }
  c.columns_per_sweep = columns_per_sweep;
  c.rotation_rate_hz = rotation_rate_hz;
  c.max_range_m = max_range_m;
  c.range_noise_std_m = range_noise_std_m;
  return c;
}

LidarConfig vlp16_config() { return make_uniform_lidar("VLP-16", 16, -15.0, 15.0, 1800, 10.0, 100.0, 0.02); }

LidarConfig survey_lidar_config() {
  LidarConfig c = make_uniform_lidar("survey-32", 32, -25.0, 15.0, 1800, 10.0, 120.0, 0.01);
  c.laser_firing_interval_s = 1.152e-6;
  c.dropout_probability = 0.005;
  return c;
}

Status validate(const LidarConfig& c) {
  if (c.beam_elevations_deg.empty()) return InvalidArgument("lidar config: beam_elevations_deg is empty");
  if (c.beam_elevations_deg.size() > 65535) return InvalidArgument("lidar config: too many beams (ring is 16-bit)");
  for (std::size_t k = 0; k < c.beam_elevations_deg.size(); ++k) {
    const double e = c.beam_elevations_deg[k];
    if (!std::isfinite(e) || std::abs(e) >= 90.0)
      return InvalidArgument("lidar config: beam_elevations_deg[" + std::to_string(k) + "] must be in (-90, 90)");
    if (k > 0 && e <= c.beam_elevations_deg[k - 1])
      return InvalidArgument("lidar config: beam_elevations_deg must be strictly ascending (ring 0 lowest)");
  }
  if (c.columns_per_sweep < 1 || c.columns_per_sweep > 100000)
    return InvalidArgument("lidar config: columns_per_sweep must be in [1, 100000]");
  if (!(c.rotation_rate_hz > 0.0 && c.rotation_rate_hz <= 100.0))
    return InvalidArgument("lidar config: rotation_rate_hz must be in (0, 100]");
  if (!std::isfinite(c.start_azimuth_deg)) return InvalidArgument("lidar config: start_azimuth_deg must be finite");
  if (!(c.laser_firing_interval_s >= 0.0) ||
      c.laser_firing_interval_s * static_cast<double>(c.beam_elevations_deg.size()) * c.columns_per_sweep >
          1.0 / c.rotation_rate_hz)
    return InvalidArgument("lidar config: laser_firing_interval_s must be >= 0 and fit the sweep");
  if (!(c.min_range_m >= 0.0 && c.max_range_m > c.min_range_m && std::isfinite(c.max_range_m)))
    return InvalidArgument("lidar config: need 0 <= min_range_m < max_range_m (finite)");
  if (!(c.range_noise_std_m >= 0.0 && c.range_noise_std_m < 10.0))
    return InvalidArgument("lidar config: range_noise_std_m must be in [0, 10)");
  if (!(c.dropout_probability >= 0.0 && c.dropout_probability <= 1.0))
    return InvalidArgument("lidar config: dropout_probability must be in [0, 1]");
  if (!(c.detection_reflectivity_at_max_range >= 0.0 && c.detection_reflectivity_at_max_range <= 10.0))
    return InvalidArgument("lidar config: detection_reflectivity_at_max_range must be in [0, 10]");
  if (!(c.detection_softness > 0.0 && c.detection_softness < 10.0))
    return InvalidArgument("lidar config: detection_softness must be in (0, 10)");
  if (!(c.intensity_noise_fraction >= 0.0 && c.intensity_noise_fraction < 1.0))
    return InvalidArgument("lidar config: intensity_noise_fraction must be in [0, 1)");
  return Status::Ok();
}

nlohmann::json lidar_config_to_json(const LidarConfig& c) {
  return nlohmann::json{{"model", c.model},
                        {"beam_elevations_deg", c.beam_elevations_deg},
                        {"columns_per_sweep", c.columns_per_sweep},
                        {"rotation_rate_hz", c.rotation_rate_hz},
                        {"clockwise", c.clockwise},
                        {"start_azimuth_deg", c.start_azimuth_deg},
                        {"laser_firing_interval_s", c.laser_firing_interval_s},
                        {"min_range_m", c.min_range_m},
                        {"max_range_m", c.max_range_m},
                        {"range_noise_std_m", c.range_noise_std_m},
                        {"dropout_probability", c.dropout_probability},
                        {"detection_reflectivity_at_max_range", c.detection_reflectivity_at_max_range},
                        {"detection_softness", c.detection_softness},
                        {"intensity_noise_fraction", c.intensity_noise_fraction}};
}

Result<LidarConfig> lidar_config_from_json(const nlohmann::json& j) {
  if (!j.is_object()) return InvalidArgument("lidar config: expected a JSON object");
  LidarConfig c;
  try {
    // Every field is optional except the beams; unknown fields are an error
    // (a typo would otherwise silently fall back to a default).
    static const char* const kKnown[] = {"model",
                                         "beam_elevations_deg",
                                         "columns_per_sweep",
                                         "rotation_rate_hz",
                                         "clockwise",
                                         "start_azimuth_deg",
                                         "laser_firing_interval_s",
                                         "min_range_m",
                                         "max_range_m",
                                         "range_noise_std_m",
                                         "dropout_probability",
                                         "detection_reflectivity_at_max_range",
                                         "detection_softness",
                                         "intensity_noise_fraction"};
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (std::find_if(std::begin(kKnown), std::end(kKnown), [&](const char* k) { return it.key() == k; }) ==
          std::end(kKnown))
        return InvalidArgument("lidar config: unknown field '" + it.key() + "'");
    }
    if (!j.contains("beam_elevations_deg")) return InvalidArgument("lidar config: missing beam_elevations_deg");
    c.beam_elevations_deg = j.at("beam_elevations_deg").get<std::vector<double>>();
    if (j.contains("model")) c.model = j.at("model").get<std::string>();
    if (j.contains("columns_per_sweep")) c.columns_per_sweep = j.at("columns_per_sweep").get<int>();
    if (j.contains("rotation_rate_hz")) c.rotation_rate_hz = j.at("rotation_rate_hz").get<double>();
    if (j.contains("clockwise")) c.clockwise = j.at("clockwise").get<bool>();
    if (j.contains("start_azimuth_deg")) c.start_azimuth_deg = j.at("start_azimuth_deg").get<double>();
    if (j.contains("laser_firing_interval_s"))
      c.laser_firing_interval_s = j.at("laser_firing_interval_s").get<double>();
    if (j.contains("min_range_m")) c.min_range_m = j.at("min_range_m").get<double>();
    if (j.contains("max_range_m")) c.max_range_m = j.at("max_range_m").get<double>();
    if (j.contains("range_noise_std_m")) c.range_noise_std_m = j.at("range_noise_std_m").get<double>();
    if (j.contains("dropout_probability")) c.dropout_probability = j.at("dropout_probability").get<double>();
    if (j.contains("detection_reflectivity_at_max_range"))
      c.detection_reflectivity_at_max_range = j.at("detection_reflectivity_at_max_range").get<double>();
    if (j.contains("detection_softness")) c.detection_softness = j.at("detection_softness").get<double>();
    if (j.contains("intensity_noise_fraction"))
      c.intensity_noise_fraction = j.at("intensity_noise_fraction").get<double>();
  } catch (const nlohmann::json::exception& e) {
    return InvalidArgument(std::string("lidar config: ") + e.what());
  }
  FLEETMAP_RETURN_IF_ERROR(validate(c));
  return c;
}

namespace {
double column_azimuth_deg(const LidarConfig& c, int column) {
  const double step = 360.0 / c.columns_per_sweep;
  return c.start_azimuth_deg + (c.clockwise ? -step : step) * column;
}
}  // namespace

Eigen::Vector3d beam_direction(const LidarConfig& c, int ring, int column) {
  const double el = c.beam_elevations_deg[static_cast<std::size_t>(ring)] * kDegToRad;
  const double az = column_azimuth_deg(c, column) * kDegToRad;
  return {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
}

double firing_offset_s(const LidarConfig& c, int ring, int column) {
  return static_cast<double>(column) / (c.columns_per_sweep * c.rotation_rate_hz) + ring * c.laser_firing_interval_s;
}

bool measure_return(const LidarConfig& c, const RayHit& hit, std::uint64_t seed, std::uint64_t ray_key, double& range_m,
                    float& intensity) {
  if (!hit.hit) return false;
  const double r_true = hit.range_m;
  // Lidar equation for a Lambertian target: P ~ rho cos(theta) / R^2. The
  // threshold is the power of a `detection_reflectivity_at_max_range` target
  // at max range; a logistic in log-power softens the edge.
  const double reflectivity = static_cast<double>(hit.reflectivity);
  const double power = reflectivity * hit.cos_incidence / std::max(r_true * r_true, 1e-6);
  const double threshold = c.detection_reflectivity_at_max_range / (c.max_range_m * c.max_range_m);
  if (threshold > 0.0) {
    if (power <= 0.0) return false;
    const double x = std::log(power / threshold) / c.detection_softness;
    const double p_detect = 1.0 / (1.0 + std::exp(-x));
    if (hash_uniform01(seed, noise_counter(ray_key, kDetection)) >= p_detect) return false;
  }
  if (c.dropout_probability > 0.0 && hash_uniform01(seed, noise_counter(ray_key, kDropout)) < c.dropout_probability)
    return false;
  const double r = r_true + c.range_noise_std_m * hash_gaussian(seed, noise_counter(ray_key, kRangeNoise));
  if (r < c.min_range_m || r > c.max_range_m) return false;
  range_m = r;
  const double i = 255.0 * reflectivity * hit.cos_incidence *
                   (1.0 + c.intensity_noise_fraction * hash_gaussian(seed, noise_counter(ray_key, kIntensityNoise)));
  intensity = static_cast<float>(std::clamp(i, 0.0, 255.0));
  return true;
}

LidarSimulator::LidarSimulator(LidarConfig config, int pose_samples)
    : config_(std::move(config)), pose_samples_(std::max(1, pose_samples)) {
  assert(validate(config_).ok());
  for (double e : config_.beam_elevations_deg) {
    cos_elevation_.push_back(std::cos(e * kDegToRad));
    sin_elevation_.push_back(std::sin(e * kDegToRad));
  }
  for (int col = 0; col < config_.columns_per_sweep; ++col) {
    const double az = column_azimuth_deg(config_, col) * kDegToRad;
    cos_azimuth_.push_back(std::cos(az));
    sin_azimuth_.push_back(std::sin(az));
  }
  for (double e : config_.beam_elevations_deg)
    max_tan_elevation_ = std::max(max_tan_elevation_, std::tan(std::abs(e) * kDegToRad));
  results_.resize(config_.rays_per_sweep());
  pose_knots_.resize(static_cast<std::size_t>(pose_samples_) + 1);
}

SweepStats LidarSimulator::simulate(const RayCaster& scene, const World* world, const std::vector<MovingActor>* actors,
                                    const LidarPoseFunction& T_map_lidar, double stamp_s, std::uint64_t noise_seed,
                                    LidarScan& out) {
  const LidarConfig& c = config_;
  const double period = c.sweep_period_s();
  const int rings = static_cast<int>(c.beam_elevations_deg.size());
  const int columns = c.columns_per_sweep;
  // Pose knots, serially: the caller's function need not be thread-safe.
  for (int k = 0; k <= pose_samples_; ++k)
    pose_knots_[static_cast<std::size_t>(k)] = T_map_lidar(stamp_s + period * k / pose_samples_);

  // Actors that can come within range during this sweep.
  near_actors_.clear();
  const bool with_actors = world != nullptr && actors != nullptr && !actors->empty();
  if (with_actors) {
    const Eigen::Vector2d sensor_xy = pose_knots_[static_cast<std::size_t>(pose_samples_ / 2)].translation().head<2>();
    for (std::uint32_t k = 0; k < actors->size(); ++k) {
      const MovingActor& a = (*actors)[k];
      Eigen::Vector2d pos;
      double yaw;
      a.pose_at(stamp_s + 0.5 * period, pos, yaw);
      const double reach = c.max_range_m + a.bounding_radius_m + a.speed_mps * period;
      if ((pos - sensor_xy).norm() <= reach)
        near_actors_.push_back({k, world->ground_height(pos.x(), pos.y()) + a.ground_offset_m});
    }
  }

  // The scene's own draws (foliage depth, glass) on a stream apart from the sensor's noise.
  const std::uint64_t material_seed = derive_seed(noise_seed, 0x6d6174ULL);  // "mat"
  tbb::parallel_for(tbb::blocked_range<int>(0, columns, 16), [&](const tbb::blocked_range<int>& range) {
    std::array<Primitive, kMaxActorPrimitives> actor_prims;
    for (int col = range.begin(); col != range.end(); ++col) {
      const double t_col = static_cast<double>(col) / (columns * c.rotation_rate_hz);
      // Interpolate the pose between knots (lerp + slerp).
      const double f = std::clamp(t_col / period * pose_samples_, 0.0, static_cast<double>(pose_samples_));
      const int k0 = std::min(static_cast<int>(f), pose_samples_ - 1);
      const double a = f - k0;
      const Eigen::Isometry3d& P0 = pose_knots_[static_cast<std::size_t>(k0)];
      const Eigen::Isometry3d& P1 = pose_knots_[static_cast<std::size_t>(k0) + 1];
      const Eigen::Quaterniond q0(P0.linear()), q1(P1.linear());
      const Eigen::Matrix3d R = q0.slerp(a, q1).toRotationMatrix();
      const Eigen::Vector3d p_col = P0.translation() + a * (P1.translation() - P0.translation());
      const Eigen::Vector3d v = (P1.translation() - P0.translation()) * (pose_samples_ / period);

      // Moving actors where they are at this column's time, kept only when
      // their bounding circle meets this column's vertical half-plane (the
      // rays of one column share its azimuth), so each ray tests one or two.
      std::size_t n_actor = 0;
      if (with_actors) {
        const Eigen::Vector3d az_dir = R * Eigen::Vector3d(cos_azimuth_[static_cast<std::size_t>(col)],
                                                           sin_azimuth_[static_cast<std::size_t>(col)], 0.0);
        const Eigen::Vector2d u = az_dir.head<2>().normalized();
        // A tilted sensor's column is not a vertical plane: its rays stray
        // sideways by up to range * tan(elevation) * sin(tilt).
        const double tilt_sin = std::sqrt(std::max(0.0, 1.0 - R(2, 2) * R(2, 2)));
        const double tilt_margin = 0.1 + c.max_range_m * max_tan_elevation_ * tilt_sin;
        for (const NearActor& near : near_actors_) {
          const MovingActor& actor = (*actors)[near.index];
          if (n_actor + actor.body.size() > kMaxActorPrimitives) break;
          Eigen::Vector2d pos;
          double yaw;
          actor.pose_at(stamp_s + t_col, pos, yaw);
          const Eigen::Vector2d rel = pos - p_col.head<2>();
          const double along = rel.dot(u);
          const double across = std::abs(rel.x() * u.y() - rel.y() * u.x());
          const double r = actor.bounding_radius_m + tilt_margin;
          if (along < -r || across > r) continue;
          for (const Primitive& local : actor.body)
            actor_prims[n_actor++] = place_actor_primitive(actor, local, pos, yaw, near.ground_z);
        }
      }

      for (int ring = 0; ring < rings; ++ring) {
        const auto ri = static_cast<std::size_t>(ring);
        const auto ci = static_cast<std::size_t>(col);
        const std::size_t idx = ci * static_cast<std::size_t>(rings) + ri;
        RayResult& res = results_[idx];
        res.valid = false;
        res.on_actor = false;
        const double dt_laser = ring * c.laser_firing_interval_s;
        const Eigen::Vector3d dir_l(cos_elevation_[ri] * cos_azimuth_[ci], cos_elevation_[ri] * sin_azimuth_[ci],
                                    sin_elevation_[ri]);
        const Eigen::Vector3d origin = p_col + v * dt_laser;
        const Eigen::Vector3d dir_m = R * dir_l;
        const RayHit hit = scene.cast(origin, dir_m, c.max_range_m + 5.0 * c.range_noise_std_m,
                                      ray_context(material_seed, idx, stamp_s + t_col + dt_laser),
                                      n_actor ? actor_prims.data() : nullptr, n_actor);
        double range_m;
        float intensity;
        if (!measure_return(c, hit, noise_seed, idx, range_m, intensity)) continue;
        res.valid = true;
        res.on_actor = hit.surface == SurfaceClass::kMovingCar || hit.surface == SurfaceClass::kPedestrian;
        const Eigen::Vector3d p = dir_l * range_m;
        res.point.x_m = static_cast<float>(p.x());
        res.point.y_m = static_cast<float>(p.y());
        res.point.z_m = static_cast<float>(p.z());
        res.point.intensity = intensity;
        res.point.ring = static_cast<std::uint16_t>(ring);
        res.point.time_offset_s = static_cast<float>(t_col + dt_laser);
      }
    }
  });

  SweepStats stats;
  stats.rays = results_.size();
  out.stamp_s = stamp_s;
  out.points.clear();
  out.points.reserve(results_.size());
  for (const RayResult& r : results_) {
    if (!r.valid) continue;
    out.points.push_back(r.point);
    if (r.on_actor) ++stats.actor_returns;
  }
  stats.returns = out.points.size();
  return stats;
}

LidarScan simulate_sweep(const RayCaster& scene, const LidarConfig& config, const LidarPoseFunction& T_map_lidar,
                         double stamp_s, std::uint64_t noise_seed, const World* world,
                         const std::vector<MovingActor>* actors) {
  LidarSimulator sim(config);
  LidarScan scan;
  sim.simulate(scene, world, actors, T_map_lidar, stamp_s, noise_seed, scan);
  return scan;
}

}  // namespace fleetmap::sim
