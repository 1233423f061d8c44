// The city-scale map generator (tools/sim/city_map.hpp) on tiny cities:
// every tile stored and decodable at the asked density, streamed in
// transactions of a bounded number of tiles, the same map for a seed
// whatever the batching, and a stopped run resumed to the same map.
#include "tools/sim/city_map.hpp"

#include <gtest/gtest.h>

#include <map>
#include <string>

#include "storage/open_store.hpp"
#include "storage/sha256.hpp"
#include "storage/tile_codec.hpp"
#include "tests/storage/store_test_util.hpp"

namespace fleetmap::sim {
namespace {

using testing::TempDir;

CityMapSettings tiny_city(int tiles_per_side = 4, std::size_t batch = 5) {
  CityMapSettings s;
  s.tiles_per_side = tiles_per_side;
  s.tiles_per_batch = batch;
  s.density_per_m2 = 20.0;
  s.roof_density_per_m2 = 5.0;
  return s;
}

std::unique_ptr<TileStore> fresh_store(const TempDir& dir, const std::string& name) {
  auto store = open_store(dir.file(name));
  EXPECT_TRUE(store.ok()) << store.status();
  return std::move(*store);
}

// Content hash per tile of the map's heads.
std::map<TileKey, std::string> head_hashes(TileStore& store, const std::string& map_name) {
  std::map<TileKey, std::string> out;
  auto map = store.map_info(map_name);
  EXPECT_TRUE(map.ok()) << map.status();
  if (!map.ok()) return out;
  auto heads = store.list_heads(map->id, std::nullopt);
  EXPECT_TRUE(heads.ok()) << heads.status();
  if (!heads.ok()) return out;
  for (const auto& h : *heads) out[h.key] = h.content_hash;
  return out;
}

TEST(CityMap, EveryTileIsStoredDecodableAndAtSurveyDensity) {
  TempDir dir;
  auto store = fresh_store(dir, "city.db");
  const CityMapSettings s = tiny_city(4, 5);
  std::vector<std::uint64_t> progress;
  CityMapCallbacks callbacks;
  callbacks.progress = [&](const CityMapProgress& p) { progress.push_back(p.tiles_done); };
  auto report = write_city_map(*store, s, callbacks);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->tiles_written, 16u);
  EXPECT_EQ(report->batches, 4u);  // 5 + 5 + 5 + 1 tiles
  EXPECT_EQ(progress, (std::vector<std::uint64_t>{5, 10, 15, 16}));
  // The memory held is one batch's tiles, not the map's.
  EXPECT_LT(report->max_points_in_flight, report->points_written / 2);
  EXPECT_GT(report->max_points_in_flight, 0u);

  auto map = store->map_info("city");
  ASSERT_TRUE(map.ok());
  EXPECT_EQ(map->description, city_description(s));
  auto heads = store->list_heads(map->id, std::nullopt);
  ASSERT_TRUE(heads.ok());
  ASSERT_EQ(heads->size(), 16u);
  EXPECT_EQ(heads->front().key, (TileKey{-2, -2}));
  EXPECT_EQ(heads->back().key, (TileKey{1, 1}));
  std::uint64_t points = 0;
  for (const auto& h : *heads) {
    auto blob = store->read_head(map->id, h.key);
    ASSERT_TRUE(blob.ok()) << blob.status();
    auto cloud = decode_tile(blob->bytes);
    ASSERT_TRUE(cloud.ok()) << cloud.status();
    EXPECT_EQ(cloud->points.size(), h.point_count);
    points += cloud->points.size();
    // Ground alone covers the tiles not under roofs; roofs and facades add more.
    EXPECT_GT(cloud->points.size(), 0.2 * 400 * s.density_per_m2) << h.key;
    for (const TilePoint& p : cloud->points) {
      ASSERT_TRUE(p.x_m >= 0.0f && p.x_m < 20.0f && p.y_m >= 0.0f && p.y_m < 20.0f) << h.key;
      ASSERT_TRUE(p.z_m > -0.1f && p.z_m < 35.0f) << h.key;
    }
    // Seen from the survey's path, within its range.
    ASSERT_FALSE(cloud->viewpoints.empty()) << h.key;
    for (const TileViewpoint& v : cloud->viewpoints) EXPECT_FLOAT_EQ(v.max_range_m, 60.0f);
  }
  EXPECT_EQ(points, report->points_written);
}

TEST(CityMap, TheSameSeedGivesTheSameMapWhateverTheBatching) {
  TempDir dir;
  auto a = fresh_store(dir, "a.db");
  auto b = fresh_store(dir, "b.db");
  auto c = fresh_store(dir, "c.db");
  ASSERT_TRUE(write_city_map(*a, tiny_city(4, 3)).ok());
  ASSERT_TRUE(write_city_map(*b, tiny_city(4, 16)).ok());
  CityMapSettings other = tiny_city(4, 3);
  other.seed = 2;
  ASSERT_TRUE(write_city_map(*c, other).ok());
  const auto ha = head_hashes(*a, "city"), hb = head_hashes(*b, "city"), hc = head_hashes(*c, "city");
  ASSERT_EQ(ha.size(), 16u);
  EXPECT_EQ(ha, hb);
  std::size_t differing = 0;
  for (const auto& [key, hash] : ha) differing += hc.at(key) != hash;
  EXPECT_GT(differing, 12u) << "another seed should draw another city";

  // A tile generated alone is the tile in the map: nothing carries over between tiles.
  const TileKey key{1, -1};
  auto alone = generate_city_tile(tiny_city(4, 3), key);
  ASSERT_TRUE(alone.ok());
  auto blob = encode_tile(*alone);
  ASSERT_TRUE(blob.ok());
  EXPECT_EQ(sha256_hex(*blob), ha.at(key));
}

TEST(CityMap, AStoppedRunResumesToTheSameMap) {
  TempDir dir;
  auto whole = fresh_store(dir, "whole.db");
  ASSERT_TRUE(write_city_map(*whole, tiny_city(4, 4)).ok());

  auto store = fresh_store(dir, "stopped.db");
  CityMapCallbacks stop_after_two;
  int batches = 0;
  stop_after_two.stop_requested = [&] { return ++batches == 2; };
  auto stopped = write_city_map(*store, tiny_city(4, 4), stop_after_two);
  ASSERT_FALSE(stopped.ok());
  EXPECT_EQ(stopped.status().code(), StatusCode::kAborted);
  EXPECT_EQ(head_hashes(*store, "city").size(), 8u) << "the finished batches stay";

  auto resumed = write_city_map(*store, tiny_city(4, 4));
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_TRUE(resumed->resumed);
  EXPECT_EQ(resumed->tiles_skipped, 8u);
  EXPECT_EQ(resumed->tiles_written, 8u);
  EXPECT_EQ(head_hashes(*store, "city"), head_hashes(*whole, "city"));

  // Another city under the same name is refused, not mixed in.
  CityMapSettings other = tiny_city(4, 4);
  other.seed = 9;
  auto refused = write_city_map(*store, other);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kFailedPrecondition);
}

