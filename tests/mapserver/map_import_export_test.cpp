// Import -> store -> export on the real SQLite store: round trips within the
// quantization, UTM and ENU imports agreeing within 1 mm, bad files leaving
// the database untouched, and the map-level rules (origin, re-import, merge).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "io_test_util.hpp"
#include "mapserver/map_exporter.hpp"
#include "mapserver/map_frame.hpp"
#include "mapserver/map_importer.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "mapserver/pcd_writer.hpp"
#include "mapserver/store_tile_source.hpp"
#include "mapserver/survey_viewpoints.hpp"
#include "storage/open_store.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {
namespace {

using testing::read_all;
using testing::ScratchDir;
using testing::shared_data;

const GeoOrigin kOrigin{34.7025, 137.4115, 50.0};

std::unique_ptr<TileStore> open_db(const ScratchDir& dir, const std::string& name = "map.db") {
  auto store = open_store(dir.file(name));
  EXPECT_TRUE(store.ok()) << store.status();
  return std::move(store).value();
}

void write_pcd(const std::string& path, const std::vector<SourcePoint>& pts, bool double_xyz) {
  PcdWriterSettings ws;
  ws.double_xyz = double_xyz;
  auto w = PcdWriter::create(path, ws);
  ASSERT_TRUE(w.ok()) << w.status();
  ASSERT_TRUE((*w)->write(pts.data(), pts.size()).ok());
  ASSERT_TRUE((*w)->finish().ok());
}

Result<ImportReport> import_file(TileStore& store, const std::string& path, ImportSettings s) {
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, PcdStreamReader::open(path));
  return import_points(store, *reader, s);
}

ImportSettings enu_settings(const std::string& map = "m") {
  ImportSettings s;
  s.map_name = map;
  s.origin = kOrigin;
  return s;
}

