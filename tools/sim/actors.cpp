#include "tools/sim/actors.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "tools/sim/random.hpp"

namespace fleetmap::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

double path_length(const std::vector<Eigen::Vector2d>& path, bool closed) {
  double len = 0.0;
  for (std::size_t k = 0; k + 1 < path.size(); ++k) len += (path[k + 1] - path[k]).norm();
  if (closed && path.size() > 2) len += (path.front() - path.back()).norm();
  return len;
}

std::vector<Primitive> car_body(Rng& rng) {
  const double length = rng.uniform(4.0, 4.9), width = rng.uniform(1.7, 1.9);
  Primitive body;
  body.shape = PrimitiveShape::kBox;
  body.surface = SurfaceClass::kMovingCar;
  body.center_m = {0.0, 0.0, 0.625};
  body.half_extent_m = {0.5 * length, 0.5 * width, 0.375};
  body.reflectivity = static_cast<float>(rng.uniform(0.15, 0.7));
  Primitive cabin = body;
  cabin.center_m = {-0.1 * length, 0.0, 1.25};
  cabin.half_extent_m = {0.27 * length, 0.46 * width, 0.25};
  cabin.reflectivity = 0.1f;
  return {body, cabin};
}

std::vector<Primitive> pedestrian_body(Rng& rng) {
  const double height = rng.uniform(1.55, 1.9);
  Primitive torso;
  torso.shape = PrimitiveShape::kCylinder;
  torso.surface = SurfaceClass::kPedestrian;
  torso.center_m = {0.0, 0.0, 0.5 * (height - 0.25)};
  torso.half_extent_m = {rng.uniform(0.18, 0.25), 0.0, 0.5 * (height - 0.25)};
  torso.half_extent_m.y() = torso.half_extent_m.x();
  torso.reflectivity = static_cast<float>(rng.uniform(0.2, 0.6));
  Primitive head;
  head.shape = PrimitiveShape::kEllipsoid;
  head.surface = SurfaceClass::kPedestrian;
  head.center_m = {0.0, 0.0, height - 0.13};
  head.half_extent_m = {0.1, 0.09, 0.13};
  head.reflectivity = 0.3f;
  return {torso, head};
}

}  // namespace

void MovingActor::pose_at(double t_s, Eigen::Vector2d& position_m, double& yaw_rad) const {
  position_m = path_m.empty() ? Eigen::Vector2d::Zero() : path_m.front();
  yaw_rad = 0.0;
  if (path_m.size() < 2) return;
  const double len = path_length(path_m, closed);
  if (len <= 0.0) return;
  // Closed paths are driven round and round; open ones back and forth.
  const double cycle = closed ? len : 2.0 * len;
  double s = std::fmod(phase_m + speed_mps * t_s, cycle);
  if (s < 0.0) s += cycle;
  bool backwards = false;
  if (!closed && s > len) {
    s = cycle - s;
    backwards = true;
  }
  const std::size_t segments = closed ? path_m.size() : path_m.size() - 1;
  for (std::size_t k = 0; k < segments; ++k) {
    const Eigen::Vector2d& a = path_m[k];
    const Eigen::Vector2d& b = path_m[(k + 1) % path_m.size()];
    const double seg = (b - a).norm();
    if (s <= seg || k + 1 == segments) {
      const double f = seg > 0.0 ? std::clamp(s / seg, 0.0, 1.0) : 0.0;
      position_m = a + (b - a) * f;
      yaw_rad = std::atan2(b.y() - a.y(), b.x() - a.x()) + (backwards ? kPi : 0.0);
      return;
    }
    s -= seg;
  }
}

