// Level places (LevelPlaces) and the survey beams that land on them
// (beam_lands_on_level_place): session 20, campus-intact-s126 (9,-3), a
// lawn 30-50 m from the survey path between the survey's 30 m ring and its
// 50 m crop, sampled by the robot's -1 deg ring.
#include "localizer/level_places.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "localizer/free_space_checker.hpp"
#include "localizer/tile_mismatch_monitor.hpp"
#include "mapserver/survey_level_landing.hpp"
#include "mapserver/survey_viewpoints.hpp"

namespace fleetmap {
namespace {

constexpr double kRadPerDeg = 3.14159265358979323846 / 180.0;

// The robot's ring of `elevation_deg` from `sensor` on level ground at z
// `ground_z` (an arc), or on a wall x = wall_x facing it: points 0.6 m apart
// along y, as the monitor's downsampled points are.
std::vector<Eigen::Vector3d> ring_on_ground(const Eigen::Vector3d& sensor, double elevation_deg, double ground_z,
                                            double a0, double a1) {
  std::vector<Eigen::Vector3d> points;
  const double r = (sensor.z() - ground_z) / std::tan(-elevation_deg * kRadPerDeg);
  for (double a = a0; a <= a1; a += 0.6 / r)
    points.push_back({sensor.x() + r * std::cos(a), sensor.y() + r * std::sin(a), ground_z});
  return points;
}

std::vector<Eigen::Vector3d> ring_on_wall(const Eigen::Vector3d& sensor, double elevation_deg, double wall_x, double y0,
                                          double y1) {
  std::vector<Eigen::Vector3d> points;
  for (double y = y0; y <= y1; y += 0.6) {
    const double h = std::hypot(wall_x - sensor.x(), y - sensor.y());
    points.push_back({wall_x, y, sensor.z() + h * std::tan(elevation_deg * kRadPerDeg)});
  }
  return points;
}

TEST(LevelPlaces, ARingOnALawnIsLevelAndAWallsStackedRingsAreNot) {
  // campus-intact-s126 at 222 s: the sensor at 1.0 m, the -1 deg ring on
  // the lawn (z 0.26) 42 m out.
  const Eigen::Vector3d sensor(150.5, -86.0, 1.0);
  const auto lawn = ring_on_ground(sensor, -1.0, 0.26, 0.6, 0.8);
  ASSERT_GT(lawn.size(), 5u);
  LevelPlaces level;
  std::vector<Eigen::Vector3f> normals(lawn.size(), Eigen::Vector3f::Zero());
  level.compute(sensor, lawn, std::vector<std::uint8_t>(lawn.size(), 1), LevelPlaceSettings{}, normals);
  for (const Eigen::Vector3f& n : normals) EXPECT_EQ(n, Eigen::Vector3f::UnitZ());
  // A wall 42 m away met head-on: the -1 and +1 deg rings stack 1.5 m
  // apart on it, and neither is level (each traces a line square to the
  // rays, as the lawn's arc does).
  auto wall = ring_on_wall(sensor, -1.0, 192.5, -88.0, -84.0);
  const auto upper = ring_on_wall(sensor, 1.0, 192.5, -88.0, -84.0);
  wall.insert(wall.end(), upper.begin(), upper.end());
  normals.assign(wall.size(), Eigen::Vector3f::Zero());
  level.compute(sensor, wall, std::vector<std::uint8_t>(wall.size(), 1), LevelPlaceSettings{}, normals);
  for (const Eigen::Vector3f& n : normals) EXPECT_TRUE(n.isZero());
  // The wall's rings alone, one at a time, cannot be told from a lawn or a top.
  const std::vector<Eigen::Vector3d> lower(wall.begin(), wall.begin() + static_cast<std::ptrdiff_t>(upper.size()));
  normals.assign(lower.size(), Eigen::Vector3f::Zero());
  level.compute(sensor, lower, std::vector<std::uint8_t>(lower.size(), 1), LevelPlaceSettings{}, normals);
  for (const Eigen::Vector3f& n : normals) EXPECT_EQ(n, Eigen::Vector3f::UnitZ());
  // Not asked: neither judged nor a neighbour; a traced face keeps its
  // normal; a place above the sensor is no ray coming down onto it.
  normals.assign(wall.size(), Eigen::Vector3f::Zero());
  std::vector<std::uint8_t> ask(wall.size(), 1);
  for (std::size_t i = lower.size(); i < wall.size(); ++i) ask[i] = 0;
  level.compute(sensor, wall, ask, LevelPlaceSettings{}, normals);
  for (std::size_t i = 0; i < wall.size(); ++i)
    EXPECT_EQ(normals[i],
              i < lower.size() ? Eigen::Vector3f(Eigen::Vector3f::UnitZ()) : Eigen::Vector3f::Zero().eval());
  normals.assign(lawn.size(), Eigen::Vector3f(-1.0f, 0.0f, 0.0f));
  level.compute(sensor, lawn, std::vector<std::uint8_t>(lawn.size(), 1), LevelPlaceSettings{}, normals);
  for (const Eigen::Vector3f& n : normals) EXPECT_EQ(n, Eigen::Vector3f(-1.0f, 0.0f, 0.0f));
  normals.assign(upper.size(), Eigen::Vector3f::Zero());
  level.compute(sensor, upper, std::vector<std::uint8_t>(upper.size(), 1), LevelPlaceSettings{}, normals);
  for (const Eigen::Vector3f& n : normals) EXPECT_TRUE(n.isZero());
}

TEST(SurveyLevelLanding, AGrazingBeamLandsWhereTheSurveysTiltPutsIt) {
  // 1.6 m over the lawn: the -1.77 deg beam lands 51.8 m out when level.
  const double h = 1.6 / std::tan(1.77 * kRadPerDeg);
  EXPECT_TRUE(beam_lands_on_level_place(1.77 * kRadPerDeg, 1.6, h, 0.2, 0.0));
  EXPECT_FALSE(beam_lands_on_level_place(1.77 * kRadPerDeg, 1.6, h - 1.0, 0.2, 0.0));  // it landed 1 m beyond
  EXPECT_FALSE(beam_lands_on_level_place(1.77 * kRadPerDeg, 1.6, h + 1.0, 0.2, 0.0));  // ...1 m before
  // +-0.3 deg of tilt moves it from 44 to 62 m: at any one place, a lottery.
  EXPECT_FALSE(beam_lands_on_level_place(1.77 * kRadPerDeg, 1.6, h, 0.2, 0.3 * kRadPerDeg));
  // 5 m from the sensor (17.7 deg down) the same tilt moves it +-0.09 m.
  const double near = 1.6 / std::tan(17.7 * kRadPerDeg);
  EXPECT_TRUE(beam_lands_on_level_place(17.7 * kRadPerDeg, 1.6, near, 0.2, 0.3 * kRadPerDeg));
  EXPECT_FALSE(beam_lands_on_level_place(17.7 * kRadPerDeg, 1.6, near + 0.5, 0.2, 0.3 * kRadPerDeg));
  EXPECT_FALSE(beam_lands_on_level_place(17.7 * kRadPerDeg, -0.5, near, 0.2, 0.3 * kRadPerDeg));  // from below
}

TEST(SurveyViewpoints, ALawnPlaceAtTheCropEdgeWasSampledOnlyIfLevelAndUntilted) {
  // campus-intact-s126 (9,-3): a lawn place the robot's -1 deg ring hit
  // and the one survey sweep whose beam the beam model credited with it
  // (the -1.77 deg beam passes it 50.0 m out 3.6 mm over it). Level, that
  // beam lands 0.12 m beyond the place and 50.0 m from the sensor, at the
  // survey's 50 m crop; tilted by a tenth of a degree it lands metres away.
  const Eigen::Vector3d place(184.431, -59.999, 0.2586);
  const SurveyViewpoint sweep{{150.466, -96.384, 1.804}, 50.0, -25.0, 15.0, 32};
  const auto survey = SurveyViewpoints::create({sweep}).value();
  std::vector<SurveySight> from;
  SurveyReach reach;
  survey.reaching(place, 4, from, reach);
  EXPECT_EQ(from.size(), 1u);  // as a face or a top: sampled
  reach.face_normal = Eigen::Vector3d::UnitZ();
  survey.reaching(place, 4, from, reach);
  EXPECT_EQ(from.size(), 1u);  // level, no tilt: it landed within reach
  reach.attitude_deg = 0.3;
  survey.reaching(place, 4, from, reach);
  EXPECT_TRUE(from.empty());
  // A beam 0.1 m under a level place 32 m out met the lawn 1.9 m before it
  // (-3.06 deg): sampled as a face's, not as level ground's.
  const SurveyViewpoint across{{150.46, -59.4, 1.879}, 50.0, -25.0, 15.0, 32};
  const double below = 1.879 - 32.0 * std::tan(3.0645 * kRadPerDeg);
  const Eigen::Vector3d lawn(150.46 + 32.0, -59.4, below + 0.1);
  const auto one = SurveyViewpoints::create({across}).value();
  reach = SurveyReach{};
  one.reaching(lawn, 4, from, reach);
  EXPECT_EQ(from.size(), 1u);
  reach.face_normal = Eigen::Vector3d::UnitZ();
  one.reaching(lawn, 4, from, reach);
  EXPECT_TRUE(from.empty());
}

TEST(TileMismatchSettings, RefusesBadLevelPlaceAndAttitudeSettings) {
  TileMismatchSettings s;
  EXPECT_TRUE(s.validate().ok());
  s.level_places.radius_m = 0.0;
  EXPECT_FALSE(s.validate().ok());
  s = TileMismatchSettings{};
  s.level_places.max_rise_m = s.level_places.min_rise_m;
  EXPECT_FALSE(s.validate().ok());
  s = TileMismatchSettings{};
  s.level_places.min_rise_m = -0.1;
  EXPECT_FALSE(s.validate().ok());
  FreeSpaceSettings f;
  EXPECT_TRUE(f.validate().ok());
  f.survey_attitude_deg = -0.1;
  EXPECT_FALSE(f.validate().ok());
  f.survey_attitude_deg = 11.0;
  EXPECT_FALSE(f.validate().ok());
}

}  // namespace
}  // namespace fleetmap
