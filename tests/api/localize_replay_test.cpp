// Issue 5's promise, end to end: "a replay against the server gives the same
// trajectory as against the database file". A tiny simulated dataset (the
// settings of tests/sim/simulation_determinism_test.cpp: a one-block district,
// 6 s of driving) has its prior map imported into a SQLite store; the NDT++
// localizer then replays the dataset three times:
//   1. on a StoreTileSource over the store (what `localize --db` does),
//   2. on a TileClient against a real ApiServer over the same store, with a
//      reader token and a disk cache (what `localize --server` does),
//   3. on a new TileClient over that disk cache after the server is gone
//      (offline mode: the robot keeps localizing on cached tiles).
// All three trajectories must be identical, pose for pose, bit for bit.
//
// The matcher runs on one thread here: its parallel reduction sums partial
// results in an order that depends on the scheduler, which would perturb the
// last bits between any two runs, whatever the tile source.
#include <cmath>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include "api/tile_client.hpp"
#include "localizer/localizer_pipeline.hpp"
#include "mapserver/map_importer.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "mapserver/store_tile_source.hpp"
#include "tests/api/api_test_support.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/sensor_csv.hpp"
#include "tools/sim/dataset_simulation.hpp"

namespace fleetmap::api {
namespace {

using testing::RunningServer;
using testing::TempDir;

constexpr const char* kMapName = "sim";

sim::SimulationSettings tiny_simulation(const std::string& out) {
  sim::SimulationSettings s;
  s.out_dir = out;
  s.seed = 5;
  s.world_seed = 3;
  s.max_threads = 2;
  s.world.loop_blocks_x = 1;
  s.world.loop_blocks_y = 1;
  s.world.margin_blocks = 1;
  s.world.loop_length_m = 320.0;
  s.world.uniform_street_blocks = 1;
  s.trajectory.duration_s = 6.0;
  s.trajectory.start_dwell_s = 1.0;
  s.survey.sweep_spacing_m = 8.0;
  s.survey.voxel_m = 0.3;
  s.write_truth_scene = false;  // not needed: no evaluation against the scene
  return s;
}

struct Replay {
  std::vector<PoseEstimate> estimates;
  MapWindowStatus map;
};

// The replay loop of `fleetmap localize` (tools/cmd_localize.cpp): the
// dataset's messages in stamp order, scans delivered when complete.
Result<Replay> replay(const std::string& dataset_dir, TileSource& tiles) {
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(dataset_dir));
  const dataset::DatasetMetadata& meta = reader.metadata();
  FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(meta.origin));
  LocalizerSettings settings;
  settings.method = LocalizerMethod::kNdtPlusPlus;
  settings.T_base_imu = meta.imu_to_base.as_isometry();
  settings.T_base_lidar = meta.lidar_to_base.as_isometry();
  settings.sweep_period_s = meta.lidar.sweep_period_s;
  settings.ndt.num_threads = 1;
  FLEETMAP_ASSIGN_OR_RETURN(auto localizer, Localizer::create(settings, frame, &tiles));

  dataset::StreamOptions options;
  options.scans_at_sweep_end = true;
  auto stream = reader.stream(options);
  dataset::SensorMessage message;
  Replay out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(bool more, stream->next(&message));
    if (!more) break;
    if (auto* imu = std::get_if<ImuSample>(&message)) {
      FLEETMAP_RETURN_IF_ERROR(localizer->on_imu(*imu));
    } else if (auto* gnss = std::get_if<GnssFix>(&message)) {
      FLEETMAP_RETURN_IF_ERROR(localizer->on_gnss(*gnss));
    } else if (auto* wheel = std::get_if<WheelSpeed>(&message)) {
      FLEETMAP_RETURN_IF_ERROR(localizer->on_wheel(*wheel));
    } else if (auto* scan = std::get_if<LidarScan>(&message)) {
      FLEETMAP_RETURN_IF_ERROR(localizer->on_scan(*scan));
    }
    for (const PoseEstimate& e : localizer->take_estimates()) out.estimates.push_back(e);
  }
  out.map = localizer->map_status();
  return out;
}

std::size_t count_tracking(const Replay& r) {
  std::size_t n = 0;
  for (const PoseEstimate& e : r.estimates) n += e.status == LocalizerStatus::kTracking ? 1 : 0;
  return n;
}

