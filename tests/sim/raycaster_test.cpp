#include "tools/sim/raycaster.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/sim/sim_test_util.hpp"
#include "tools/sim/random.hpp"

namespace fleetmap::sim {
namespace {

using testing::build_caster;
using testing::flat_world;
using testing::make_box;
using testing::small_world;

TEST(SimRayCaster, AnalyticShapesHitWhereExpected) {
  double t;
  Eigen::Vector3d n;
  // Axis-aligned box face at x = 9.
  const Primitive box = make_box({10, 0, 0}, {1, 2, 3});
  ASSERT_TRUE(intersect_primitive(box, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), 0.0, 100.0, t, n));
  EXPECT_NEAR(t, 9.0, 1e-12);
  EXPECT_NEAR((n - Eigen::Vector3d(-1, 0, 0)).norm(), 0.0, 1e-12);
  // Yawed 45 deg: the ray meets the corner edge at 10 - sqrt(2).
  const Primitive diamond = make_box({10, 0, 0}, {1, 1, 3}, M_PI / 4);
  ASSERT_TRUE(intersect_primitive(diamond, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), 0.0, 100.0, t, n));
  EXPECT_NEAR(t, 10.0 - std::sqrt(2.0), 1e-9);
  // Out of range and behind.
  EXPECT_FALSE(intersect_primitive(box, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), 0.0, 8.0, t, n));
  EXPECT_FALSE(intersect_primitive(box, Eigen::Vector3d::Zero(), -Eigen::Vector3d::UnitX(), 0.0, 100.0, t, n));
  // From inside: invisible.
  EXPECT_FALSE(intersect_primitive(box, Eigen::Vector3d(10, 0, 0), Eigen::Vector3d::UnitX(), 0.0, 100.0, t, n));

  Primitive cyl;
  cyl.shape = PrimitiveShape::kCylinder;
  cyl.center_m = {0, 5, 1};
  cyl.half_extent_m = {0.5, 0.5, 1};
  ASSERT_TRUE(intersect_primitive(cyl, Eigen::Vector3d(0, 0, 1), Eigen::Vector3d::UnitY(), 0.0, 100.0, t, n));
  EXPECT_NEAR(t, 4.5, 1e-12);
  EXPECT_NEAR(n.y(), -1.0, 1e-12);
  // Down onto the top cap.
  ASSERT_TRUE(intersect_primitive(cyl, Eigen::Vector3d(0.2, 5, 10), -Eigen::Vector3d::UnitZ(), 0.0, 100.0, t, n));
  EXPECT_NEAR(t, 8.0, 1e-12);
  EXPECT_NEAR(n.z(), 1.0, 1e-12);
  // Passing over it.
  EXPECT_FALSE(intersect_primitive(cyl, Eigen::Vector3d(0, 0, 2.5), Eigen::Vector3d::UnitY(), 0.0, 100.0, t, n));

  Primitive ell;
  ell.shape = PrimitiveShape::kEllipsoid;
  ell.center_m = {0, 0, 5};
  ell.half_extent_m = {2, 1, 0.5};
  ASSERT_TRUE(intersect_primitive(ell, Eigen::Vector3d(-10, 0, 5), Eigen::Vector3d::UnitX(), 0.0, 100.0, t, n));
  EXPECT_NEAR(t, 8.0, 1e-12);
  ASSERT_TRUE(intersect_primitive(ell, Eigen::Vector3d(0, 0, 0), Eigen::Vector3d::UnitZ(), 0.0, 100.0, t, n));
  EXPECT_NEAR(t, 4.5, 1e-12);
  ell.yaw_rad = M_PI / 2;  // long axis now along y
  ASSERT_TRUE(intersect_primitive(ell, Eigen::Vector3d(0, -10, 5), Eigen::Vector3d::UnitY(), 0.0, 100.0, t, n));
  EXPECT_NEAR(t, 8.0, 1e-9);
}

