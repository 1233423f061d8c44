// Moving actors: cars on the roads and pedestrians on the sidewalks.
//
// Each actor is a few primitives in its own body frame (x forward, z up,
// origin on the ground) moving along a polyline it drives back and forth
// (ping-pong), or round if closed, at a constant speed from a seeded phase. Actors exist only
// while the run's scans are taken: they are never in World::primitives, so the
// survey (prior map) never sees them.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "tools/sim/world.hpp"

namespace fleetmap::sim {

struct MovingActor {
  std::uint32_t id = 0;                  // unique, not clashing with world primitive ids
  SurfaceClass surface = SurfaceClass::kMovingCar;
  std::vector<Primitive> body;           // in the actor frame; yaw relative to heading
  std::vector<Eigen::Vector2d> path_m;   // >= 2 points, map frame
  bool closed = false;                   // closed: driven round; open: back and forth
  double speed_mps = 1.0;
  double phase_m = 0.0;                  // arc length along the ping-pong cycle at t = 0
  double ground_offset_m = 0.0;          // z of the actor frame above World::ground_height
  double bounding_radius_m = 1.0;        // of the body around the actor origin

  // Position (x, y) and heading (ENU yaw) at time t (seconds since the run's start).
  void pose_at(double t_s, Eigen::Vector2d& position_m, double& yaw_rad) const;
};

struct ActorConfig {
  int car_count = 12;
  int pedestrian_count = 30;
  double car_speed_min_mps = 4.0;
  double car_speed_max_mps = 11.0;
  double pedestrian_speed_min_mps = 0.9;
  double pedestrian_speed_max_mps = 1.6;
};

// Places actors in `world`: cars on the loop's streets in the lane away from
// the route (so they pass the robot without collision) and on other streets,
// pedestrians on sidewalks. Deterministic in `seed`.
std::vector<MovingActor> generate_actors(const World& world, const ActorConfig& config, std::uint64_t seed);

// The actors' primitives at one instant, in the map frame. Reuses `out`'s
// capacity (no allocation once warmed up). Only actors whose bounding circle
// comes within `radius_m` of `center_m` are emitted (pass +inf for all).
void actor_primitives_at(const World& world, const std::vector<MovingActor>& actors, double t_s,
                         const Eigen::Vector2d& center_m, double radius_m, std::vector<Primitive>& out);

// Appends one actor's primitives at a given pose (ids = the actor's id).
void append_actor_primitives(const World& world, const MovingActor& actor, const Eigen::Vector2d& position_m,
                             double yaw_rad, std::vector<Primitive>& out);
// One body primitive of `actor` placed at (position, yaw) on ground height ground_z.
Primitive place_actor_primitive(const MovingActor& actor, const Primitive& local, const Eigen::Vector2d& position_m,
                                double yaw_rad, double ground_z);

}  // namespace fleetmap::sim
