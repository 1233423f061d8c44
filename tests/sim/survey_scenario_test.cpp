#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "tests/sim/sim_test_util.hpp"
#include "tools/sim/scenario.hpp"
#include "tools/sim/survey.hpp"

namespace fleetmap::sim {
namespace {

using testing::build_caster;
using testing::small_world;

// A light survey for tests: fewer beams and columns, sparser sweeps.
SurveyConfig test_survey() {
  SurveyConfig s;
  s.lidar = make_uniform_lidar("test-16", 16, -25.0, 15.0, 720, 10.0, 80.0, 0.01);
  s.sweep_spacing_m = 6.0;
  s.voxel_m = 0.2;
  s.max_range_m = 40.0;
  return s;
}

class SimSurvey : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    world_ = new World(small_world(21));
    caster_ = new RayCaster(build_caster(*world_));
    auto map = run_survey_to_vector(*caster_, *world_, test_survey(), &stats_);
    ASSERT_TRUE(map.ok()) << map.status();
    map_ = new std::vector<MapPoint>(std::move(map).value());
  }
  static void TearDownTestSuite() {
    delete map_;
    delete caster_;
    delete world_;
  }
  static World* world_;
  static RayCaster* caster_;
  static std::vector<MapPoint>* map_;
  static SurveyStats stats_;
};
World* SimSurvey::world_ = nullptr;
RayCaster* SimSurvey::caster_ = nullptr;
std::vector<MapPoint>* SimSurvey::map_ = nullptr;
SurveyStats SimSurvey::stats_;

TEST_F(SimSurvey, OnePointPerVoxelOnTheScannedSurfaces) {
  ASSERT_GT(map_->size(), 20000u);
  EXPECT_EQ(stats_.voxels, map_->size());
  EXPECT_GT(stats_.hits, stats_.voxels);
  const double v = test_survey().voxel_m;
  std::set<std::tuple<long, long, long>> seen;
  for (const MapPoint& p : *map_) {
    const auto key = std::make_tuple(std::lround(std::floor(p.x_m / v)), std::lround(std::floor(p.y_m / v)),
                                     std::lround(std::floor(p.z_m / v)));
    ASSERT_TRUE(seen.insert(key).second) << "two points in one voxel at " << p.x_m << " " << p.y_m << " " << p.z_m;
    ASSERT_NE(p.surface, SurfaceClass::kMovingCar);
    ASSERT_NE(p.surface, SurfaceClass::kPedestrian);
  }
  // Output is in voxel-key order (x-major).
  for (std::size_t k = 1; k < map_->size(); ++k)
    ASSERT_LE(std::floor((*map_)[k - 1].x_m / v), std::floor((*map_)[k].x_m / v));
  // Ground points lie on the ground (centroids of a 1 cm-noise survey);
  // voxels at the curb's foot also hold curb points, so allow a few outliers.
  std::size_t road = 0, on_ground = 0;
  for (const MapPoint& p : *map_) {
    if (p.surface != SurfaceClass::kRoad) continue;
    ++road;
    const double dz = std::abs(p.z_m - caster_->terrain_surface_height(p.x_m, p.y_m));
    ASSERT_LT(dz, v);
    on_ground += dz < 0.02;
  }
  EXPECT_GT(road, 2000u);
  EXPECT_GT(double(on_ground), 0.97 * road);
}

TEST_F(SimSurvey, IsDeterministicWhateverTheThreadCount) {
  // The fixture's map was made with the default arena; this one on one thread.
  Result<std::vector<MapPoint>> again = InvalidArgument("not run");
  tbb::task_arena(1).execute([&] { again = run_survey_to_vector(*caster_, *world_, test_survey()); });
  ASSERT_TRUE(again.ok());
  ASSERT_EQ(again->size(), map_->size());
  for (std::size_t k = 0; k < map_->size(); ++k) {
    ASSERT_EQ((*map_)[k].x_m, (*again)[k].x_m);
    ASSERT_EQ((*map_)[k].z_m, (*again)[k].z_m);
    ASSERT_EQ((*map_)[k].intensity, (*again)[k].intensity);
  }
}

