#include "tools/sim/lidar_model.hpp"

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstring>
#include <map>
#include <nlohmann/json.hpp>

#include "tests/sim/sim_test_util.hpp"

namespace fleetmap::sim {
namespace {

using testing::build_caster;
using testing::flat_world;
using testing::make_box;

// A closed room (walls 15 m away, a ceiling): every ray of a VLP-16 returns,
// close enough that detection is certain even at the corners.
World room_world() {
  return flat_world(30.0, {make_box({15.5, 0, 5}, {0.5, 16, 10}), make_box({-15.5, 0, 5}, {0.5, 16, 10}),
                           make_box({0, 15.5, 5}, {16, 0.5, 10}), make_box({0, -15.5, 5}, {16, 0.5, 10}),
                           make_box({0, 0, 8.5}, {16, 16, 0.5})});
}

Eigen::Vector3d xyz(const LidarPoint& p) { return Eigen::Vector3d(p.x_m, p.y_m, p.z_m); }

LidarPoseFunction fixed_pose(const Eigen::Vector3d& p) {
  return [p](double) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = p;
    return T;
  };
}

TEST(SimLidar, Vlp16DescriptionMatchesTheDatasheet) {
  const LidarConfig c = vlp16_config();
  ASSERT_TRUE(validate(c).ok());
  ASSERT_EQ(c.beam_elevations_deg.size(), 16u);
  EXPECT_DOUBLE_EQ(c.beam_elevations_deg.front(), -15.0);
  EXPECT_DOUBLE_EQ(c.beam_elevations_deg.back(), 15.0);
  EXPECT_NEAR(c.azimuth_step_deg(), 0.2, 1e-12);
  EXPECT_EQ(c.rays_per_sweep(), 28800u);
  // JSON round trip, and unknown fields are refused.
  auto back = lidar_config_from_json(lidar_config_to_json(c));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->beam_elevations_deg, c.beam_elevations_deg);
  EXPECT_EQ(back->columns_per_sweep, c.columns_per_sweep);
  nlohmann::json bad = lidar_config_to_json(c);
  bad["colums_per_sweep"] = 3;
  EXPECT_EQ(lidar_config_from_json(bad).status().code(), StatusCode::kInvalidArgument);
  bad = lidar_config_to_json(c);
  bad["beam_elevations_deg"] = {3.0, 1.0};
  EXPECT_EQ(lidar_config_from_json(bad).status().code(), StatusCode::kInvalidArgument);
  bad = lidar_config_to_json(c);
  bad["max_range_m"] = "far";
  EXPECT_EQ(lidar_config_from_json(bad).status().code(), StatusCode::kInvalidArgument);
}

TEST(SimLidar, BeamElevationsAndAzimuthSpacingRecoveredFromPoints) {
  const World w = room_world();
  const RayCaster rc = build_caster(w);
  LidarConfig c = vlp16_config();
  c.range_noise_std_m = 0.0;  // geometry only
  c.dropout_probability = 0.0;
  const LidarScan scan = simulate_sweep(rc, c, fixed_pose({0, 0, 2}), 5.0, 1);
  EXPECT_DOUBLE_EQ(scan.stamp_s, 5.0);
  ASSERT_GT(scan.points.size(), 28000u);  // a closed room: nearly every ray returns
  std::map<int, std::vector<double>> elevations;
  std::vector<double> ring0_azimuth;
  for (const LidarPoint& p : scan.points) {
    const Eigen::Vector3d q = xyz(p);
    elevations[p.ring].push_back(std::asin(q.z() / q.norm()) * 180.0 / M_PI);
    if (p.ring == 0) ring0_azimuth.push_back(std::atan2(q.y(), q.x()) * 180.0 / M_PI);
    ASSERT_GE(p.time_offset_s, 0.0f);
    ASSERT_LT(p.time_offset_s, 0.1f);
  }
  ASSERT_EQ(elevations.size(), 16u);
  for (const auto& [ring, values] : elevations) {
    for (double e : values) ASSERT_NEAR(e, -15.0 + 2.0 * ring, 1e-3) << "ring " << ring;
  }
  // Consecutive ring-0 points are 0.2 deg apart, turning clockwise.
  int checked = 0;
  for (std::size_t k = 1; k < ring0_azimuth.size(); ++k) {
    double step = ring0_azimuth[k - 1] - ring0_azimuth[k];
    if (step < -180) step += 360;
    if (step > 180) step -= 360;
    ASSERT_NEAR(step, 0.2, 1e-3) << k;
    ++checked;
  }
  EXPECT_GT(checked, 1700);
  // Time grows with azimuth: one revolution in 0.1 s.
  EXPECT_NEAR(scan.points.back().time_offset_s - scan.points.front().time_offset_s, 0.1 * 1799 / 1800, 1e-4);
}