// How a map ten times larger than a district is made (docs/scale.md): a
// shifted city added to a map that holds something else, whose tiles stay.
TEST(CityMap, AShiftedCityIsAddedToAnExistingMapWhoseTilesStay) {
  TempDir dir;
  auto store = fresh_store(dir, "district.db");
  ASSERT_TRUE(write_city_map(*store, tiny_city(2, 4)).ok());  // the "district": keys -1..0
  const auto district = head_hashes(*store, "city");
  ASSERT_EQ(district.size(), 4u);

  CityMapSettings far = tiny_city(3, 4);
  far.seed = 5;
  far.shift_tiles_ix = 10;
  far.shift_tiles_iy = -20;
  EXPECT_EQ(city_key_range(far).min, (TileKey{9, -21}));
  EXPECT_EQ(city_key_range(far).max, (TileKey{11, -19}));
  auto refused = write_city_map(*store, far);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kFailedPrecondition) << "not without --into-existing-map";

  far.into_existing_map = true;
  auto added = write_city_map(*store, far);
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_EQ(added->tiles_written, 9u);
  EXPECT_FALSE(added->resumed);
  const auto both = head_hashes(*store, "city");
  ASSERT_EQ(both.size(), 13u);
  for (const auto& [key, hash] : district) EXPECT_EQ(both.at(key), hash) << "the map's own tiles stay";
  for (int ix = 9; ix <= 11; ++ix) {
    for (int iy = -21; iy <= -19; ++iy) {
      const TileKey key{ix, iy};
      auto alone = generate_city_tile(far, key);
      ASSERT_TRUE(alone.ok());
      auto blob = encode_tile(*alone);
      ASSERT_TRUE(blob.ok());
      EXPECT_EQ(sha256_hex(*blob), both.at(key)) << "tile " << ix << "," << iy;
    }
  }
  auto map = store->map_info("city");
  ASSERT_TRUE(map.ok());
  EXPECT_EQ(map->description, city_description(tiny_city(2, 4))) << "the map stays what it was";

  // The same command again skips what it wrote; a city overlapping the map's
  // own tiles fills only the keys they leave free.
  auto again = write_city_map(*store, far);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->tiles_written, 0u);
  EXPECT_EQ(again->tiles_skipped, 9u);
  CityMapSettings around = tiny_city(4, 4);
  around.seed = 6;
  around.into_existing_map = true;
  auto filled = write_city_map(*store, around);
  ASSERT_TRUE(filled.ok()) << filled.status();
  EXPECT_EQ(filled->tiles_skipped, 4u);
  EXPECT_EQ(filled->tiles_written, 12u);
  for (const auto& [key, hash] : district) EXPECT_EQ(head_hashes(*store, "city").at(key), hash);

  CityMapSettings out_of_range = tiny_city(4, 4);  // keys -2..1: the last one past the limit
  out_of_range.shift_tiles_ix = TileKey::kMaxTileIndex;
  EXPECT_EQ(write_city_map(*store, out_of_range).status().code(), StatusCode::kInvalidArgument);
}

TEST(CityMap, SettingsOutOfRangeAreRefused) {
  TempDir dir;
  auto store = fresh_store(dir, "bad.db");
  CityMapSettings s = tiny_city();
  s.tiles_per_side = 0;
  EXPECT_EQ(write_city_map(*store, s).status().code(), StatusCode::kInvalidArgument);
  s = tiny_city();
  s.density_per_m2 = 0;
  EXPECT_EQ(write_city_map(*store, s).status().code(), StatusCode::kInvalidArgument);
  s = tiny_city();
  s.tiles_per_batch = 0;
  EXPECT_EQ(write_city_map(*store, s).status().code(), StatusCode::kInvalidArgument);
  s = tiny_city();
  s.street_m = s.block_m;
  EXPECT_EQ(write_city_map(*store, s).status().code(), StatusCode::kInvalidArgument);
  auto maps = store->list_maps();
  ASSERT_TRUE(maps.ok());
  EXPECT_TRUE(maps->empty()) << "a refused run creates no map";
}

}  // namespace
}  // namespace fleetmap::sim
