// FreeSpaceChecker::map_horizon asked for some sectors only (the monitor
// asks for those of its unsupported points): exact there.
#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

#include "tests/localizer/free_space_checker_fixture.hpp"

namespace fleetmap {
namespace {

// The horizon asked for a few sectors: those sectors bit for bit as the
// full horizon's, from sensors inside, beside and far outside the map, with
// the tiles it skips really skipped (other sectors come out lower).
TEST(FreeSpaceChecker, MapHorizonOfWantedSectorsEqualsTheFullHorizonThere) {
  std::vector<WorldBox> floor{{{-100.0, -100.0, -0.2}, {100.0, 100.0, 0.0}}};
  std::vector<Eigen::Vector3d> map;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (const auto& p : testing::sample_world(floor, 1.0, 3)) {
    // A ragged map: a disc of 70 m with holes, so sectors differ.
    if (p.head<2>().norm() <= 70.0 && p.z() > -0.1 && unit(rng) < 0.3) map.push_back(p);
  }
  auto checker = make_checker();
  for (const auto& [key, cloud] : testing::cut_tiles(map, kTile)) ASSERT_TRUE(checker->add_tile(cloud).ok());
  std::size_t lower = 0;
  for (const int bins : {1, 7, 180, 360}) {
    std::vector<float> full(static_cast<std::size_t>(bins)), some(static_cast<std::size_t>(bins));
    for (int trial = 0; trial < 60; ++trial) {
      const double range = trial % 3 == 0 ? 20.0 : (trial % 3 == 1 ? 80.0 : 200.0);
      const Eigen::Vector3d origin(range * (2.0 * unit(rng) - 1.0), range * (2.0 * unit(rng) - 1.0), 1.5);
      std::vector<std::uint8_t> wanted(static_cast<std::size_t>(bins), 0);
      for (int k = 0; k < 5; ++k) wanted[static_cast<std::size_t>(unit(rng) * bins) % wanted.size()] = 1;
      checker->map_horizon(origin, full);
      checker->map_horizon(origin, some, &wanted);
      for (int b = 0; b < bins; ++b) {
        const auto i = static_cast<std::size_t>(b);
        if (wanted[i]) {
          ASSERT_EQ(some[i], full[i]) << "bins " << bins << " sector " << b << " from " << origin.transpose();
        } else {
          ASSERT_LE(some[i], full[i]);
          lower += some[i] < full[i];
        }
      }
    }
  }
  EXPECT_GT(lower, 1000u);
}

}  // namespace
}  // namespace fleetmap