TEST(SimRayCaster, GridAgreesWithBruteForceOnRandomRays) {
  const World world = small_world(11);
  const RayCaster rc = build_caster(world);
  EXPECT_GT(rc.primitive_count(), 200u);
  Rng rng(99);
  int hits = 0, terrain_hits = 0;
  for (int k = 0; k < 1500; ++k) {
    // Origins near street level along the route and some from above; all directions.
    const Eigen::Vector2d xy = world.route[rng.uniform_int(world.route.size())].position_m +
                               Eigen::Vector2d(rng.uniform(-3, 3), rng.uniform(-3, 3));
    const double z = world.ground_height(xy.x(), xy.y()) + (k % 5 == 0 ? rng.uniform(5, 40) : rng.uniform(0.3, 3.0));
    const Eigen::Vector3d o(xy.x(), xy.y(), z);
    Eigen::Vector3d d(rng.gaussian(), rng.gaussian(), 0.4 * rng.gaussian());
    if (k % 7 == 0) d = Eigen::Vector3d(rng.gaussian(), 0.0, -0.05);  // axis-parallel in y
    d.normalize();
    const RayContext ray = ray_context(17, static_cast<std::uint64_t>(k), 0.1 * k);
    const RayHit fast = rc.cast(o, d, 120.0, ray);
    const RayHit slow = rc.cast_brute_force(o, d, 120.0, ray);
    ASSERT_EQ(fast.hit, slow.hit) << "ray " << k << " o=" << o.transpose() << " d=" << d.transpose();
    if (!fast.hit) continue;
    ++hits;
    terrain_hits += fast.primitive_id == kTerrainId;
    ASSERT_NEAR(fast.range_m, slow.range_m, 1e-9) << "ray " << k;
    // Ties (coplanar faces) may name either primitive; the hit point is the same.
    ASSERT_NEAR((fast.point_m - slow.point_m).norm(), 0.0, 1e-8);
    ASSERT_GE(fast.cos_incidence, 0.0);
    ASSERT_LE(fast.cos_incidence, 1.0);
    ASSERT_LE(fast.normal.dot(d), 1e-12);  // faces the ray
  }
  EXPECT_GT(hits, 1000);
  EXPECT_GT(terrain_hits, 50);
}

TEST(SimRayCaster, TerrainHitsLieOnTheSurfaceAndNearTheAnalyticTerrain) {
  World w = flat_world(100.0, {});
  w.terrain.waves.push_back({2 * M_PI / 50.0, 0.0, 0.3, 0.05});
  w.terrain.waves.push_back({0.0, 2 * M_PI / 70.0, 1.1, 0.04});
  const RayCaster rc = build_caster(w);
  Rng rng(4);
  for (int k = 0; k < 500; ++k) {
    const Eigen::Vector3d o(rng.uniform(-50, 50), rng.uniform(-50, 50), 1.5);
    const double az = rng.uniform(0, 2 * M_PI), el = rng.uniform(-0.5, -0.02);
    const Eigen::Vector3d d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    const RayHit h = rc.cast(o, d, 200.0, ray_context(3, static_cast<std::uint64_t>(k), 0.0));
    if (!h.hit) continue;
    ASSERT_EQ(h.primitive_id, kTerrainId);
    ASSERT_NEAR(h.point_m.z(), rc.terrain_surface_height(h.point_m.x(), h.point_m.y()), 1e-6);
    ASSERT_NEAR(h.point_m.z(), w.terrain_height(h.point_m.x(), h.point_m.y()), 3e-3);  // bilinear vs analytic
  }
}

TEST(SimRayCaster, DynamicPrimitivesOccludeTheStaticScene) {
  const World w = flat_world(50.0, {make_box({20, 0, 1}, {0.5, 5, 3})});
  const RayCaster rc = build_caster(w);
  const Eigen::Vector3d o(0, 0, 1), d = Eigen::Vector3d::UnitX();
  EXPECT_NEAR(rc.cast(o, d, 100.0, RayContext{}).range_m, 19.5, 1e-9);
  Primitive car = make_box({10, 0, 1}, {2, 1, 0.7}, 0.0, 0.4f, SurfaceClass::kMovingCar);
  car.id = 12345;
  const RayHit h = rc.cast(o, d, 100.0, RayContext{}, &car, 1);
  EXPECT_NEAR(h.range_m, 8.0, 1e-9);
  EXPECT_EQ(h.primitive_id, 12345u);
  EXPECT_EQ(h.surface, SurfaceClass::kMovingCar);
}

