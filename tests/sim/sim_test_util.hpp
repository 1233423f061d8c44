// Shared fixtures for the simulator tests: a small district (one block inside
// the loop) that builds in milliseconds, and hand-made scenes with known geometry.
#pragma once

#include <gtest/gtest.h>

#include "tools/sim/raycaster.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim::testing {

inline WorldConfig small_world_config(std::uint64_t seed = 3) {
  WorldConfig c;
  c.seed = seed;
  c.loop_blocks_x = 1;
  c.loop_blocks_y = 1;
  c.margin_blocks = 1;
  c.loop_length_m = 320.0;
  c.uniform_street_blocks = 1;
  return c;
}

inline World small_world(std::uint64_t seed = 3) {
  auto w = generate_world(small_world_config(seed));
  EXPECT_TRUE(w.ok()) << w.status();
  return std::move(w).value();
}

// A flat empty world (no terrain waves) of the given half size, with the
// primitives given: scenes with exactly known geometry.
inline World flat_world(double half_size_m, std::vector<Primitive> primitives) {
  World w;
  w.bounds.min_m = Eigen::Vector3d(-half_size_m, -half_size_m, -1.0);
  w.bounds.max_m = Eigen::Vector3d(half_size_m, half_size_m, 30.0);
  for (Primitive& p : primitives) w.add_primitive(p);
  return w;
}

inline Primitive make_box(const Eigen::Vector3d& c, const Eigen::Vector3d& half, double yaw = 0.0,
                          float reflectivity = 0.5f, SurfaceClass s = SurfaceClass::kWall) {
  Primitive p;
  p.shape = PrimitiveShape::kBox;
  p.surface = s;
  p.center_m = c;
  p.half_extent_m = half;
  p.yaw_rad = yaw;
  p.reflectivity = reflectivity;
  return p;
}

inline RayCaster build_caster(const World& w) {
  auto rc = RayCaster::build(w);
  EXPECT_TRUE(rc.ok()) << rc.status();
  return std::move(rc).value();
}

}  // namespace fleetmap::sim::testing