TEST_F(SimSurvey, MovingActorsAreInScansButNotInTheMap) {
  ScenarioConfig sc;
  sc.seed = 5;
  sc.actors.car_count = 6;
  sc.actors.pedestrian_count = 20;
  auto scenario = make_scenario(*world_, sc);
  ASSERT_TRUE(scenario.ok()) << scenario.status();
  ASSERT_FALSE(scenario->actors.empty());
  // Actors at t = 0 near the route: the map has nothing inside their bodies
  // (above the ground), while a scan from the route sees them.
  std::vector<Primitive> bodies;
  actor_primitives_at(*world_, scenario->actors, 0.0, Eigen::Vector2d::Zero(), 1e9, bodies);
  ASSERT_FALSE(bodies.empty());
  for (const Primitive& b : bodies) {
    const Aabb a = primitive_bounds(b);
    for (const MapPoint& p : *map_) {
      const bool inside = p.x_m > a.min_m.x() + 0.05 && p.x_m < a.max_m.x() - 0.05 && p.y_m > a.min_m.y() + 0.05 &&
                          p.y_m < a.max_m.y() - 0.05 && p.z_m > a.min_m.z() + 0.3 && p.z_m < a.max_m.z();
      // Static things can stand where a pedestrian walks (a tree crown above
      // the head is outside the body): only the actor's own volume is checked.
      if (inside) {
        ASSERT_TRUE(is_vegetation(p.surface) || p.surface == SurfaceClass::kPole ||
                    p.surface == SurfaceClass::kTreeTrunk)
            << "map point of class " << surface_class_name(p.surface) << " inside a moving actor";
      }
    }
  }
  LidarSimulator sim(vlp16_config());
  LidarScan scan;
  std::size_t actor_returns = 0;
  for (std::size_t k = 0; k < world_->route.size(); k += 40) {
    const Eigen::Vector2d p = world_->route[k].position_m;
    const auto pose = [&](double) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translation() = Eigen::Vector3d(p.x(), p.y(), world_->ground_height(p.x(), p.y()) + 1.2);
      return T;
    };
    actor_returns +=
        sim.simulate(*caster_, &scenario->current_world, &scenario->actors, pose, 0.0, k, scan).actor_returns;
  }
  EXPECT_GT(actor_returns, 100u);
}

TEST_F(SimSurvey, CorruptedRegionsAreCorruptedAndOnlyThere) {
  ScenarioConfig sc;
  sc.seed = 9;
  sc.corrupt_count = 2;
  sc.corrupt_length_m = 30.0;
  sc.min_gap_m = 20.0;
  sc.start_clearance_m = 30.0;
  auto scenario = make_scenario(*world_, sc);
  ASSERT_TRUE(scenario.ok()) << scenario.status();
  ASSERT_EQ(scenario->corruptions.size(), 2u);
  const AffectedRegion& removed = scenario->corruptions[0];
  const AffectedRegion& noisy = scenario->corruptions[1];
  ASSERT_EQ(removed.kind, RegionKind::kCorruptRemoved);
  ASSERT_EQ(noisy.kind, RegionKind::kCorruptNoise);
  EXPECT_FALSE(removed.area.contains_xy(noisy.area.center_m));
  // Away from the start.
  EXPECT_GE(removed.route_s_m, sc.start_clearance_m);

  const MapCorruptor corruptor(scenario->corruptions, sc);
  std::vector<MapPoint> map = *map_;
  corruptor.apply(map);
  std::size_t in_removed_before = 0, in_noisy_before = 0, outside_before = 0;
  for (const MapPoint& p : *map_) {
    const Eigen::Vector3d q(p.x_m, p.y_m, p.z_m);
    in_removed_before += removed.area.contains(q);
    in_noisy_before += noisy.area.contains(q);
    outside_before += !removed.area.contains(q) && !noisy.area.contains(q);
  }
  ASSERT_GT(in_removed_before, 500u);
  ASSERT_GT(in_noisy_before, 500u);
  std::size_t in_removed_after = 0, outside_after = 0;
  for (const MapPoint& p : map) {
    in_removed_after += removed.area.contains({p.x_m, p.y_m, p.z_m});
    outside_after += !removed.area.contains({p.x_m, p.y_m, p.z_m}) && !noisy.area.contains({p.x_m, p.y_m, p.z_m});
  }
  EXPECT_EQ(in_removed_after, 0u);
  // Noise displaces points by ~corrupt_noise_std_m per axis; outside, nothing moved
  // (a few noisy points may leave their region, so count within a margin).
  EXPECT_NEAR(double(outside_after), double(outside_before), 0.02 * outside_before);
  // Ground points in the noisy region no longer lie on the ground.
  double sum2 = 0;
  std::size_t n = 0;
  for (const MapPoint& p : map) {
    if (p.surface != SurfaceClass::kRoad || !noisy.area.contains_xy({p.x_m, p.y_m})) continue;
    const double dz = p.z_m - caster_->terrain_surface_height(p.x_m, p.y_m);
    sum2 += dz * dz;
    ++n;
  }
  ASSERT_GT(n, 100u);
  EXPECT_NEAR(std::sqrt(sum2 / n), sc.corrupt_noise_std_m, 0.15 * sc.corrupt_noise_std_m);
  // Spurious points fill the noisy region's volume.
  const std::vector<MapPoint> spurious = corruptor.spurious_points();
  EXPECT_GT(spurious.size(), 1000u);
  for (const MapPoint& p : spurious) ASSERT_TRUE(noisy.area.contains({p.x_m, p.y_m, p.z_m}));
  // Chunking does not change the result.
  std::vector<MapPoint> a(map_->begin(), map_->begin() + 1000), b(map_->begin() + 1000, map_->begin() + 2000);
  std::vector<MapPoint> both(map_->begin(), map_->begin() + 2000);
  corruptor.apply(a);
  corruptor.apply(b);
  corruptor.apply(both);
  a.insert(a.end(), b.begin(), b.end());
  ASSERT_EQ(a.size(), both.size());
  for (std::size_t k = 0; k < a.size(); ++k) ASSERT_EQ(a[k].x_m, both[k].x_m);
}