TEST(SimRayCaster, RejectsBadSettings) {
  const World w = flat_world(50.0, {});
  RayCasterConfig c;
  c.cell_m = 0.0;
  EXPECT_EQ(RayCaster::build(w, c).status().code(), StatusCode::kInvalidArgument);
  World empty;
  EXPECT_EQ(RayCaster::build(empty).status().code(), StatusCode::kInvalidArgument);
}

Primitive permeable_box(const Eigen::Vector3d& c, const Eigen::Vector3d& half, float sigma) {
  Primitive p = make_box(c, half, 0.0, 0.3f, SurfaceClass::kHedge);
  p.extinction_per_m = sigma;
  return p;
}

RayCaster caster_without_sway(const World& w) {
  RayCasterConfig config;
  config.sway.amplitude_m = 0.0;
  auto rc = RayCaster::build(w, config);
  EXPECT_TRUE(rc.ok()) << rc.status();
  return std::move(rc).value();
}

// Rays along +x from the origin into a slab whose face is at x = 10, with a
// solid wall at x = wall_x behind it: depths of the slab's returns and the
// share that reaches the wall.
struct SlabShot {
  double mean_depth = 0.0;
  double share_within_one_over_sigma = 0.0;
  double pass_share = 0.0;
  int rays = 0;
};
SlabShot shoot_slab(double sigma, double thickness, int rays, std::uint64_t seed) {
  const double wall_x = 10.0 + thickness + 2.0;
  const World w = flat_world(
      40.0, {permeable_box({10.0 + 0.5 * thickness, 0, 2}, {0.5 * thickness, 5, 3}, static_cast<float>(sigma)),
             make_box({wall_x + 0.5, 0, 2}, {0.5, 5, 3})});
  const RayCaster rc = caster_without_sway(w);
  const Eigen::Vector3d o(0, 0, 2), d = Eigen::Vector3d::UnitX();
  SlabShot shot;
  shot.rays = rays;
  int returns = 0, passes = 0, near = 0;
  double depth_sum = 0.0;
  for (int k = 0; k < rays; ++k) {
    const RayHit h = rc.cast(o, d, 100.0, ray_context(seed, static_cast<std::uint64_t>(k), 0.0));
    EXPECT_TRUE(h.hit);
    if (h.surface == SurfaceClass::kHedge) {
      EXPECT_TRUE(h.permeable);
      const double depth = h.range_m - 10.0;
      EXPECT_GE(depth, 0.0);
      EXPECT_LT(depth, thickness);
      depth_sum += depth;
      near += depth < 1.0 / sigma;
      ++returns;
      // A leaf facing the ray; reflectivity drawn around the primitive's 0.3.
      EXPECT_LT(h.normal.dot(d), 0.0);
      EXPECT_GE(h.reflectivity, 0.19f);
      EXPECT_LE(h.reflectivity, 0.41f);
    } else {
      // Through the slab: the wall behind, exactly where a solid face is.
      EXPECT_FALSE(h.permeable);
      EXPECT_NEAR(h.range_m, wall_x, 1e-9);
      ++passes;
    }
  }
  shot.mean_depth = returns ? depth_sum / returns : 0.0;
  shot.share_within_one_over_sigma = returns ? static_cast<double>(near) / returns : 0.0;
  shot.pass_share = static_cast<double>(passes) / rays;
  return shot;
}