TEST(SimLidar, RangeNoiseOnAKnownPlaneHasTheConfiguredStatistics) {
  // A wall 10 m ahead; only forward columns see it.
  const World w = flat_world(60.0, {make_box({10.5, 0, 5}, {0.5, 40, 10}, 0.0, 0.8f)});
  const RayCaster rc = build_caster(w);
  LidarConfig c = vlp16_config();
  c.dropout_probability = 0.0;
  double sum = 0, sum2 = 0;
  std::size_t n = 0;
  for (int sweep = 0; sweep < 4; ++sweep) {
    const LidarScan scan = simulate_sweep(rc, c, fixed_pose({0, 0, 2}), 0.0, 100 + sweep);
    for (const LidarPoint& p : scan.points) {
      if (p.x_m < 9.0f || p.z_m < -1.5f) continue;  // the ground (2 m below)
      const Eigen::Vector3d v(p.x_m, p.y_m, p.z_m);
      const double true_range = 10.0 / (v.x() / v.norm());
      const double e = v.norm() - true_range;
      sum += e;
      sum2 += e * e;
      ++n;
    }
  }
  ASSERT_GT(n, 10000u);
  const double mean = sum / n, std = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.002);
  EXPECT_NEAR(std, c.range_noise_std_m, 0.1 * c.range_noise_std_m);
}

TEST(SimLidar, AHedgeReturnsDimPointsFromInsideAndLetsSomeRaysThrough) {
  // A hedge 8-9 m ahead (sigma 2 / m, 1 m thick: exp(-2) of the rays pass),
  // a bright wall at 12 m behind it.
  Primitive hedge = make_box({8.5, 0, 1.5}, {0.5, 40, 1.5}, 0.0, 0.3f, SurfaceClass::kHedge);
  hedge.extinction_per_m = 2.0f;
  const World w = flat_world(60.0, {hedge, make_box({12.5, 0, 5}, {0.5, 40, 10}, 0.0, 0.8f)});
  const RayCaster rc = build_caster(w);
  LidarConfig c = vlp16_config();
  c.dropout_probability = 0.0;
  std::size_t in_hedge = 0, on_wall = 0;
  double first_sweep_sum = 0.0, second_sweep_sum = 0.0;
  for (int sweep = 0; sweep < 2; ++sweep) {
    const LidarScan scan = simulate_sweep(rc, c, fixed_pose({0, 0, 1.5}), 0.1 * sweep, 200 + sweep);
    for (const LidarPoint& p : scan.points) {
      // Rays within 10 deg azimuth and 3 deg elevation of straight ahead all
      // cross the whole hedge (chords within 2 % of its thickness).
      const Eigen::Vector3d v(p.x_m, p.y_m, p.z_m);
      if (std::abs(std::atan2(v.y(), v.x())) > 10.0 * M_PI / 180.0 ||
          std::abs(v.z()) > std::sin(3.0 * M_PI / 180.0) * v.norm())
        continue;
      if (p.x_m < 9.2f) {
        ++in_hedge;
        EXPECT_LE(p.intensity, 255.0f * 0.41f * 1.3f);  // leaves: dim
        (sweep == 0 ? first_sweep_sum : second_sweep_sum) += static_cast<double>(p.x_m);
      } else {
        ++on_wall;
        EXPECT_NEAR(p.x_m, 12.0f, 0.1f);
      }
    }
  }
  ASSERT_GT(in_hedge, 500u);
  const double pass = static_cast<double>(on_wall) / static_cast<double>(on_wall + in_hedge);
  EXPECT_NEAR(pass, std::exp(-2.0), 0.03);
  // Returns come from a new depth every sweep.
  EXPECT_NE(first_sweep_sum, second_sweep_sum);
}