// Every point of the map, absolute in the map frame, sorted.
std::vector<std::array<double, 4>> map_points(TileStore& store, const std::string& map) {
  auto source = StoreTileSource::open(std::shared_ptr<TileStore>(&store, [](TileStore*) {}), map);
  EXPECT_TRUE(source.ok()) << source.status();
  auto keys = (*source)->keys_in(TileKeyRange{{-1000, -1000}, {1000, 1000}});
  EXPECT_TRUE(keys.ok());
  std::vector<std::array<double, 4>> out;
  for (TileKey k : *keys) {
    auto tile = (*source)->fetch(k);
    EXPECT_TRUE(tile.ok()) << tile.status();
    const double s = (*source)->map().tile_size_m;
    for (const TilePoint& p : (*tile)->cloud.points) {
      out.push_back({k.ix * s + static_cast<double>(p.x_m), k.iy * s + static_cast<double>(p.y_m),
                     static_cast<double>(p.z_m), static_cast<double>(p.intensity)});
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<std::array<double, 4>> sorted(const std::vector<SourcePoint>& pts) {
  std::vector<std::array<double, 4>> out;
  for (const auto& p : pts) out.push_back({p.x, p.y, p.z, static_cast<double>(p.intensity)});
  std::sort(out.begin(), out.end());
  return out;
}

// Nearest-neighbour match of two sorted point lists of equal size, within tol.
void expect_same_cloud(const std::vector<std::array<double, 4>>& a, const std::vector<std::array<double, 4>>& b,
                       double tol_m) {
  ASSERT_EQ(a.size(), b.size());
  double worst = 0.0;
  for (const auto& p : a) {
    // b is sorted by x: search the window of |dx| <= tol.
    auto lo = std::lower_bound(b.begin(), b.end(), std::array<double, 4>{p[0] - tol_m, -1e300, -1e300, -1e300});
    double best = 1e300;
    for (auto it = lo; it != b.end() && (*it)[0] <= p[0] + tol_m; ++it) {
      best =
          std::min(best, std::max({std::abs((*it)[0] - p[0]), std::abs((*it)[1] - p[1]), std::abs((*it)[2] - p[2])}));
    }
    worst = std::max(worst, best);
  }
  EXPECT_LE(worst, tol_m);
}

TEST(MapImportExport, RealMapRoundTripsWithinTheQuantization) {
  const std::string path = shared_data("hdl_map/map2.pcd");
  FLEETMAP_REQUIRE_FILE(path);
  ScratchDir dir;
  auto store = open_db(dir);
  auto report = import_file(*store, path, enu_settings());
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_TRUE(report->map_created);
  EXPECT_EQ(report->points_read, 101080u);
  EXPECT_EQ(report->points_stored, 101080u);
  EXPECT_EQ(report->points_skipped_nan, 0u);
  EXPECT_EQ(report->revision_after - report->revision_before, static_cast<std::int64_t>(report->tiles_created));

  const std::string out = dir.file("out.pcd");
  auto exported = export_map(*store, out, ExportSettings{"m", std::nullopt, std::nullopt, ExportFrame::kEnu, {}, 1000});
  ASSERT_TRUE(exported.ok()) << exported.status();
  EXPECT_EQ(exported->points_written, 101080u);
  EXPECT_FALSE(exported->double_xyz);

  auto original = PcdStreamReader::open(path);
  auto back = PcdStreamReader::open(out);
  ASSERT_TRUE(original.ok() && back.ok());
  auto a = read_all(**original), b = read_all(**back);
  ASSERT_TRUE(a.ok() && b.ok());
  // Half the 1 mm quantization, plus float rounding of a ~30 m coordinate.
  expect_same_cloud(sorted(*a), sorted(*b), 0.0005 + 4e-6);
  // Intensity survives exactly (integer-valued in this map).
  double sum_a = 0, sum_b = 0;
  for (const auto& p : *a) sum_a += static_cast<double>(p.intensity);
  for (const auto& p : *b) sum_b += static_cast<double>(p.intensity);
  EXPECT_DOUBLE_EQ(sum_a, sum_b);
}

TEST(MapImportExport, UtmImportGivesTheEnuMapWithinAMillimetre) {
  ScratchDir dir;
  // Points spread over 400 m around the origin, in ENU.
  const auto enu = testing::street_corner_points(6000, -200.0, -200.0, 400.0, 11);
  auto frame = MapFrame::create(kOrigin);
  ASSERT_TRUE(frame.ok());
  std::vector<SourcePoint> utm_double, utm_offset;
  // A survey's usual offset: the area's UTM position rounded to the kilometre,
  // so the remaining coordinates fit float to a few micrometres.
  auto origin_utm = frame->to_utm(Eigen::Vector3d::Zero());
  ASSERT_TRUE(origin_utm.ok());
  const Eigen::Vector3d offset(std::round(origin_utm->easting_m / 1000.0) * 1000.0,
                               std::round(origin_utm->northing_m / 1000.0) * 1000.0, 50.0);
  int zone = 0;
  for (const SourcePoint& p : enu) {
    auto u = frame->to_utm(Eigen::Vector3d(p.x, p.y, p.z));
    ASSERT_TRUE(u.ok());
    zone = u->zone;
    utm_double.push_back({u->easting_m, u->northing_m, u->alt_m, p.intensity});
    // Survey-style: a float file relative to a stated offset.
    utm_offset.push_back({u->easting_m - offset.x(), u->northing_m - offset.y(), u->alt_m - offset.z(), p.intensity});
  }
  write_pcd(dir.file("enu.pcd"), enu, true);
  write_pcd(dir.file("utm.pcd"), utm_double, true);
  write_pcd(dir.file("utm_offset.pcd"), utm_offset, false);  // float is enough beside an offset

  auto store = open_db(dir);
  ASSERT_TRUE(import_file(*store, dir.file("enu.pcd"), enu_settings("enu")).ok());
  ImportSettings u = enu_settings("utm");
  u.frame = InputFrame::kUtm;
  u.utm_zone = zone;
  auto r1 = import_file(*store, dir.file("utm.pcd"), u);
  ASSERT_TRUE(r1.ok()) << r1.status();
  u.map_name = "utm_offset";
  u.offset_m = offset;
  auto r2 = import_file(*store, dir.file("utm_offset.pcd"), u);
  ASSERT_TRUE(r2.ok()) << r2.status();

  const auto reference = map_points(*store, "enu");
  ASSERT_EQ(reference.size(), enu.size());
  // Each import is within half a quantum (0.5 mm) of the true points, so two
  // imports are within one quantum (1 mm) of each other. Slack: tile-local
  // float (~2 um) and, for the float file, its coordinates of up to ~700 m
  // beside the offset (half a float ulp there: 31 um).
  const auto truth = sorted(enu);
  for (const auto& [map, slack_m] : {std::pair<const char*, double>{"utm", 1e-5}, {"utm_offset", 4e-5}}) {
    SCOPED_TRACE(map);
    const auto points = map_points(*store, map);
    expect_same_cloud(truth, points, 0.0005 + slack_m);
    expect_same_cloud(reference, points, 0.001 + slack_m);
  }
  // And the UTM export of the ENU map gives the UTM points back.
  ExportSettings es;
  es.map_name = "enu";
  es.frame = ExportFrame::kUtm;
  auto ex = export_map(*store, dir.file("back_utm.pcd"), es);
  ASSERT_TRUE(ex.ok()) << ex.status();
  EXPECT_TRUE(ex->double_xyz);
  EXPECT_EQ(ex->utm_zone, zone);
  auto back = PcdStreamReader::open(dir.file("back_utm.pcd"));
  ASSERT_TRUE(back.ok());
  auto pts = read_all(**back);
  ASSERT_TRUE(pts.ok());
  expect_same_cloud(sorted(utm_double), sorted(*pts), 0.001);
}

struct Snapshot {
  std::vector<MapInfo> maps;
  std::vector<std::pair<std::string, std::int64_t>> revisions;
  std::vector<std::string> heads;
};

Snapshot snapshot(TileStore& store) {
  Snapshot s;
  auto maps = store.list_maps();
  EXPECT_TRUE(maps.ok());
  s.maps = *maps;
  for (const MapInfo& m : s.maps) {
    s.revisions.emplace_back(m.name, store.current_revision(m.id).value());
    const auto heads = store.list_heads(m.id, std::nullopt);
    EXPECT_TRUE(heads.ok());
    for (const auto& h : heads.value()) {
      s.heads.push_back(m.name + std::to_string(h.key.ix) + "," + std::to_string(h.key.iy) + "v" +
                        std::to_string(h.version) + h.content_hash);
    }
  }
  return s;
}

TEST(MapImportExport, BadFilesLeaveTheDatabaseUntouched) {
  ScratchDir dir;
  auto store = open_db(dir);
  const auto good = testing::street_corner_points(3000, -50.0, -50.0, 100.0, 4);
  write_pcd(dir.file("good.pcd"), good, false);
  ASSERT_TRUE(import_file(*store, dir.file("good.pcd"), enu_settings()).ok());
  const Snapshot before = snapshot(*store);
  ASSERT_EQ(before.maps.size(), 1u);

  // An infinite coordinate at the very end, after every tile got points.
  auto with_inf = testing::street_corner_points(3000, -50.0, -50.0, 100.0, 5);
  with_inf.back().y = std::numeric_limits<double>::infinity();
  write_pcd(dir.file("inf.pcd"), with_inf, false);
  // A file cut short in the middle of its data.
  write_pcd(dir.file("cut.pcd"), good, false);
  std::filesystem::resize_file(dir.file("cut.pcd"), std::filesystem::file_size(dir.file("cut.pcd")) - 100);
  // A header whose POINTS disagrees with WIDTH * HEIGHT, and one without z.
  testing::write_text(
      dir.file("lie.pcd"),
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 3\nDATA ascii\n1 2 3\n4 5 6\n7 8 9\n");
  testing::write_text(dir.file("noz.pcd"), "FIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 1\nDATA ascii\n1 2\n");
  // More ascii rows than declared: the last tile's data is the lie.
  testing::write_text(dir.file("extra.pcd"),
                      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n300 300 3\n");

  for (const char* name : {"inf.pcd", "cut.pcd", "lie.pcd", "noz.pcd", "extra.pcd"}) {
    for (const char* map : {"m", "fresh"}) {  // an existing map and one the import would create
      auto r = import_file(*store, dir.file(name), enu_settings(map));
      EXPECT_FALSE(r.ok()) << name << " into " << map << " was accepted";
      const Snapshot after = snapshot(*store);
      EXPECT_EQ(after.maps.size(), before.maps.size()) << name;
      EXPECT_EQ(after.revisions, before.revisions) << name;
      EXPECT_EQ(after.heads, before.heads) << name;
    }
  }
}

// What SIGINT / SIGTERM do to `fleetmap import` (its handler raises the
// flag): the import ends at the next chunk or tile, nothing is written and
// its spill files are gone.
TEST(MapImportExport, AStopRequestEndsTheImportCleanly) {
  ScratchDir dir;
  auto store = open_db(dir);
  const auto pts = testing::street_corner_points(5000, -50.0, -50.0, 100.0, 6);
  write_pcd(dir.file("cloud.pcd"), pts, false);
  const std::filesystem::path spill = dir.path() / "spill";
  std::filesystem::create_directories(spill);
  for (const int stop_after_polls : {3, 12}) {  // 10 chunks are read, then 25 tiles written
    ImportSettings s = enu_settings();
    s.chunk_points = 500;
    s.partition.memory_budget_bytes = 1000 * TilePartitioner::kRecordBytes;  // spills
    s.partition.temp_dir = spill.string();
    int polls = 0;
    s.stop_requested = [&] { return ++polls > stop_after_polls; };
    auto r = import_file(*store, dir.file("cloud.pcd"), s);
    ASSERT_FALSE(r.ok()) << "stop after " << stop_after_polls;
    EXPECT_EQ(r.status().code(), StatusCode::kAborted) << r.status();
    EXPECT_GT(polls, stop_after_polls);
    EXPECT_TRUE(std::filesystem::is_empty(spill));
    auto maps = store->list_maps();
    ASSERT_TRUE(maps.ok());
    for (const MapInfo& m : *maps) {
      auto heads = store->list_heads(m.id, std::nullopt);
      ASSERT_TRUE(heads.ok());
      EXPECT_TRUE(heads->empty()) << "stop after " << stop_after_polls;
    }
  }
}

// A failed import of a new map into a database that holds another: the
// database is as before, with no empty map left for later commands to find
// (issue 17). The stop lands while tiles are written, after the map existed.
TEST(MapImportExport, AFailedImportOfANewMapLeavesAnExistingDatabaseAsItWas) {
  ScratchDir dir;
  auto store = open_db(dir);
  write_pcd(dir.file("base.pcd"), testing::street_corner_points(2000, 0.0, 0.0, 40.0, 3), false);
  auto base = import_file(*store, dir.file("base.pcd"), enu_settings("base"));
  ASSERT_TRUE(base.ok()) << base.status();
  const std::int64_t base_revision = *store->current_revision(base->map.id);
  const std::size_t base_tiles = store->list_heads(base->map.id, std::nullopt)->size();

  write_pcd(dir.file("cloud.pcd"), testing::street_corner_points(5000, -50.0, -50.0, 100.0, 6), false);
  ImportSettings s = enu_settings("new");
  s.chunk_points = 500;  // 10 chunks are read, then tiles are written
  int polls = 0;
  s.stop_requested = [&] { return ++polls > 12; };
  auto r = import_file(*store, dir.file("cloud.pcd"), s);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kAborted) << r.status();
  EXPECT_EQ(store->map_info("new").status().code(), StatusCode::kNotFound);
  auto maps = store->list_maps();
  ASSERT_TRUE(maps.ok());
  ASSERT_EQ(maps->size(), 1u);
  EXPECT_EQ((*maps)[0].name, "base");
  EXPECT_EQ(*store->current_revision(base->map.id), base_revision);
  EXPECT_EQ(store->list_heads(base->map.id, std::nullopt)->size(), base_tiles);

  // The same import, not stopped, then succeeds under the same name.
  s.stop_requested = nullptr;
  auto again = import_file(*store, dir.file("cloud.pcd"), s);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_TRUE(again->map_created);
  EXPECT_EQ(again->revision_before, 0);
  EXPECT_EQ(again->revision_after, static_cast<std::int64_t>(again->tiles_created));
}

TEST(MapImportExport, NanPointsAreSkippedAndCounted) {
  ScratchDir dir;
  auto pts = testing::street_corner_points(1000, 0.0, 0.0, 30.0, 6);
  for (int i = 0; i < 1000; i += 10) pts[i].x = std::nan("");
  write_pcd(dir.file("nan.pcd"), pts, false);
  auto store = open_db(dir);
  auto r = import_file(*store, dir.file("nan.pcd"), enu_settings());
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->points_read, 1000u);
  EXPECT_EQ(r->points_skipped_nan, 100u);
  EXPECT_EQ(r->points_stored, 900u);
}

TEST(MapImportExport, OriginIsFixedByTheFirstImport) {
  ScratchDir dir;
  write_pcd(dir.file("a.pcd"), testing::street_corner_points(500, 0.0, 0.0, 30.0, 7), false);
  auto store = open_db(dir);
  ImportSettings no_origin;
  no_origin.map_name = "m";
  EXPECT_EQ(import_file(*store, dir.file("a.pcd"), no_origin).status().code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(import_file(*store, dir.file("a.pcd"), enu_settings()).ok());
  ImportSettings moved = enu_settings();
  moved.origin->lat_deg += 1e-6;  // 11 cm away
  auto refused = import_file(*store, dir.file("a.pcd"), moved);
  EXPECT_EQ(refused.status().code(), StatusCode::kFailedPrecondition) << refused.status();
  ImportSettings other_tiles = enu_settings();
  other_tiles.tile_size_m = 50.0;
  EXPECT_EQ(import_file(*store, dir.file("a.pcd"), other_tiles).status().code(), StatusCode::kFailedPrecondition);
  // Omitting the origin later means "the map's".
  EXPECT_TRUE(import_file(*store, dir.file("a.pcd"), no_origin).ok());
}

TEST(MapImportExport, ReimportChangesNothingAndMergeAddsPoints) {
  ScratchDir dir;
  write_pcd(dir.file("a.pcd"), testing::street_corner_points(4000, -20.0, -20.0, 40.0, 8), false);
  auto store = open_db(dir);
  auto first = import_file(*store, dir.file("a.pcd"), enu_settings());
  ASSERT_TRUE(first.ok()) << first.status();
  // A tiny budget: spilled and merged, yet the very same blobs (sorted tiles).
  ImportSettings spilled = enu_settings();
  spilled.partition.memory_budget_bytes = 200 * TilePartitioner::kRecordBytes;
  spilled.partition.temp_dir = dir.path().string();
  auto again = import_file(*store, dir.file("a.pcd"), spilled);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->partition.runs_spilled, 20u);
  EXPECT_EQ(again->tiles_unchanged, first->tiles_created);
  EXPECT_EQ(again->tiles_created + again->tiles_updated, 0u);
  EXPECT_EQ(again->revision_after, first->revision_after);

  ImportSettings merge = enu_settings();
  merge.merge_existing = true;
  auto merged = import_file(*store, dir.file("a.pcd"), merge);
  ASSERT_TRUE(merged.ok()) << merged.status();
  EXPECT_EQ(merged->tiles_updated, first->tiles_created);
  EXPECT_EQ(merged->points_stored, 8000u);
  const MapInfo m = store->map_info("m").value();
  const auto h = store->history(m.id, TileKey{0, 0}).value();
  ASSERT_EQ(h.size(), 2u);
  EXPECT_EQ(h[1].parent_version, std::optional<std::int64_t>(1));
  EXPECT_EQ(h[1].point_count, 2 * h[0].point_count);
}

TEST(MapImportExport, EachTileKeepsTheSurveyViewpointsThatReachIt) {
  // Street corner points over tiles (-1..1, -1..1) of 20 m; the survey
  // drove east along y = 5 from x = -15 to 15, keeping returns to 12 m.
  ScratchDir dir;
  write_pcd(dir.file("a.pcd"), testing::street_corner_points(4000, -20.0, -20.0, 40.0, 8), false);
  std::vector<SurveyViewpoint> path;
  for (double x = -15.0; x <= 15.0; x += 0.5) path.push_back({{x, 5.0, 1.8}, 12.0});
  ImportSettings s = enu_settings();
  s.viewpoints = std::make_shared<const SurveyViewpoints>(SurveyViewpoints::create(path).value());
  s.viewpoints_per_tile = 16;
  auto store = open_db(dir);
  ASSERT_TRUE(import_file(*store, dir.file("a.pcd"), s).ok());
  auto source = StoreTileSource::open(std::shared_ptr<TileStore>(store.get(), [](TileStore*) {}), "m");
  ASSERT_TRUE(source.ok());
  // Tile (0,0) spans x, y in [0, 20): every viewpoint with x >= -12 reaches it.
  auto near = (*source)->fetch(TileKey{0, 0});
  ASSERT_TRUE(near.ok());
  const auto& seen_from = (*near)->cloud.viewpoints;
  ASSERT_EQ(seen_from.size(), 16u);  // thinned from 55, evenly, first and last kept
  EXPECT_NEAR(seen_from.front().x_m, -12.0f, 1e-3);
  EXPECT_NEAR(seen_from.back().x_m, 15.0f, 1e-3);
  for (std::size_t k = 1; k < seen_from.size(); ++k) EXPECT_GT(seen_from[k].x_m, seen_from[k - 1].x_m);
  EXPECT_NEAR(seen_from.front().y_m, 5.0f, 1e-3);  // relative to the tile origin (0, 0)
  EXPECT_EQ(seen_from.front().max_range_m, 12.0f);
  // Tile (-1,-1) spans x, y in [-20, 0): 5 m south of the path, reached
  // from x = -15 up to x = 10.5 (sqrt(12^2 - 5^2) = 10.9 east of its edge).
  auto south = (*source)->fetch(TileKey{-1, -1});
  ASSERT_TRUE(south.ok());
  ASSERT_EQ((*south)->cloud.viewpoints.size(), 16u);
  EXPECT_NEAR((*south)->cloud.viewpoints.front().x_m, 5.0f, 1e-3);  // origin (-20, -20)
  EXPECT_NEAR((*south)->cloud.viewpoints.front().y_m, 25.0f, 1e-3);
  EXPECT_NEAR((*south)->cloud.viewpoints.back().x_m, 30.5f, 1e-3);
  // Merging another import keeps what the stored tile was seen from.
  ImportSettings merge = enu_settings();
  merge.merge_existing = true;
  ASSERT_TRUE(import_file(*store, dir.file("a.pcd"), merge).ok());
  auto merged = StoreTileSource::open(std::shared_ptr<TileStore>(store.get(), [](TileStore*) {}), "m");
  ASSERT_TRUE(merged.ok());
  EXPECT_EQ((*merged)->fetch(TileKey{0, 0}).value()->cloud.viewpoints.size(), 16u);
  // Without viewpoints a tile says nothing of its survey.
  auto bare = open_db(dir, "bare.db");
  ASSERT_TRUE(import_file(*bare, dir.file("a.pcd"), enu_settings()).ok());
  auto bare_source = StoreTileSource::open(std::shared_ptr<TileStore>(bare.get(), [](TileStore*) {}), "m");
  EXPECT_TRUE((*bare_source)->fetch(TileKey{0, 0}).value()->cloud.viewpoints.empty());
}

TEST(MapImportExport, VoxelImportKeepsOnePointPerVoxel) {
  ScratchDir dir;
  write_pcd(dir.file("a.pcd"), testing::street_corner_points(20000, 0.0, 0.0, 20.0, 12), false);
  auto store = open_db(dir);
  ImportSettings s = enu_settings();
  s.voxel_m = 1.0;
  auto r = import_file(*store, dir.file("a.pcd"), s);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_LT(r->points_stored, r->points_read);
  std::set<std::tuple<long, long, long>> voxels;
  for (const auto& p : map_points(*store, "m")) {
    EXPECT_TRUE(
        voxels.insert({std::lround(std::floor(p[0])), std::lround(std::floor(p[1])), std::lround(std::floor(p[2]))})
            .second)
        << "two points in the voxel of " << p[0] << "," << p[1] << "," << p[2];
  }
  EXPECT_EQ(voxels.size(), r->points_stored);
}

TEST(MapImportExport, BoxAndLatLonExportsKeepExactlyThePointsInside) {
  ScratchDir dir;
  const auto pts = testing::street_corner_points(8000, -100.0, -100.0, 200.0, 13);
  write_pcd(dir.file("a.pcd"), pts, true);
  auto store = open_db(dir);
  ASSERT_TRUE(import_file(*store, dir.file("a.pcd"), enu_settings()).ok());
  const auto stored = map_points(*store, "m");

  ExportSettings box;
  box.map_name = "m";
  box.box_m = Box2d{-33.3, -10.0, 41.7, 55.5};
  auto r = export_map(*store, dir.file("box.pcd"), box);
  ASSERT_TRUE(r.ok()) << r.status();
  const auto expected =
      std::count_if(stored.begin(), stored.end(), [&](const auto& p) { return box.box_m->contains(p[0], p[1]); });
  EXPECT_EQ(r->points_written, static_cast<std::uint64_t>(expected));
  EXPECT_GT(expected, 100);

  auto frame = MapFrame::create(kOrigin);
  const Wgs84 sw = frame->to_wgs84({-60.0, -70.0, 0.0}), ne = frame->to_wgs84({20.0, 30.0, 0.0});
  ExportSettings ll;
  ll.map_name = "m";
  ll.box_latlon = LatLonBox{ne.lat_deg, sw.lon_deg, sw.lat_deg, ne.lon_deg};  // corners in any order
  auto r2 = export_map(*store, dir.file("ll.pcd"), ll);
  ASSERT_TRUE(r2.ok()) << r2.status();
  const auto expected_ll = std::count_if(stored.begin(), stored.end(), [&](const auto& p) {
    const Wgs84 g = frame->to_wgs84({p[0], p[1], p[2]});
    return g.lat_deg >= sw.lat_deg && g.lat_deg < ne.lat_deg && g.lon_deg >= sw.lon_deg && g.lon_deg < ne.lon_deg;
  });
  EXPECT_EQ(r2->points_written, static_cast<std::uint64_t>(expected_ll));
  EXPECT_GT(expected_ll, 100);

  ExportSettings missing;
  missing.map_name = "nope";
  EXPECT_EQ(export_map(*store, dir.file("n.pcd"), missing).status().code(), StatusCode::kNotFound);
  EXPECT_FALSE(std::filesystem::exists(dir.file("n.pcd")));
}

TEST(StoreTileSource, FetchesDecodedHeadsWithValidity) {
  ScratchDir dir;
  write_pcd(dir.file("a.pcd"), testing::street_corner_points(2000, 0.0, 0.0, 39.0, 14), false);
  std::shared_ptr<TileStore> store = open_db(dir);
  ASSERT_TRUE(import_file(*store, dir.file("a.pcd"), enu_settings()).ok());
  auto source = StoreTileSource::open(store, "m");
  ASSERT_TRUE(source.ok()) << source.status();
  auto keys = (*source)->keys_in(TileKeyRange{{0, 0}, {1, 1}});
  ASSERT_TRUE(keys.ok());
  EXPECT_EQ(keys->size(), 4u);
  ASSERT_TRUE(store->put_validity((*source)->map().id, TileValidity{TileKey{1, 1}, 0.25, true, "{}", 0}).ok());
  auto tile = (*source)->fetch(TileKey{1, 1});
  ASSERT_TRUE(tile.ok()) << tile.status();
  EXPECT_EQ((*tile)->cloud.key, (TileKey{1, 1}));
  EXPECT_EQ((*tile)->cloud.points.size(), (*tile)->info.point_count);
  ASSERT_TRUE((*tile)->validity.has_value());
  EXPECT_DOUBLE_EQ((*tile)->validity->score, 0.25);
  auto plain = (*source)->fetch(TileKey{0, 0});
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE((*plain)->validity.has_value());
  EXPECT_EQ((*source)->fetch(TileKey{7, 7}).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(StoreTileSource::open(store, "nope").status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace fleetmap