std::vector<MovingActor> generate_actors(const World& world, const ActorConfig& config, std::uint64_t seed) {
  std::vector<MovingActor> actors;
  Rng rng(derive_seed(seed, 0x6163746f7273ULL));  // "actors"
  std::uint32_t next_id = std::max<std::uint32_t>(world.next_primitive_id, 1u << 30);
  if (world.route.size() < 3) return actors;

  // Cars on the loop: the lane on the far side of the loop's streets, driven
  // clockwise (right-hand traffic; the robot keeps right going counter-
  // clockwise). The lane is the route pushed inward across the centre line.
  const WorldConfig& wc = world.config;
  const double route_from_centre = 0.5 * wc.road_width_m - wc.route_offset_from_curb_m;
  const double lane_shift = route_from_centre + 0.25 * wc.road_width_m;  // inward, to the far lane's centre
  Eigen::Vector2d lo(1e18, 1e18), hi(-1e18, -1e18);
  for (const RouteWaypoint& w : world.route) {
    lo = lo.cwiseMin(w.position_m);
    hi = hi.cwiseMax(w.position_m);
  }
  const Eigen::Vector2d a = lo + Eigen::Vector2d::Constant(lane_shift);
  const Eigen::Vector2d b = hi - Eigen::Vector2d::Constant(lane_shift);
  const std::vector<Eigen::Vector2d> car_loop = {{a.x(), a.y()}, {a.x(), b.y()}, {b.x(), b.y()}, {b.x(), a.y()}};
  const double loop_len = path_length(car_loop, true);
  const int loop_cars = config.car_count / 2 + config.car_count % 2;
  const double loop_speed = rng.uniform(config.car_speed_min_mps, config.car_speed_max_mps);
  for (int k = 0; k < loop_cars; ++k) {
    MovingActor car;
    car.id = next_id++;
    car.surface = SurfaceClass::kMovingCar;
    car.body = car_body(rng);
    car.path_m = car_loop;
    car.closed = true;
    car.speed_mps = loop_speed;  // one speed: the cars keep their spacing
    car.phase_m = loop_len * (k + rng.uniform(0.1, 0.5)) / std::max(1, loop_cars);
    car.bounding_radius_m = 3.0;
    actors.push_back(std::move(car));
  }

  // Other cars back and forth along the streets just outside the loop, in
  // their right-hand lane (outer side of the outer streets).
  const int other_cars = config.car_count - loop_cars;
  for (int k = 0; k < other_cars; ++k) {
    MovingActor car;
    car.id = next_id++;
    car.surface = SurfaceClass::kMovingCar;
    car.body = car_body(rng);
    // A straight run parallel to one side of the loop, beyond the first row of
    // buildings (on the next street out when the district has one).
    const int side = static_cast<int>(rng.uniform_int(4));
    // From the route lane to the next street's centre line, then into a lane.
    const double out = world.block_pitch_m - route_from_centre + (rng.bernoulli(0.5) ? 0.25 : -0.25) * wc.road_width_m;
    Eigen::Vector2d p0, p1;
    switch (side) {
      case 0: p0 = {lo.x() - out, lo.y() - out}; p1 = {hi.x() + out, lo.y() - out}; break;
      case 1: p0 = {hi.x() + out, lo.y() - out}; p1 = {hi.x() + out, hi.y() + out}; break;
      case 2: p0 = {hi.x() + out, hi.y() + out}; p1 = {lo.x() - out, hi.y() + out}; break;
      default: p0 = {lo.x() - out, hi.y() + out}; p1 = {lo.x() - out, lo.y() - out}; break;
    }
    car.path_m = {p0, p1};
    car.closed = false;
    car.speed_mps = rng.uniform(config.car_speed_min_mps, config.car_speed_max_mps);
    car.phase_m = rng.uniform(0.0, 2.0 * (p1 - p0).norm());
    car.bounding_radius_m = 3.0;
    // Only keep it if its path is on road (the outer ring street may not exist).
    if (world.is_free_road(p0.x(), p0.y(), 0.0) && world.is_free_road(p1.x(), p1.y(), 0.0) &&
        world.is_free_road(0.5 * (p0.x() + p1.x()), 0.5 * (p0.y() + p1.y()), 0.0))
      actors.push_back(std::move(car));
  }

  // Pedestrians walk back and forth along block edges, 2 m inside the curb.
  if (!world.blocks.empty()) {
    for (int k = 0; k < config.pedestrian_count; ++k) {
      const OrientedBox2d& blk = world.blocks[rng.uniform_int(world.blocks.size())];
      const double hx = blk.half_extent_m.x() - 2.0, hy = blk.half_extent_m.y() - 2.0;
      const Eigen::Vector2d c = blk.center_m;
      Eigen::Vector2d p0, p1;
      switch (rng.uniform_int(4)) {
        case 0: p0 = c + Eigen::Vector2d(-hx, -hy); p1 = c + Eigen::Vector2d(hx, -hy); break;
        case 1: p0 = c + Eigen::Vector2d(hx, -hy); p1 = c + Eigen::Vector2d(hx, hy); break;
        case 2: p0 = c + Eigen::Vector2d(hx, hy); p1 = c + Eigen::Vector2d(-hx, hy); break;
        default: p0 = c + Eigen::Vector2d(-hx, hy); p1 = c + Eigen::Vector2d(-hx, -hy); break;
      }
      MovingActor ped;
      ped.id = next_id++;
      ped.surface = SurfaceClass::kPedestrian;
      ped.body = pedestrian_body(rng);
      // A stretch of the edge, not all of it.
      const double f0 = rng.uniform(0.0, 0.5), f1 = f0 + rng.uniform(0.2, 0.5);
      ped.path_m = {p0 + (p1 - p0) * f0, p0 + (p1 - p0) * std::min(1.0, f1)};
      ped.closed = false;
      ped.speed_mps = rng.uniform(config.pedestrian_speed_min_mps, config.pedestrian_speed_max_mps);
      ped.phase_m = rng.uniform(0.0, 2.0 * (ped.path_m[1] - ped.path_m[0]).norm());
      ped.bounding_radius_m = 0.5;
      actors.push_back(std::move(ped));
    }
  }
  return actors;
}

void actor_primitives_at(const World& world, const std::vector<MovingActor>& actors, double t_s,
                         const Eigen::Vector2d& center_m, double radius_m, std::vector<Primitive>& out) {
  out.clear();
  for (const MovingActor& actor : actors) {
    Eigen::Vector2d pos;
    double yaw;
    actor.pose_at(t_s, pos, yaw);
    if ((pos - center_m).norm() > radius_m + actor.bounding_radius_m) continue;
    append_actor_primitives(world, actor, pos, yaw, out);
  }
}

void append_actor_primitives(const World& world, const MovingActor& actor, const Eigen::Vector2d& pos, double yaw,
                             std::vector<Primitive>& out) {
  const double ground = world.ground_height(pos.x(), pos.y()) + actor.ground_offset_m;
  for (const Primitive& local : actor.body) out.push_back(place_actor_primitive(actor, local, pos, yaw, ground));
}

Primitive place_actor_primitive(const MovingActor& actor, const Primitive& local, const Eigen::Vector2d& pos,
                                double yaw, double ground_z) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  Primitive p = local;
  p.id = actor.id;
  p.center_m = {pos.x() + c * local.center_m.x() - s * local.center_m.y(),
                pos.y() + s * local.center_m.x() + c * local.center_m.y(), ground_z + local.center_m.z()};
  p.yaw_rad = local.yaw_rad + yaw;
  return p;
}

}  // namespace fleetmap::sim