TEST(SimLidar, DropoutsAndDetectionFollowTheModel) {
  const World w = room_world();
  const RayCaster rc = build_caster(w);
  LidarConfig c = vlp16_config();
  c.dropout_probability = 0.05;
  const LidarScan scan = simulate_sweep(rc, c, fixed_pose({0, 0, 2}), 0.0, 7);
  const double missing = 1.0 - double(scan.points.size()) / c.rays_per_sweep();
  // Bright walls within 45 m are always detected: only the random dropouts miss.
  EXPECT_NEAR(missing, 0.05, 0.006);
  // A dark surface far away is not detected.
  const World far = flat_world(200.0, {make_box({95, 0, 5}, {0.5, 100, 30}, 0.0, 0.02f)});
  const RayCaster rc_far = build_caster(far);
  c.dropout_probability = 0.0;
  std::size_t on_wall = 0;
  for (const LidarPoint& p : simulate_sweep(rc_far, c, fixed_pose({0, 0, 2}), 0.0, 7).points) on_wall += p.x_m > 90.0f;
  EXPECT_EQ(on_wall, 0u);
  // Intensity grows with reflectivity.
  RayHit bright;
  bright.hit = true;
  bright.range_m = 10;
  bright.cos_incidence = 1.0;
  bright.reflectivity = 0.8f;
  RayHit dark = bright;
  dark.reflectivity = 0.2f;
  double r;
  float ib, id;
  ASSERT_TRUE(measure_return(c, bright, 1, 1, r, ib));
  ASSERT_TRUE(measure_return(c, dark, 1, 1, r, id));
  EXPECT_GT(ib, 3.0f * id);
}

TEST(SimLidar, SameSeedsSameBytesAndOtherSeedsDiffer) {
  const World w = testing::small_world();
  const RayCaster rc = build_caster(w);
  const Eigen::Vector2d start = w.route.front().position_m;
  const LidarPoseFunction pose = [&](double t) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(start.x() + 1.5 * t, start.y(), 1.0);
    return T;
  };
  const LidarConfig c = vlp16_config();
  const LidarScan a = simulate_sweep(rc, c, pose, 0.3, 42);
  const LidarScan b = simulate_sweep(rc, c, pose, 0.3, 42);
  const LidarScan other = simulate_sweep(rc, c, pose, 0.3, 43);
  ASSERT_EQ(a.points.size(), b.points.size());
  ASSERT_GT(a.points.size(), 10000u);
  EXPECT_EQ(std::memcmp(a.points.data(), b.points.data(), a.points.size() * sizeof(LidarPoint)), 0);
  const bool same = a.points.size() == other.points.size() &&
                    std::memcmp(a.points.data(), other.points.data(), a.points.size() * sizeof(LidarPoint)) == 0;
  EXPECT_FALSE(same);
}

TEST(SimLidar, ThreadCountDoesNotChangeTheSweep) {
  const World w = testing::small_world();
  const RayCaster rc = build_caster(w);
  const Eigen::Vector2d start = w.route[40].position_m;
  const LidarPoseFunction pose = [&](double t) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(0.3 * t, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(start.x() + 1.5 * t, start.y(), 1.0);
    return T;
  };
  LidarScan one, four;
  tbb::task_arena(1).execute([&] { one = simulate_sweep(rc, vlp16_config(), pose, 1.0, 9); });
  tbb::task_arena(4).execute([&] { four = simulate_sweep(rc, vlp16_config(), pose, 1.0, 9); });
  ASSERT_EQ(one.points.size(), four.points.size());
  for (std::size_t k = 0; k < one.points.size(); ++k) {
    ASSERT_EQ(one.points[k].x_m, four.points[k].x_m);
    ASSERT_EQ(one.points[k].intensity, four.points[k].intensity);
    ASSERT_EQ(one.points[k].ring, four.points[k].ring);
    ASSERT_EQ(one.points[k].time_offset_s, four.points[k].time_offset_s);
  }
}