// World changes packed onto the small test world's loop.
ScenarioConfig change_config(int changes, int vegetation_changes) {
  ScenarioConfig sc;
  sc.seed = 4;
  sc.change_count = changes;
  sc.vegetation_change_count = vegetation_changes;
  sc.change_length_m = 24.0;
  sc.min_gap_m = 15.0;
  sc.start_clearance_m = 20.0;
  sc.moving_actors = false;
  return sc;
}

TEST_F(SimSurvey, ChangesMakeTheMapOutdatedThere) {
  const ScenarioConfig sc = change_config(3, 0);
  auto scenario = make_scenario(*world_, sc);
  ASSERT_TRUE(scenario.ok()) << scenario.status();
  ASSERT_EQ(scenario->changes.size(), 3u);
  EXPECT_TRUE(scenario->actors.empty());
  const World& now = scenario->current_world;
  const AffectedRegion& added = scenario->changes[0];
  const AffectedRegion& removed = scenario->changes[1];
  const AffectedRegion& moved = scenario->changes[2];
  ASSERT_EQ(added.kind, RegionKind::kChangeAdded);
  ASSERT_EQ(removed.kind, RegionKind::kChangeRemoved);
  ASSERT_EQ(moved.kind, RegionKind::kChangeMoved);
  ASSERT_EQ(added.added_primitive_ids.size(), 1u);
  EXPECT_NE(now.find_primitive(added.added_primitive_ids[0]), nullptr);
  EXPECT_EQ(world_->find_primitive(added.added_primitive_ids[0]), nullptr);
  EXPECT_FALSE(removed.removed_primitive_ids.empty());
  for (std::uint32_t id : removed.removed_primitive_ids) {
    EXPECT_NE(world_->find_primitive(id), nullptr);
    EXPECT_EQ(now.find_primitive(id), nullptr);
  }
  EXPECT_FALSE(moved.added_primitive_ids.empty());
  // The truth survey of the current world differs from the prior map inside
  // the change regions: the hoarding's plane has points now and none before.
  const RayCaster now_caster = build_caster(now);
  auto truth = run_survey_to_vector(now_caster, now, test_survey());
  ASSERT_TRUE(truth.ok());
  const Primitive& hoarding = *now.find_primitive(added.added_primitive_ids[0]);
  OrientedBox2d plane;
  plane.center_m = hoarding.center_m.head<2>();
  plane.yaw_rad = hoarding.yaw_rad;
  plane.half_extent_m = {hoarding.half_extent_m.x(), 0.15};
  plane.z_min_m = hoarding.center_m.z() - hoarding.half_extent_m.z() + 0.3;
  plane.z_max_m = hoarding.center_m.z() + hoarding.half_extent_m.z();
  std::size_t before = 0, after = 0;
  for (const MapPoint& p : *map_) before += plane.contains({p.x_m, p.y_m, p.z_m});
  for (const MapPoint& p : *truth) after += plane.contains({p.x_m, p.y_m, p.z_m});
  EXPECT_GT(after, 100u);
  EXPECT_LT(before, after / 10);
  // Truth JSON names every region with its kind and corners.
  const nlohmann::json j = scenario_truth_to_json(*scenario);
  ASSERT_EQ(j["changes"].size(), 3u);
  EXPECT_EQ(j["changes"][0]["kind"], "change_added");
  EXPECT_EQ(j["changes"][0]["corners_m"].size(), 4u);
  EXPECT_EQ(j["corruptions"].size(), 0u);
}

