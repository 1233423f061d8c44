#include <cmath>

#include <gtest/gtest.h>

#include "tests/sim/sim_test_util.hpp"
#include "tools/sim/random.hpp"
#include "tools/sim/raycaster.hpp"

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
    const RayHit fast = rc.cast(o, d, 120.0);
    const RayHit slow = rc.cast_brute_force(o, d, 120.0);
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
    const RayHit h = rc.cast(o, d, 200.0);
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
  EXPECT_NEAR(rc.cast(o, d, 100.0).range_m, 19.5, 1e-9);
  Primitive car = make_box({10, 0, 1}, {2, 1, 0.7}, 0.0, 0.4f, SurfaceClass::kMovingCar);
  car.id = 12345;
  const RayHit h = rc.cast(o, d, 100.0, &car, 1);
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

}  // namespace
}  // namespace fleetmap::sim