TEST(SimLidar, MotionDistortionIsThePoseAtEachPointsOwnTime) {
  // Driving at 10 m/s towards a wall 20 m ahead: each point, put in the map
  // frame with the pose at its own time, lands on the wall; with the sweep's
  // start pose for all, late points are off by up to a metre.
  const World w = flat_world(60.0, {make_box({20.5, 0, 5}, {0.5, 40, 10}, 0.0, 0.8f)});
  const RayCaster rc = build_caster(w);
  LidarConfig c = vlp16_config();
  c.range_noise_std_m = 0.0;
  const double v = 10.0, stamp = 2.0;
  const LidarPoseFunction pose = [&](double t) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(v * (t - stamp), 0.0, 2.0);
    return T;
  };
  const LidarScan scan = simulate_sweep(rc, c, pose, stamp, 3);
  double worst_own = 0, worst_start = 0;
  for (const LidarPoint& p : scan.points) {
    if (p.z_m < -1.0f) continue;  // the ground (2 m below); the rest is the wall
    const double x_own = xyz(p).x() + v * static_cast<double>(p.time_offset_s);
    worst_own = std::max(worst_own, std::abs(x_own - 20.0));
    worst_start = std::max(worst_start, std::abs(double(p.x_m) - 20.0));
  }
  EXPECT_LT(worst_own, 1e-3);
  EXPECT_GT(worst_start, 0.5);
}

TEST(SimLidar, MovingActorsAppearWhereTheyAreAtTheRaysTime) {
  const World w = flat_world(60.0, {});
  const RayCaster rc = build_caster(w);
  MovingActor car;
  car.id = 1u << 30;
  car.surface = SurfaceClass::kMovingCar;
  car.body = {make_box({0, 0, 0.75}, {2.2, 0.9, 0.75}, 0.0, 0.5f, SurfaceClass::kMovingCar)};
  car.path_m = {{-30, 8}, {30, 8}};  // passing 8 m to the left at 10 m/s
  car.speed_mps = 10.0;
  car.bounding_radius_m = 2.5;
  const std::vector<MovingActor> actors = {car};
  LidarConfig c = vlp16_config();
  c.range_noise_std_m = 0.0;
  LidarSimulator sim(c);
  LidarScan scan;
  // At t = 3 s the car is at x = 0.
  const SweepStats stats = sim.simulate(rc, &w, &actors, fixed_pose({0, 0, 1.5}), 2.95, 5, scan);
  ASSERT_GT(stats.actor_returns, 50u);
  std::size_t checked = 0;
  for (const LidarPoint& p : scan.points) {
    if (p.y_m < 6.0f || p.z_m < -1.4f) continue;  // not the car
    Eigen::Vector2d pos;
    double yaw;
    actors[0].pose_at(2.95 + static_cast<double>(p.time_offset_s), pos, yaw);
    // Within the car's footprint at the point's own time (1 cm slack).
    ASSERT_LE(std::abs(xyz(p).x() - pos.x()), 2.21) << "t=" << p.time_offset_s;
    ASSERT_NEAR(xyz(p).y(), 8.0 - 0.9, 0.01);
    ++checked;
  }
  EXPECT_GT(checked, 50u);
  // Without actors the same sweep has none.
  EXPECT_EQ(sim.simulate(rc, &w, nullptr, fixed_pose({0, 0, 1.5}), 2.95, 5, scan).actor_returns, 0u);
}

}  // namespace
}  // namespace fleetmap::sim
