// Which way a steep face the robot's ring traced looks (RingTraceFaces),
// and that a survey viewpoint behind it did not sample it (session 18:
// the kerb faces of urban-intact-s92 and sub-corrupt-s101).
#include "localizer/ring_trace_faces.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "localizer/free_space_checker.hpp"
#include "localizer/tile_mismatch_monitor.hpp"
#include "mapserver/survey_viewpoints.hpp"
#include "tests/localizer/free_space_checker_fixture.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"

namespace fleetmap {
namespace {

constexpr double kRadPerDeg = 3.14159265358979323846 / 180.0;

// Where a level ring of the given elevation from sensor meets the vertical
// plane x = face_x, at the face's y: the robot's -1 degree ring on a kerb
// up a cross street, 45-50 m away, as on urban-intact-s92 (-3,-3).
std::vector<Eigen::Vector3d> ring_on_face(const Eigen::Vector3d& sensor, double elevation_deg, double face_x, double y0,
                                          double y1, double step) {
  std::vector<Eigen::Vector3d> points;
  for (double y = y0; y <= y1; y += step) {
    const double h = std::hypot(face_x - sensor.x(), y - sensor.y());
    points.push_back({face_x, y, sensor.z() + h * std::tan(elevation_deg * kRadPerDeg)});
  }
  return points;
}

TEST(RingTraceFaces, AKerbTracedAlongTheRayLooksAtTheSensorAndLevelGroundHasNoFace) {
  const Eigen::Vector3d sensor(-57.0, -101.66, 1.08);
  // 0.6 m apart, as the monitor's downsampled points are; z 0.05-0.12.
  const auto kerb = ring_on_face(sensor, -1.25, -42.83, -58.6, -53.2, 0.6);
  RingTraceFaces faces;
  std::vector<Eigen::Vector3f> normals;
  faces.compute(sensor, kerb, std::vector<std::uint8_t>(kerb.size(), 1), RingTraceFaceSettings{}, normals);
  ASSERT_EQ(normals.size(), kerb.size());
  for (const Eigen::Vector3f& n : normals) {
    EXPECT_NEAR(n.x(), -1.0f, 1e-3f);  // the face looks west, toward the robot
    EXPECT_NEAR(n.y(), 0.0f, 1e-3f);
    EXPECT_EQ(n.z(), 0.0f);
  }
  // A ring on level ground is an arc around the sensor, square to the rays:
  // no face (a top, or a wall met head-on, could face any viewpoint above).
  std::vector<Eigen::Vector3d> arc;
  const double r = 1.08 / std::tan(7.0 * kRadPerDeg);
  for (double a = 0.0; a < 1.0; a += 0.6 / r)
    arc.push_back(sensor + Eigen::Vector3d(r * std::cos(a), r * std::sin(a), -1.08));
  faces.compute(sensor, arc, std::vector<std::uint8_t>(arc.size(), 1), RingTraceFaceSettings{}, normals);
  for (const Eigen::Vector3f& n : normals) EXPECT_TRUE(n.isZero());
  // Points not asked about are neither judged nor neighbours.
  faces.compute(sensor, kerb, std::vector<std::uint8_t>(kerb.size(), 0), RingTraceFaceSettings{}, normals);
  for (const Eigen::Vector3f& n : normals) EXPECT_TRUE(n.isZero());
  // Two points are no line.
  const std::vector<Eigen::Vector3d> two(kerb.begin(), kerb.begin() + 2);
  faces.compute(sensor, two, {1, 1}, RingTraceFaceSettings{}, normals);
  for (const Eigen::Vector3f& n : normals) EXPECT_TRUE(n.isZero());
}

TEST(SurveyViewpoints, AViewpointBehindAFaceDidNotSampleIt) {
  // urban-intact-s92 (-3,-3): the kerb place and two survey sweeps whose
  // -1.77 deg beam passes it at 57-60 m. The one beyond the corner reaches
  // it from the sidewalk side (in the simulated world that beam meets the
  // sidewalk 1 m short at cos 0.03 and returns nothing); the one across
  // the loop is in front of the face.
  const Eigen::Vector3d place(-42.83, -57.69, 0.08);
  const SurveyViewpoint behind{{-5.4678, -101.6076, 1.8477}, 60.0, -25.0, 15.0, 32};
  const SurveyViewpoint in_front{{-83.4152, -101.6973, 1.9276}, 60.0, -25.0, 15.0, 32};
  std::vector<SurveySight> from;
  SurveyReach reach;
  SurveyViewpoints::create({behind}).value().reaching(place, 4, from, reach);
  EXPECT_EQ(from.size(), 1u);  // the beam model alone credits it
  reach.face_normal = {-1.0, 0.0, 0.0};
  SurveyViewpoints::create({behind}).value().reaching(place, 4, from, reach);
  EXPECT_TRUE(from.empty());
  SurveyViewpoints::create({in_front}).value().reaching(place, 4, from, reach);
  EXPECT_EQ(from.size(), 1u);
}

TEST(FreeSpaceChecker, AFacePlaceSeenOnlyFromBehindWasHiddenFromTheSurvey) {
  // Open ground; a place low on a face at y = 15 that looks south (toward
  // y < 15), surveyed only from a path at y = 30, behind it.
  auto checker = make_checker();
  add_world(*checker, testing::two_tile_world());
  std::vector<SurveyViewpoint> path;
  for (double x = 2.0; x <= 38.0; x += 1.0) path.push_back({{x, 30.0, 1.9}, 60.0});
  const auto survey = SurveyViewpoints::create(std::move(path)).value();
  const std::vector<Eigen::Vector3d> place{{20.0, 15.0, 0.5}};
  std::vector<std::uint8_t> hidden;
  checker->hidden_from_survey(&survey, 4, place, {1}, hidden);
  EXPECT_EQ(hidden[0], 0);  // every line is clear
  const std::vector<Eigen::Vector3f> looks_south{{0.0f, -1.0f, 0.0f}};
  checker->hidden_from_survey(&survey, 4, place, {1}, hidden, nullptr, 0.0, &looks_south);
  EXPECT_EQ(hidden[0], 1);
  const std::vector<Eigen::Vector3f> looks_north{{0.0f, 1.0f, 0.0f}};
  checker->hidden_from_survey(&survey, 4, place, {1}, hidden, nullptr, 0.0, &looks_north);
  EXPECT_EQ(hidden[0], 0);
}

TEST(TileMismatchSettings, RefusesBadTracedFaceSettings) {
  TileMismatchSettings s;
  EXPECT_TRUE(s.validate().ok());
  s.traced_faces.max_ray_angle_deg = 90.0;
  EXPECT_FALSE(s.validate().ok());
  s = TileMismatchSettings{};
  s.traced_faces.radius_m = 0.0;
  EXPECT_FALSE(s.validate().ok());
  s = TileMismatchSettings{};
  s.traced_faces.min_points = 2;
  EXPECT_FALSE(s.validate().ok());
}

}  // namespace
}  // namespace fleetmap