TEST(SimRayCaster, PermeableSlabReturnDepthsFollowBeerLambert) {
  // Thick slab (sigma L = 10): depths are exponential with mean 1/sigma.
  for (const double sigma : {1.5, 4.0}) {
    const SlabShot thick = shoot_slab(sigma, 10.0 / sigma, 40000, 21);
    EXPECT_NEAR(thick.mean_depth * sigma, 1.0, 0.02) << "sigma " << sigma;
    EXPECT_NEAR(thick.share_within_one_over_sigma, 1.0 - std::exp(-1.0), 0.01) << "sigma " << sigma;
    EXPECT_LT(thick.pass_share, 0.001);
  }
  // Thinner slab (sigma L = 2): exp(-2) of the rays pass and hit the wall.
  const SlabShot thin = shoot_slab(2.0, 1.0, 40000, 22);
  EXPECT_NEAR(thin.pass_share / std::exp(-2.0), 1.0, 0.04);
  // Conditional on a return inside, the truncated exponential's mean.
  const double truncated_mean = 0.5 - 1.0 * std::exp(-2.0) / (1.0 - std::exp(-2.0));
  EXPECT_NEAR(thin.mean_depth / truncated_mean, 1.0, 0.03);
}

TEST(SimRayCaster, PermeableEllipsoidPassShareFollowsItsChord) {
  // Crown of semi-axis 1.5 m along the ray through its centre: chord 3 m.
  Primitive crown;
  crown.shape = PrimitiveShape::kEllipsoid;
  crown.surface = SurfaceClass::kTreeCrown;
  crown.center_m = {10, 0, 5};
  crown.half_extent_m = {1.5, 1.5, 2.0};
  crown.extinction_per_m = 0.6f;
  const World w = flat_world(40.0, {crown, make_box({20.5, 0, 5}, {0.5, 5, 5})});
  const RayCaster rc = caster_without_sway(w);
  int passes = 0;
  const int rays = 40000;
  for (int k = 0; k < rays; ++k) {
    const RayHit h =
        rc.cast({0, 0, 5}, Eigen::Vector3d::UnitX(), 100.0, ray_context(5, static_cast<std::uint64_t>(k), 0.0));
    ASSERT_TRUE(h.hit);
    if (h.surface == SurfaceClass::kTreeCrown) {
      ASSERT_GE(h.range_m, 8.5 - 1e-9);
      ASSERT_LE(h.range_m, 11.5 + 1e-9);
    } else {
      ++passes;
    }
  }
  EXPECT_NEAR(static_cast<double>(passes) / rays / std::exp(-0.6 * 3.0), 1.0, 0.04);
}

TEST(SimRayCaster, MaterialDrawsAreAFunctionOfTheRayKeyOnly) {
  const World w = flat_world(40.0, {permeable_box({12, 0, 2}, {2, 5, 3}, 1.0f)});
  const RayCaster rc = build_caster(w);
  const Eigen::Vector3d o(0, 0, 2), d = Eigen::Vector3d::UnitX();
  int differ = 0;
  for (int k = 0; k < 50; ++k) {
    const RayHit a = rc.cast(o, d, 100.0, ray_context(9, static_cast<std::uint64_t>(k), 1.0));
    const RayHit b = rc.cast(o, d, 100.0, ray_context(9, static_cast<std::uint64_t>(k), 1.0));
    ASSERT_EQ(a.hit, b.hit);
    ASSERT_EQ(a.range_m, b.range_m);
    ASSERT_EQ(a.reflectivity, b.reflectivity);
    const RayHit c = rc.cast(o, d, 100.0, ray_context(10, static_cast<std::uint64_t>(k), 1.0));
    differ += c.range_m != a.range_m;
  }
  EXPECT_GT(differ, 45);
}