TEST_F(SimSurvey, VegetationChangesAlterFoliageOnly) {
  ScenarioConfig sc = change_config(1, 3);
  auto scenario = make_scenario(*world_, sc);
  ASSERT_TRUE(scenario.ok()) << scenario.status();
  ASSERT_EQ(scenario->changes.size(), 1u);
  ASSERT_EQ(scenario->vegetation_changes.size(), 3u);
  const World& now = scenario->current_world;
  for (const AffectedRegion& r : scenario->vegetation_changes) {
    EXPECT_EQ(r.kind, RegionKind::kChangeVegetation);
    ASSERT_FALSE(r.added_primitive_ids.empty()) << r.description;
    for (std::uint32_t id : r.removed_primitive_ids) {
      const Primitive* before = world_->find_primitive(id);
      ASSERT_NE(before, nullptr);
      EXPECT_TRUE(is_vegetation(before->surface));
      EXPECT_EQ(now.find_primitive(id), nullptr);
    }
    for (std::size_t k = 0; k < r.added_primitive_ids.size(); ++k) {
      const Primitive* after = now.find_primitive(r.added_primitive_ids[k]);
      ASSERT_NE(after, nullptr);
      ASSERT_TRUE(after->is_permeable());
      EXPECT_TRUE(r.area.contains_xy(after->center_m.head<2>()));
      if (r.removed_primitive_ids.empty()) continue;  // a hedge planted where there was no foliage
      const Primitive& before = *world_->find_primitive(r.removed_primitive_ids[k]);
      if (after->surface == SurfaceClass::kHedge) {  // grew
        EXPECT_GT(after->half_extent_m.y(), before.half_extent_m.y() + 0.1);
        EXPECT_GT(after->half_extent_m.z(), before.half_extent_m.z() + 0.1);
      } else {  // lost its leaves
        EXPECT_EQ(after->surface, SurfaceClass::kTreeCrown);
        EXPECT_NEAR(after->extinction_per_m,
                    static_cast<double>(before.extinction_per_m) * sc.leafless_extinction_factor, 1e-5);
        EXPECT_EQ(after->half_extent_m, before.half_extent_m);
      }
    }
  }
  // Structure is untouched but for the one structural change.
  std::size_t solid_before = 0, solid_after = 0;
  for (const Primitive& p : world_->primitives) solid_before += !is_vegetation(p.surface);
  for (const Primitive& p : now.primitives) solid_after += !is_vegetation(p.surface);
  const AffectedRegion& hoarding = scenario->changes[0];
  EXPECT_EQ(solid_after, solid_before + hoarding.added_primitive_ids.size() - hoarding.removed_primitive_ids.size());
  // The truth lists them apart from the structural changes, kind "vegetation".
  const nlohmann::json j = scenario_truth_to_json(*scenario);
  ASSERT_EQ(j["vegetation_changes"].size(), 3u);
  EXPECT_EQ(j["vegetation_changes"][0]["kind"], "vegetation");
  EXPECT_EQ(j["changes"].size(), 1u);
  sc.vegetation_change_count = 0;
  EXPECT_FALSE(scenario_truth_to_json(make_scenario(*world_, sc).value()).contains("vegetation_changes"));
  // Without them, the structural change is the same as before.
  EXPECT_EQ(make_scenario(*world_, sc)->changes[0].area.center_m, hoarding.area.center_m);
}

