// The whole simulator pipeline (world -> survey -> sensors -> scans ->
// dataset) is deterministic: the same seeds and switches give the same
// bytes, whatever the thread count; a different run seed changes the
// sensors but not the world or the map. Uses a small district and a coarse
// survey so that it runs in seconds.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "mapserver/survey_viewpoints.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/sim/dataset_simulation.hpp"

namespace fleetmap::sim {
namespace {

std::string scratch(const std::string& name) {
  const auto p = std::filesystem::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "sim" / name;
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p.parent_path());
  return p.string();
}

std::string file_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  in.seekg(0, std::ios::end);
  std::string s(static_cast<std::size_t>(in.tellg()), '\0');
  in.seekg(0);
  in.read(s.data(), static_cast<std::streamsize>(s.size()));
  return s;
}

SimulationSettings small_settings(const std::string& out, int threads) {
  SimulationSettings s;
  s.out_dir = out;
  s.seed = 5;
  s.world_seed = 3;
  s.max_threads = threads;
  s.world.loop_blocks_x = 1;
  s.world.loop_blocks_y = 1;
  s.world.margin_blocks = 1;
  s.world.loop_length_m = 320.0;
  s.world.uniform_street_blocks = 1;
  s.trajectory.duration_s = 6.0;
  s.trajectory.start_dwell_s = 1.0;
  s.survey.sweep_spacing_m = 8.0;
  s.survey.voxel_m = 0.3;
  s.scenario.start_clearance_m = 20.0;
  s.scenario.min_gap_m = 10.0;
  s.scenario.corrupt_length_m = 20.0;
  s.scenario.change_length_m = 15.0;
  s.corrupt_regions = 1;
  s.changed_regions = 1;
  return s;
}

TEST(SimulationDeterminism, SameSeedsGiveTheSameBytes) {
  const std::string a = scratch("det_a"), b = scratch("det_b");
  auto ra = run_simulation(small_settings(a, 1));
  ASSERT_TRUE(ra.ok()) << ra.status();
  auto rb = run_simulation(small_settings(b, 2));
  ASSERT_TRUE(rb.ok()) << rb.status();
  EXPECT_EQ(ra->scans, 60u);
  EXPECT_GT(ra->scan_points, 60u * 5000u);
  std::size_t files = 0;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(a)) {
    if (!entry.is_regular_file()) continue;
    const auto rel = std::filesystem::relative(entry.path(), a);
    ASSERT_TRUE(std::filesystem::exists(std::filesystem::path(b) / rel)) << rel;
    EXPECT_TRUE(file_bytes(entry.path()) == file_bytes(std::filesystem::path(b) / rel)) << rel << " differs";
    ++files;
  }
  EXPECT_EQ(files, 14u);  // every file of the layout, truth and survey viewpoints included

  // The result is a valid dataset.
  auto reader = dataset::DatasetReader::open(a);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ(reader->scans().size(), 60u);
  EXPECT_TRUE(reader->prior_map_header().has_value());
  EXPECT_TRUE(reader->truth_regions_json().has_value());
  EXPECT_EQ(reader->metadata().scenario.corrupt_regions, 1);
}

TEST(SimulationDeterminism, RunSeedChangesSensorsNotTheMap) {
  const std::string a = scratch("seed_a"), b = scratch("seed_b");
  SimulationSettings sa = small_settings(a, 2), sb = small_settings(b, 2);
  sa.write_truth_scene = sb.write_truth_scene = false;
  sb.seed = 6;
  ASSERT_TRUE(run_simulation(sa).ok());
  ASSERT_TRUE(run_simulation(sb).ok());
  EXPECT_TRUE(file_bytes(a + "/prior_map.pcd") == file_bytes(b + "/prior_map.pcd"));
  EXPECT_TRUE(file_bytes(a + "/truth/regions.json") == file_bytes(b + "/truth/regions.json"));
  EXPECT_TRUE(file_bytes(a + "/ground_truth.csv") == file_bytes(b + "/ground_truth.csv"));
  EXPECT_FALSE(file_bytes(a + "/imu.csv") == file_bytes(b + "/imu.csv"));
  EXPECT_FALSE(file_bytes(a + "/gnss.csv") == file_bytes(b + "/gnss.csv"));
  EXPECT_FALSE(file_bytes(a + "/scans.bin") == file_bytes(b + "/scans.bin"));
}

TEST(SimulationDeterminism, SurveyPoseErrorMovesTheMapButNotTheTruthScene) {
  // No regions: the prior map and the truth scene survey the same world.
  auto settings = [](const std::string& out, double drift_m, double jitter_m, double jitter_deg) {
    SimulationSettings s = small_settings(out, 2);
    s.corrupt_regions = s.changed_regions = 0;
    s.moving_actors = false;
    s.trajectory.duration_s = 2.0;
    s.survey.pose_drift_m = drift_m;
    s.survey.pose_jitter_m = jitter_m;
    s.survey.pose_jitter_deg = jitter_deg;
    return s;
  };
  const std::string exact = scratch("pose_exact"), drift = scratch("pose_drift"), drift2 = scratch("pose_drift2");
  ASSERT_TRUE(run_simulation(settings(exact, 0.0, 0.0, 0.0)).ok());
  ASSERT_TRUE(run_simulation(settings(drift, 0.04, 0.01, 0.05)).ok());
  auto one_thread = settings(drift2, 0.04, 0.01, 0.05);
  one_thread.max_threads = 1;
  ASSERT_TRUE(run_simulation(one_thread).ok());
  EXPECT_TRUE(file_bytes(exact + "/prior_map.pcd") == file_bytes(exact + "/truth/current_scene.pcd"));
  EXPECT_FALSE(file_bytes(exact + "/prior_map.pcd") == file_bytes(drift + "/prior_map.pcd"));
  // The truth scene is surveyed from the true poses whatever the map's error.
  EXPECT_TRUE(file_bytes(exact + "/truth/current_scene.pcd") == file_bytes(drift + "/truth/current_scene.pcd"));
  // And the erroneous map is as deterministic as the rest.
  EXPECT_TRUE(file_bytes(drift + "/prior_map.pcd") == file_bytes(drift2 + "/prior_map.pcd"));
  // The survey's viewpoints are the poses the map was registered with: the
  // exact ones without pose error, the erroneous ones with it.
  auto exact_views = SurveyViewpoints::load_csv(exact + "/prior_map_viewpoints.csv");
  auto drift_views = SurveyViewpoints::load_csv(drift + "/prior_map_viewpoints.csv");
  ASSERT_TRUE(exact_views.ok()) << exact_views.status().to_string();
  ASSERT_TRUE(drift_views.ok()) << drift_views.status().to_string();
  EXPECT_GT(exact_views->size(), 10u);
  EXPECT_EQ(exact_views->size(), drift_views->size());
  EXPECT_FALSE(file_bytes(exact + "/prior_map_viewpoints.csv") == file_bytes(drift + "/prior_map_viewpoints.csv"));
  EXPECT_TRUE(file_bytes(drift + "/prior_map_viewpoints.csv") == file_bytes(drift2 + "/prior_map_viewpoints.csv"));
}

}  // namespace
}  // namespace fleetmap::sim