// Exact equality: the same tiles must give the same floating-point path.
void expect_same_trajectory(const Replay& expected, const Replay& actual, const char* what) {
  ASSERT_EQ(expected.estimates.size(), actual.estimates.size()) << what;
  for (std::size_t i = 0; i < expected.estimates.size(); ++i) {
    const PoseEstimate& a = expected.estimates[i];
    const PoseEstimate& b = actual.estimates[i];
    SCOPED_TRACE(std::string(what) + ", output " + std::to_string(i));
    ASSERT_EQ(a.stamp_s, b.stamp_s);
    ASSERT_EQ(a.position_m.x(), b.position_m.x());
    ASSERT_EQ(a.position_m.y(), b.position_m.y());
    ASSERT_EQ(a.position_m.z(), b.position_m.z());
    ASSERT_EQ(a.orientation.coeffs(), b.orientation.coeffs());
    ASSERT_EQ(a.status, b.status);
    ASSERT_EQ(a.flags, b.flags);
    ASSERT_EQ(a.ndt_iterations, b.ndt_iterations);
    ASSERT_EQ(a.ndt_score, b.ndt_score);
  }
}

TEST(LocalizeReplay, ServerClientAndOfflineCacheGiveTheDatabaseTrajectory) {
  TempDir dir;
  const std::string dataset_dir = dir.file("dataset");
  auto simulated = sim::run_simulation(tiny_simulation(dataset_dir));
  ASSERT_TRUE(simulated.ok()) << simulated.status();
  ASSERT_GT(simulated->prior_map_points, 0u);

  // The dataset's prior map into a store, as `fleetmap import --dataset` does.
  auto opened = open_store(dir.file("map.db"));
  ASSERT_TRUE(opened.ok()) << opened.status();
  std::shared_ptr<TileStore> store(std::move(*opened));
  {
    auto meta = dataset::read_dataset_metadata(dataset_dir);
    ASSERT_TRUE(meta.ok()) << meta.status();
    auto points = PcdStreamReader::open(dataset_dir + "/" + dataset::files::kPriorMap);
    ASSERT_TRUE(points.ok()) << points.status();
    ImportSettings import;
    import.map_name = kMapName;
    import.origin = meta->origin;
    auto imported = import_points(*store, **points, import);
    ASSERT_TRUE(imported.ok()) << imported.status();
    ASSERT_GT(imported->tiles_created, 1u);
  }
  auto reader_secret = generate_token_secret();
  ASSERT_TRUE(reader_secret.ok());
  {
    ApiToken token;
    token.name = "robot-replay";
    token.role = Role::kReader;
    token.secret_sha256_hex = hash_token_secret(*reader_secret);
    ASSERT_TRUE(store->add_token(token).ok());
  }

  // 1. Straight from the database.
  auto store_source = StoreTileSource::open(store, kMapName);
  ASSERT_TRUE(store_source.ok()) << store_source.status();
  auto from_db = replay(dataset_dir, **store_source);
  ASSERT_TRUE(from_db.ok()) << from_db.status();
  // The map was really used: tiles loaded and most scans matched.
  ASSERT_GT(from_db->map.loads, 0u);
  ASSERT_GT(count_tracking(*from_db), from_db->estimates.size() / 2);

  // 2. Through the server (token required: reads are not open).
  const std::string cache_dir = dir.file("tile_cache");
  {
    RunningServer server(store, ApiServerSettings{});
    TileClientSettings settings;
    settings.server_url = server.url();
    settings.map_name = kMapName;
    settings.token = *reader_secret;
    settings.disk_cache_dir = cache_dir;
    auto client = TileClient::connect(settings);
    ASSERT_TRUE(client.ok()) << client.status();
    auto from_server = replay(dataset_dir, **client);
    ASSERT_TRUE(from_server.ok()) << from_server.status();
    const TileClientStats stats = (*client)->stats();
    EXPECT_GT(stats.downloads, 0u);
    EXPECT_LE(stats.downloads, from_db->map.loads) << "a tile is downloaded once, then served from memory";
    EXPECT_EQ(stats.failures, 0u);
    EXPECT_FALSE((*client)->degraded());
    expect_same_trajectory(*from_db, *from_server, "server");

    // Without the token the server refuses, and the client says why.
    settings.token.clear();
    settings.disk_cache_dir.clear();
    auto anonymous = TileClient::connect(settings);
    EXPECT_FALSE(anonymous.ok());
  }

  // 3. The server is gone: a fresh client starts offline on the disk cache.
  {
    TileClientSettings settings;
    settings.server_url = "http://127.0.0.1:1";  // nothing listens there
    settings.map_name = kMapName;
    settings.disk_cache_dir = cache_dir;
    settings.max_attempts = 1;
    auto client = TileClient::connect(settings);
    ASSERT_TRUE(client.ok()) << client.status();
    EXPECT_TRUE((*client)->degraded());
    auto offline = replay(dataset_dir, **client);
    ASSERT_TRUE(offline.ok()) << offline.status();
    EXPECT_GT((*client)->stats().disk_hits, 0u);
    EXPECT_EQ((*client)->stats().downloads, 0u);
    expect_same_trajectory(*from_db, *offline, "offline cache");
  }
}

}  // namespace
}  // namespace fleetmap::api