// Wall points of a survey along a straight path past a wall whose face is
// at x = 9.5: their offsets from the face, binned every 5 m along the wall.
std::vector<double> wall_offsets_by_bin(const SurveyConfig& config, double& rms_m) {
  const World w = testing::flat_world(100.0, {testing::make_box({10, 0, 3}, {0.5, 80, 3})});
  const RayCaster rc = build_caster(w);
  SurveyConfig c = config;
  c.path_m = {{0.0, -60.0}, {0.0, 60.0}};
  c.sweep_spacing_m = 2.0;
  auto map = run_survey_to_vector(rc, w, c);
  EXPECT_TRUE(map.ok()) << map.status();
  std::vector<double> sum(24, 0.0), n(24, 0.0);
  double sq = 0.0, count = 0.0;
  for (const MapPoint& p : map.value()) {
    if (p.surface != SurfaceClass::kWall || std::abs(p.y_m) >= 60.0 || p.z_m < 0.3) continue;
    const double off = p.x_m - 9.5;
    const auto bin = static_cast<std::size_t>((p.y_m + 60.0) / 5.0);
    sum[bin] += off;
    n[bin] += 1.0;
    sq += off * off;
    count += 1.0;
  }
  rms_m = count > 0.0 ? std::sqrt(sq / count) : 0.0;
  for (std::size_t k = 0; k < sum.size(); ++k) sum[k] = n[k] > 0.0 ? sum[k] / n[k] : 0.0;
  return sum;
}

TEST(SimSurveyPoseError, DriftMovesTheMapSmoothlyAndJitterPerSweep) {
  SurveyConfig c = test_survey();
  c.voxel_m = 0.1;
  double rms_exact, rms_drift, rms_jitter;
  wall_offsets_by_bin(c, rms_exact);
  EXPECT_LT(rms_exact, 0.01);  // the survey lidar's own noise, voxel-averaged
  SurveyConfig drift = c;
  drift.pose_drift_m = 0.05;
  const std::vector<double> bins = wall_offsets_by_bin(drift, rms_drift);
  EXPECT_GT(rms_drift, 0.02);
  EXPECT_LT(rms_drift, 0.12);
  // Smooth along the path: neighbouring 5 m stretches are shifted alike.
  double step = 0.0;
  for (std::size_t k = 1; k < bins.size(); ++k) step = std::max(step, std::abs(bins[k] - bins[k - 1]));
  EXPECT_LT(step, 0.015);
  SurveyConfig jitter = c;
  jitter.pose_jitter_m = 0.01;
  jitter.pose_jitter_deg = 0.05;
  wall_offsets_by_bin(jitter, rms_jitter);
  std::printf("wall offset RMS: exact %.4f m, drift 0.05 m %.4f m (largest 5 m step %.4f m), jitter %.4f m\n",
              rms_exact, rms_drift, step, rms_jitter);
  EXPECT_GT(rms_jitter, rms_exact);
  EXPECT_LT(rms_jitter, 0.03);
  SurveyConfig bad = c;
  bad.pose_jitter_deg = -1.0;
  const World w = testing::flat_world(20.0, {});
  EXPECT_EQ(run_survey_to_vector(build_caster(w), w, bad).status().code(), StatusCode::kInvalidArgument);
}

TEST(SimScenario, DeterministicAndValidated) {
  const World w = small_world(8);
  ScenarioConfig sc;
  sc.seed = 77;
  sc.corrupt_count = 1;
  sc.change_count = 2;
  sc.min_gap_m = 10.0;
  sc.start_clearance_m = 20.0;
  auto a = make_scenario(w, sc), b = make_scenario(w, sc);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(scenario_truth_to_json(*a).dump(), scenario_truth_to_json(*b).dump());
  EXPECT_EQ(a->current_world.primitives.size(), b->current_world.primitives.size());
  sc.corrupt_count = -1;
  EXPECT_EQ(make_scenario(w, sc).status().code(), StatusCode::kInvalidArgument);
  sc.corrupt_count = 40;  // cannot fit on a ~300 m loop
  EXPECT_EQ(make_scenario(w, sc).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap::sim