TEST(SimRayCaster, GlassLetsItsShareOfRaysThroughToTheRoomBehind) {
  Primitive pane = make_box({10, 0, 2}, {0.01, 5, 3}, 0.0, 0.07f, SurfaceClass::kWindow);
  pane.transmittance = 0.6f;
  const World w = flat_world(40.0, {pane, make_box({14.5, 0, 2}, {0.5, 5, 3})});
  const RayCaster rc = build_caster(w);
  int through = 0;
  const int rays = 20000;
  for (int k = 0; k < rays; ++k) {
    const RayHit h =
        rc.cast({0, 0, 2}, Eigen::Vector3d::UnitX(), 100.0, ray_context(4, static_cast<std::uint64_t>(k), 0.0));
    ASSERT_TRUE(h.hit);
    if (h.surface == SurfaceClass::kWindow) {
      ASSERT_NEAR(h.range_m, 9.99, 1e-9);  // the pane's face, as a solid
    } else {
      ASSERT_NEAR(h.range_m, 14.0, 1e-9);
      ++through;
    }
  }
  EXPECT_NEAR(static_cast<double>(through) / rays, 0.6, 0.015);
}

TEST(SimRayCaster, FoliageSwaysSmoothlyWithinItsAmplitude) {
  const World w = flat_world(40.0, {permeable_box({12, 0, 2}, {2, 5, 3}, 1.0f)});
  RayCasterConfig config;
  config.sway.amplitude_m = 0.04;
  auto built = RayCaster::build(w, config);
  ASSERT_TRUE(built.ok());
  const RayCaster& rc = built.value();
  const Eigen::Vector3d p(12, 1, 2);
  double lo = 1e9, hi = -1e9;
  Eigen::Vector3d previous = rc.sway_displacement(p, 0.0);
  for (double t = 0.0; t <= 20.0; t += 0.01) {
    const Eigen::Vector3d s = rc.sway_displacement(p, t);
    ASSERT_LE(s.norm(), 0.04 + 1e-12);
    ASSERT_EQ(s.z(), 0.0);
    ASSERT_LE((s - previous).norm(), 0.04 * 2 * M_PI / 2.0 * 0.01 + 1e-12);  // |dw/dt| <= A * omega_max
    previous = s;
    lo = std::min(lo, s.x());
    hi = std::max(hi, s.x());
  }
  EXPECT_GT(hi - lo, 0.02);  // it does move over a few periods
  // The same ray key at two times: the foliage return moved along the ray.
  const Eigen::Vector3d o(0, 1, 2), d = Eigen::Vector3d::UnitX();
  const RayHit a = rc.cast(o, d, 100.0, ray_context(1, 7, 0.0));
  const RayHit b = rc.cast(o, d, 100.0, ray_context(1, 7, 1.5));
  ASSERT_TRUE(a.hit && b.hit);
  EXPECT_NEAR(b.range_m - a.range_m, (rc.sway_displacement(b.point_m, 1.5) - rc.sway_displacement(a.point_m, 0.0)).x(),
              3e-3);
  // A solid surface does not sway.
  const World solid = flat_world(40.0, {make_box({12, 0, 2}, {2, 5, 3})});
  auto solid_rc = RayCaster::build(solid, config);
  ASSERT_TRUE(solid_rc.ok());
  EXPECT_EQ(solid_rc->cast(o, d, 100.0, ray_context(1, 7, 0.0)).range_m,
            solid_rc->cast(o, d, 100.0, ray_context(1, 7, 1.5)).range_m);
}

TEST(SimRayCaster, RejectsBadMaterials) {
  Primitive cyl;
  cyl.shape = PrimitiveShape::kCylinder;
  cyl.extinction_per_m = 1.0f;
  EXPECT_EQ(RayCaster::build(flat_world(20.0, {cyl})).status().code(), StatusCode::kInvalidArgument);
  Primitive nan_box = make_box({0, 0, 0}, {1, 1, 1});
  nan_box.extinction_per_m = std::nanf("");
  EXPECT_EQ(RayCaster::build(flat_world(20.0, {nan_box})).status().code(), StatusCode::kInvalidArgument);
  Primitive glass = make_box({0, 0, 0}, {1, 1, 1});
  glass.transmittance = 1.5f;
  EXPECT_EQ(RayCaster::build(flat_world(20.0, {glass})).status().code(), StatusCode::kInvalidArgument);
  RayCasterConfig c;
  c.sway.period_min_s = 0.0;
  EXPECT_EQ(RayCaster::build(flat_world(20.0, {}), c).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap::sim
