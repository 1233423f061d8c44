#include "localizer/ray_selection.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "localizer/free_space_checker.hpp"
#include "tests/localizer/free_space_checker_fixture.hpp"

namespace fleetmap {
namespace {

// A lidar's hits on the ground, in scan order by range: as many per metre
// of range as a surface returns at that range (~1/r^2 per unit area, so
// ~1/r per metre of a ring's annulus), from 2 m to `far` m.
std::vector<Eigen::Vector3d> hits_thinning_with_range(double far, std::size_t n) {
  std::vector<Eigen::Vector3d> hits;
  // r = 2 (far/2)^u, u uniform: density in r ~ 1/r.
  for (std::size_t i = 0; i < n; ++i) {
    const double u = (static_cast<double>(i) + 0.5) / static_cast<double>(n);
    const double r = 2.0 * std::pow(far / 2.0, u);
    const double a = 0.37 * static_cast<double>(i);  // azimuths spread
    hits.emplace_back(r * std::cos(a), r * std::sin(a), 0.0);
  }
  return hits;
}

TEST(RaySelection, OffIsEveryStrideThHitAsBefore) {
  RaySelectionSettings s;
  s.max_rays = 600;
  std::vector<std::uint32_t> chosen;
  std::vector<float> weights;
  const auto hits = hits_thinning_with_range(40.0, 10001);
  select_ray_hits(s, Eigen::Vector3d::Zero(), hits, chosen, weights);
  const std::size_t stride = (hits.size() + s.max_rays - 1) / s.max_rays;
  ASSERT_EQ(chosen.size(), (hits.size() + stride - 1) / stride);
  for (std::size_t r = 0; r < chosen.size(); ++r) EXPECT_EQ(chosen[r], r * stride);
  // No more hits than the budget: all, whatever the exponent.
  s.range_exponent = 2.0;
  const std::vector<Eigen::Vector3d> few(hits.begin(), hits.begin() + 600);
  select_ray_hits(s, Eigen::Vector3d::Zero(), few, chosen, weights);
  ASSERT_EQ(chosen.size(), 600u);
  for (std::size_t r = 0; r < chosen.size(); ++r) EXPECT_EQ(chosen[r], r);
}

// Exponent 2: each ray stands for the same area, so the budget falls on
// range bands in proportion to their sum of r^2, exactly max_rays rays,
// ascending and distinct: the far band, with few hits, gets most rays.
TEST(RaySelection, EqualAreaSpendsTheBudgetInProportionToRangeSquared) {
  RaySelectionSettings s;
  s.max_rays = 600;
  s.range_exponent = 2.0;
  const Eigen::Vector3d origin(1.0, -2.0, 0.0);
  auto hits = hits_thinning_with_range(40.0, 20000);
  for (auto& h : hits) h += origin;
  std::vector<std::uint32_t> chosen;
  std::vector<float> weights;
  select_ray_hits(s, origin, hits, chosen, weights);
  ASSERT_EQ(chosen.size(), s.max_rays);
  EXPECT_TRUE(std::is_sorted(chosen.begin(), chosen.end()));
  EXPECT_EQ(std::adjacent_find(chosen.begin(), chosen.end()), chosen.end());

  const double bands[] = {2.0, 5.0, 10.0, 20.0, 30.0, 40.01};
  double total = 0.0;
  for (const auto& h : hits) total += (h - origin).squaredNorm();
  std::size_t near_hits = 0, far_hits = 0, near_rays = 0, far_rays = 0;
  for (int b = 0; b + 1 < 6; ++b) {
    double weight = 0.0;
    std::size_t band_hits = 0, rays = 0;
    for (const auto& h : hits) {
      const double r = (h - origin).norm();
      if (r >= bands[b] && r < bands[b + 1]) {
        weight += r * r;
        ++band_hits;
      }
    }
    for (std::uint32_t i : chosen) {
      const double r = (hits[i] - origin).norm();
      if (r >= bands[b] && r < bands[b + 1]) ++rays;
    }
    const double expected = weight / total * static_cast<double>(s.max_rays);
    // Hits in scan order by range: a systematic sample is within one of its expectation.
    EXPECT_NEAR(static_cast<double>(rays), expected, 1.01) << "band " << bands[b];
    if (b == 0) near_hits = band_hits, near_rays = rays;
    if (b == 4) far_hits = band_hits, far_rays = rays;
  }
  EXPECT_GT(near_hits, far_hits);       // the hits are near ...
  EXPECT_GT(far_rays, 10 * near_rays);  // ... the rays far
}

// A few far hits among many near ones would ask for more than one ray
// each: they are all chosen (probability 1) and the rest of the budget
// goes to the near hits by their weights, exactly max_rays in all.
TEST(RaySelection, FarHitsSaturateAndTheBudgetIsStillExact) {
  RaySelectionSettings s;
  s.max_rays = 100;
  s.range_exponent = 2.0;
  std::vector<Eigen::Vector3d> hits;
  for (int i = 0; i < 5000; ++i) hits.emplace_back(1.0 + 0.001 * i, 0.5, 0.0);  // 1-6 m
  for (int i = 0; i < 20; ++i) hits.emplace_back(45.0, 0.1 * i, 0.0);           // 20 hits at 45 m
  for (int i = 0; i < 10; ++i) hits.emplace_back(60.0, 0.1 * i, 0.0);           // beyond max_ray_length_m
  std::vector<std::uint32_t> chosen;
  std::vector<float> weights;
  select_ray_hits(s, Eigen::Vector3d::Zero(), hits, chosen, weights);
  ASSERT_EQ(chosen.size(), s.max_rays);
  std::size_t far = 0, beyond = 0;
  for (std::uint32_t i : chosen) {
    if (i >= 5000 && i < 5020) ++far;
    if (i >= 5020) ++beyond;
  }
  EXPECT_EQ(far, 20u);    // every far hit
  EXPECT_EQ(beyond, 0u);  // rays the test would skip waste no budget
  // The same scan gives the same rays (deterministic).
  std::vector<std::uint32_t> again;
  select_ray_hits(s, Eigen::Vector3d::Zero(), hits, again, weights);
  EXPECT_EQ(again, chosen);
}

TEST(RaySelection, BadExponentIsRefused) {
  FreeSpaceSettings s;
  s.ray_range_exponent = -1.0;
  EXPECT_EQ(FreeSpaceChecker::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s.ray_range_exponent = 4.5;
  EXPECT_EQ(FreeSpaceChecker::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s.ray_range_exponent = NAN;
  EXPECT_EQ(FreeSpaceChecker::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s.ray_range_exponent = 2.0;
  EXPECT_TRUE(FreeSpaceChecker::create(s, kTile).ok());
}

// The checker casts its rays to the chosen hits: from the west end of the
// two-tile world, the far tile (1,0) gets the share of the budget its
// hits' r^2 ask for, more than the stride gives it, and the near tile
// still gets rays.
TEST(RaySelection, CheckerSpendsTheBudgetOnTheFarTile) {
  FreeSpaceSettings off;
  off.max_rays = 300;
  FreeSpaceSettings on = off;
  on.ray_range_exponent = 2.0;
  auto checker_off = make_checker(off);
  auto checker_on = make_checker(on);
  add_world(*checker_off, testing::two_tile_world());
  add_world(*checker_on, testing::two_tile_world());
  const Eigen::Isometry3d T = testing::pose_xyz_yaw(3.0, 10.0, 1.5, 0.0);
  const auto hits = sweep_hits(testing::two_tile_world(), T);
  ASSERT_GT(hits.size(), 4u * off.max_rays);

  std::vector<std::uint32_t> chosen;
  std::vector<float> weights;
  checker_on->select_rays(T.translation(), hits, chosen, weights);
  ASSERT_EQ(chosen.size(), on.max_rays);
  std::size_t far_chosen = 0;
  for (std::uint32_t i : chosen) far_chosen += hits[i].x() >= kTile ? 1 : 0;

  auto counts_off = checker_off->check(T.translation(), hits);
  auto counts_on = checker_on->check(T.translation(), hits);
  ASSERT_TRUE(counts_off.ok() && counts_on.ok());
  const TileRayCounts* far_off = find(*counts_off, TileKey{1, 0});
  const TileRayCounts* far_on = find(*counts_on, TileKey{1, 0});
  const TileRayCounts* near_on = find(*counts_on, TileKey{0, 0});
  ASSERT_TRUE(far_off && far_on && near_on);
  // A ray into tile (1,0) ends there (the robot is in (0,0)); a grazing one stops short of it.
  EXPECT_LE(far_on->rays, far_chosen);
  EXPECT_GT(far_on->rays, far_chosen / 2);
  EXPECT_GT(far_on->rays, 3 * far_off->rays / 2);
  EXPECT_GT(near_on->rays, on.max_rays / 10);
}

}  // namespace
}  // namespace fleetmap
