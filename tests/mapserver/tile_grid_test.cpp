#include "mapserver/tile_grid.hpp"

#include <algorithm>
#include <cmath>
#include <set>

#include <gtest/gtest.h>

namespace fleetmap {
namespace {

TEST(TileGrid, KeyOfAndBoundsAgree) {
  auto grid = TileGrid::create(20.0);
  ASSERT_TRUE(grid.ok());
  EXPECT_EQ(grid->key_of(0.0, 0.0), (TileKey{0, 0}));
  EXPECT_EQ(grid->key_of(19.999, 0.0), (TileKey{0, 0}));
  EXPECT_EQ(grid->key_of(20.0, 0.0), (TileKey{1, 0}));
  EXPECT_EQ(grid->key_of(-0.001, -20.0), (TileKey{-1, -1}));
  EXPECT_EQ(grid->key_of(-20.001, 5.0), (TileKey{-2, 0}));
  for (int ix = -3; ix <= 3; ++ix) {
    for (int iy = -3; iy <= 3; ++iy) {
      const Box2d b = grid->bounds({ix, iy});
      EXPECT_EQ(grid->key_of(b.min_x, b.min_y), (TileKey{ix, iy}));
      EXPECT_EQ(grid->key_of(b.max_x - 1e-9, b.max_y - 1e-9), (TileKey{ix, iy}));
      EXPECT_TRUE(b.contains(b.min_x, b.min_y));
      EXPECT_FALSE(b.contains(b.max_x, b.min_y));
    }
  }
}

TEST(TileGrid, RefusesUnrepresentableCoordinates) {
  auto grid = TileGrid::create(20.0);
  ASSERT_TRUE(grid.ok());
  EXPECT_FALSE(grid->key_of(std::nan(""), 0.0).has_value());
  EXPECT_FALSE(grid->key_of(INFINITY, 0.0).has_value());
  EXPECT_FALSE(grid->key_of(1e300, 0.0).has_value());
  EXPECT_FALSE(grid->key_of(0.0, -1e12).has_value());
  EXPECT_TRUE(grid->key_of(1e6, -1e6).has_value());
  EXPECT_FALSE(grid->keys_in_box({-1e12, 0, 0, 1}, 100).ok());
  EXPECT_FALSE(TileGrid::create(0.0).ok());
  EXPECT_FALSE(TileGrid::create(-5.0).ok());
  EXPECT_FALSE(TileGrid::create(std::nan("")).ok());
}

TEST(TileGrid, BoxQueryReturnsEveryIntersectingTile) {
  auto grid = TileGrid::create(20.0);
  ASSERT_TRUE(grid.ok());
  auto keys = grid->keys_in_box({-5.0, 3.0, 45.0, 21.0}, 1000);
  ASSERT_TRUE(keys.ok());
  const std::set<TileKey> got(keys->begin(), keys->end());
  const std::set<TileKey> want{{-1, 0}, {0, 0}, {1, 0}, {2, 0}, {-1, 1}, {0, 1}, {1, 1}, {2, 1}};
  EXPECT_EQ(got, want);
  EXPECT_EQ(grid->keys_in_box({0, 0, 1000, 1000}, 10).status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(grid->keys_in_box({5, 5, 1, 1}, 10).status().code(), StatusCode::kInvalidArgument);
}

TEST(TileGrid, DiskQueryMatchesBruteForce) {
  auto grid = TileGrid::create(20.0);
  ASSERT_TRUE(grid.ok());
  const double cx = 13.0, cy = -7.0, r = 47.0;
  auto keys = grid->keys_in_disk(cx, cy, r, 1000);
  ASSERT_TRUE(keys.ok());
  const std::set<TileKey> got(keys->begin(), keys->end());
  // Reference: a tile touches the disk if any of a dense sample of its points does.
  std::set<TileKey> want;
  for (int ix = -10; ix <= 10; ++ix) {
    for (int iy = -10; iy <= 10; ++iy) {
      const Box2d b = grid->bounds({ix, iy});
      bool touches = false;
      for (int a = 0; a <= 200 && !touches; ++a) {
        for (int c = 0; c <= 200 && !touches; ++c) {
          const double x = b.min_x + (b.max_x - b.min_x) * a / 200.0;
          const double y = b.min_y + (b.max_y - b.min_y) * c / 200.0;
          touches = std::hypot(x - cx, y - cy) <= r;
        }
      }
      if (touches) want.insert({ix, iy});
    }
  }
  EXPECT_EQ(got, want);
  EXPECT_FALSE(grid->keys_in_disk(0, 0, -1, 10).ok());
  EXPECT_EQ(grid->keys_in_disk(0, 0, 5000, 10).status().code(), StatusCode::kResourceExhausted);
}

TEST(TileKey, PackingPreservesOrder) {
  const TileKey keys[] = {{-5, 3}, {-5, 4}, {-4, -100}, {0, 0}, {0, 1}, {7, -2}};
  for (std::size_t i = 0; i + 1 < std::size(keys); ++i) {
    EXPECT_LT(keys[i], keys[i + 1]);
    EXPECT_LT(keys[i].packed(), keys[i + 1].packed());
  }
  EXPECT_NE(TileKeyHash{}({1, 2}), TileKeyHash{}({2, 1}));
}

}  // namespace
}  // namespace fleetmap
