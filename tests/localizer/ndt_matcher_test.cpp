#include "localizer/ndt_matcher.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "localizer/localizer_pipeline.hpp"
#include "localizer/voxel_downsample.hpp"
#include "tests/localizer/ndt_test_scenes.hpp"

namespace fleetmap {
namespace {

using testing::pose_xyz_yaw;
using testing::rotation_error_rad;
using testing::to_sensor_frame;
using testing::translation_error_m;

std::shared_ptr<const NdtTarget> make_target(const std::vector<Eigen::Vector3d>& map_points, double resolution_m) {
  NdtVoxelSettings settings;
  settings.resolution_m = resolution_m;
  auto target = NdtTarget::from_points(map_points, settings, Eigen::Vector3d::Zero());
  EXPECT_TRUE(target.ok()) << target.status();
  return *target;
}

std::unique_ptr<NdtMatcher> make_matcher(NdtMatcherSettings settings = {}) {
  auto matcher = NdtMatcher::create(settings);
  EXPECT_TRUE(matcher.ok()) << matcher.status();
  return std::move(*matcher);
}

// A source scan: an independent sample of the same scene (different seed),
// downsampled, seen from T_world_sensor.
std::vector<Eigen::Vector3f> make_source(const std::vector<Eigen::Vector3d>& world_points,
                                         const Eigen::Isometry3d& T_world_sensor) {
  auto down = voxel_downsample(to_sensor_frame(world_points, T_world_sensor), 0.3);
  EXPECT_TRUE(down.ok());
  return *down;
}

std::string describe(const Eigen::Isometry3d& T) {
  std::ostringstream s;
  const Eigen::Vector3d ypr = T.linear().eulerAngles(2, 1, 0);
  s << "t=(" << T.translation().transpose() << ") yaw=" << ypr(0) * 180 / M_PI << "deg";
  return s.str();
}

TEST(NdtGaussFit, MatchesMagnussonConstants) {
  // PCL 1.13 with outlier ratio 0.55 and resolution 1.0 uses these values.
  const NdtGaussFit fit = ndt_gauss_fit(0.55, 1.0);
  EXPECT_LT(fit.d1, 0.0);
  EXPECT_GT(fit.d2, 0.0);
  const double c1 = 10.0 * 0.45, c2 = 0.55;
  // At q = 0 the fit equals the mixture's log-likelihood offset: d1 = -log(c1+c2) + log(c2).
  EXPECT_NEAR(fit.d1, -std::log(c1 + c2) + std::log(c2), 1e-12);
}

TEST(NdtMatcher, GradientAndHessianMatchFiniteDifferences) {
  const auto world = testing::three_planes_with_clutter(1);
  const auto target = make_target(world, 1.0);
  // The finite differences check the double kernel, the reference; the
  // float kernel is checked against it (FloatKernelAgreesWithTheDoubleKernel).
  NdtMatcherSettings reference;
  reference.float_kernel = false;
  auto matcher = make_matcher(reference);
  const auto source = make_source(testing::three_planes_with_clutter(2), pose_xyz_yaw(0.5, -0.3, 0.2, 0.1));
  const Eigen::Isometry3d T = pose_xyz_yaw(0.3, -0.1, 0.1, 0.05, 0.01, -0.02);  // off the optimum
  const NdtEvaluation at = matcher->evaluate(*target, source, T, true);
  ASSERT_GT(at.num_inliers, 100u);

  const double h = 1e-6;
  Vector6d gradient_fd;
  Matrix6d hessian_fd;
  for (int i = 0; i < 6; ++i) {
    Vector6d d = Vector6d::Zero();
    d(i) = h;
    const NdtEvaluation plus = matcher->evaluate(*target, source, apply_ndt_increment(T, d), true);
    const NdtEvaluation minus = matcher->evaluate(*target, source, apply_ndt_increment(T, -d), true);
    gradient_fd(i) = (plus.cost - minus.cost) / (2 * h);
    // Hessian column from the change of the gradient around delta = 0
    // (differences of the cost itself are too noisy: a point crossing a
    // voxel border changes its neighbour cells, a tiny discontinuity).
    hessian_fd.col(i) = (plus.gradient - minus.gradient) / (2 * h);
    // The gradient at T' is with respect to T''s own increment; for a
    // rotation increment e_i the chain rule through Exp's left Jacobian,
    // J_l(h e_i) ~ I + h/2 [e_i]x, adds -1/2 [e_i]x g_w to the difference.
    if (i >= 3) hessian_fd.col(i).tail<3>() -= 0.5 * Eigen::Vector3d::Unit(i - 3).cross(at.gradient.tail<3>());
  }
  EXPECT_LT((gradient_fd - at.gradient).norm(), 1e-4 * std::max(1.0, at.gradient.norm()))
      << "fd " << gradient_fd.transpose() << "\nanalytic " << at.gradient.transpose();

  EXPECT_LT((hessian_fd - at.hessian).norm(), 1e-3 * at.hessian.norm()) << "fd\n"
                                                                        << hessian_fd << "\nanalytic\n"
                                                                        << at.hessian;
  EXPECT_LT((hessian_fd - hessian_fd.transpose()).norm(), 1e-3 * at.hessian.norm());
}
// The float kernel against the double one on a fixed problem: cost, gradient
// and Hessian off the optimum, with every neighbourhood, and the result of a
// coarse-to-fine match.
TEST(NdtMatcher, FloatKernelAgreesWithTheDoubleKernel) {
  const auto world = testing::three_planes_with_clutter(31);
  const auto target = make_target(world, 1.0);
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.4, -0.3, 0.1, 0.12);
  const auto source = make_source(testing::three_planes_with_clutter(32), T_true);
  const Eigen::Isometry3d T = pose_xyz_yaw(0.2, 0.2, -0.1, -0.06, 0.02, 0.01) * T_true;
  for (const NdtNeighbours mode : {NdtNeighbours::kOne, NdtNeighbours::kSeven, NdtNeighbours::kTwentySeven}) {
    NdtMatcherSettings settings;
    settings.neighbours = mode;
    settings.num_threads = 1;
    settings.float_kernel = false;
    const NdtEvaluation want = make_matcher(settings)->evaluate(*target, source, T, true);
    settings.float_kernel = true;
    auto fast_matcher = make_matcher(settings);
    const NdtEvaluation got = fast_matcher->evaluate(*target, source, T, true);
    const NdtEvaluation cost_only = fast_matcher->evaluate(*target, source, T, false);
    ASSERT_GT(want.num_inliers, 100u) << static_cast<int>(mode);
    EXPECT_EQ(got.num_points, want.num_points);
    EXPECT_EQ(got.num_inliers, want.num_inliers) << static_cast<int>(mode);
    EXPECT_NEAR(got.cost, want.cost, 1e-6 * std::abs(want.cost)) << static_cast<int>(mode);
    EXPECT_EQ(cost_only.cost, got.cost);
    EXPECT_LT((got.gradient - want.gradient).norm(), 1e-5 * want.gradient.norm())
        << static_cast<int>(mode) << "\n float " << got.gradient.transpose() << "\ndouble "
        << want.gradient.transpose();
    EXPECT_LT((got.hessian - want.hessian).norm(), 1e-5 * want.hessian.norm()) << static_cast<int>(mode);
  }

  // A whole match, coarse to fine, from a tracking-sized error.
  const auto coarse = make_target(world, 3.0);
  NdtMatcherSettings settings;
  settings.num_threads = 1;
  settings.float_kernel = false;
  auto want = make_matcher(settings)->align({coarse.get(), target.get()}, source, T);
  settings.float_kernel = true;
  auto got = make_matcher(settings)->align({coarse.get(), target.get()}, source, T);
  ASSERT_TRUE(want.ok() && got.ok());
  EXPECT_TRUE(want->converged && got->converged);
  EXPECT_LT(translation_error_m(got->T_target_source, want->T_target_source), 2e-4);
  EXPECT_LT(rotation_error_rad(got->T_target_source, want->T_target_source), 2e-5);
  EXPECT_NEAR(got->score, want->score, 1e-5 * want->score);
  EXPECT_LT((got->covariance - want->covariance).norm(), 1e-3 * want->covariance.norm());
}

TEST(NdtMatcher, RecoversKnownTransformFromLargeOffsets) {
  const auto world = testing::three_planes_with_clutter(3);
  // Coarse to fine: the 3 m grid widens the basin, the 1 m grid is accurate.
  const auto coarse = make_target(world, 3.0);
  const auto target = make_target(world, 1.0);
  auto matcher = make_matcher();
  const Eigen::Isometry3d T_true = pose_xyz_yaw(1.0, -0.5, 0.3, 0.2);
  const auto source = make_source(testing::three_planes_with_clutter(4), T_true);
  // Offsets at the edge of the required basin: +-1.5 m in x, y and +-15 deg yaw.
  const double yaw = 15.0 * M_PI / 180.0;
  const Eigen::Vector4d offsets[] = {{1.5, 1.5, 0.0, yaw},    {-1.5, 1.5, 0.0, -yaw}, {1.5, -1.5, 0.2, -yaw},
                                     {-1.5, -1.5, -0.2, yaw}, {0.0, 0.0, 0.0, 0.0},   {1.0, -0.5, 0.1, 0.5 * yaw}};
  for (const auto& o : offsets) {
    // Offsets of the sensor, in its own frame (a yaw error turns the scan about the sensor).
    const Eigen::Isometry3d guess = T_true * pose_xyz_yaw(o(0), o(1), o(2), o(3));
    auto result = matcher->align({coarse.get(), target.get()}, source, guess);
    ASSERT_TRUE(result.ok()) << result.status();
    EXPECT_TRUE(result->converged) << ndt_termination_name(result->termination) << ": " << result->reason;
    EXPECT_LT(translation_error_m(result->T_target_source, T_true), 0.03)
        << "offset " << o.transpose() << "\n got  " << describe(result->T_target_source) << "\n want "
        << describe(T_true);
    EXPECT_LT(rotation_error_rad(result->T_target_source, T_true), 0.3 * M_PI / 180.0);
    EXPECT_GT(result->inlier_fraction, 0.9);
    EXPECT_LE(result->iterations, 30);
  }
}

// The basin with the configuration the localizer uses (its voxel
// levels and matcher settings): 20 random starts within +-1.5 m and +-15 deg
// of yaw all converge. The single 1 m level alone does not (checked below,
// so the test shows the coarse levels are what widens the basin).
TEST(NdtMatcher, LocalizerConfigurationConvergesFromTheRequiredBasin) {
  const LocalizerSettings config;
  ASSERT_FALSE(config.voxel.coarse_factors.empty());
  const auto world = testing::three_planes_with_clutter(21);
  auto target = NdtTarget::from_points(world, config.voxel, Eigen::Vector3d(1.0, 2.0, 0.0));
  ASSERT_TRUE(target.ok()) << target.status();
  ASSERT_EQ((*target)->coarse_levels().size(), config.voxel.coarse_factors.size());
  NdtVoxelSettings fine_only = config.voxel;
  fine_only.coarse_factors.clear();
  auto single = NdtTarget::from_points(world, fine_only, Eigen::Vector3d(1.0, 2.0, 0.0));
  ASSERT_TRUE(single.ok());
  auto matcher = make_matcher(config.ndt);
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.5, -0.4, 0.2, 0.3);
  const auto source = make_source(testing::three_planes_with_clutter(22), T_true);
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int converged = 0, single_converged = 0;
  for (int k = 0; k < 20; ++k) {
    const Eigen::Isometry3d guess =
        T_true * pose_xyz_yaw(1.5 * u(rng), 1.5 * u(rng), 0.0, 15.0 * M_PI / 180.0 * u(rng));
    auto result = matcher->align(**target, source, guess);
    ASSERT_TRUE(result.ok()) << result.status();
    const bool good = result->converged && translation_error_m(result->T_target_source, T_true) < 0.05 &&
                      rotation_error_rad(result->T_target_source, T_true) < 0.5 * M_PI / 180.0;
    EXPECT_TRUE(good) << "start " << k << ": got " << describe(result->T_target_source) << " ("
                      << ndt_termination_name(result->termination) << ")";
    converged += good;
    auto alone = matcher->align(**single, source, guess);
    ASSERT_TRUE(alone.ok());
    single_converged += alone->converged && translation_error_m(alone->T_target_source, T_true) < 0.05;
  }
  EXPECT_EQ(converged, 20);
  EXPECT_LT(single_converged, 20);
}

// What the tracker's fine-only matches rely on (LocalizerSettings::
// ndt_fine_only_max_std_*): from a guess within three of those sigmas the
// finest level alone ends where the coarse-to-fine match ends.
TEST(NdtMatcher, FineLevelAloneMatchesLikeCoarseToFineNearTheAnswer) {
  const LocalizerSettings config;
  const auto world = testing::three_planes_with_clutter(41);
  auto target = NdtTarget::from_points(world, config.voxel, Eigen::Vector3d(1.0, 2.0, 0.0));
  ASSERT_TRUE(target.ok()) << target.status();
  ASSERT_FALSE((*target)->coarse_levels().empty());
  auto matcher = make_matcher(config.ndt);
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.5, -0.4, 0.2, 0.3);
  const auto source = make_source(testing::three_planes_with_clutter(42), T_true);
  const double d = 3.0 * config.ndt_fine_only_max_std_m / std::sqrt(3.0);  // per axis
  const double a = 3.0 * config.ndt_fine_only_max_std_rad;
  std::mt19937 rng(43);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 10; ++k) {
    const Eigen::Isometry3d guess = T_true * pose_xyz_yaw(d * u(rng), d * u(rng), d * u(rng), a * u(rng));
    auto full = matcher->align(**target, source, guess);
    auto fine = matcher->align(std::vector<const NdtTarget*>{target->get()}, source, guess);
    ASSERT_TRUE(full.ok() && fine.ok());
    EXPECT_TRUE(fine->converged) << k << ": " << fine->reason;
    EXPECT_LT(translation_error_m(fine->T_target_source, full->T_target_source), 2e-3) << k;
    EXPECT_LT(rotation_error_rad(fine->T_target_source, full->T_target_source), 2e-4) << k;
    EXPECT_LT(translation_error_m(fine->T_target_source, T_true), 0.03) << k;
  }
}

TEST(NdtTarget, LevelsMustBeIntegerMultiplesOfTheFinest) {
  const std::vector<NdtVoxel> none;
  EXPECT_EQ(NdtTarget::from_levels({{2.5, {&none}}, {1.0, {&none}}}, Eigen::Vector3d::Zero()).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(NdtTarget::from_levels({}, Eigen::Vector3d::Zero()).status().code(), StatusCode::kInvalidArgument);
  auto ok = NdtTarget::from_levels({{3.0, {&none}}, {1.0, {&none}}}, Eigen::Vector3d(4.0, -1.0, 0.5));
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ((*ok)->origin_m(), Eigen::Vector3d(3.0, -3.0, 0.0));  // a 3 m corner, shared by both levels
  EXPECT_EQ((*ok)->coarse_levels()[0]->origin_m(), (*ok)->origin_m());
}

TEST(NdtMatcher, NeighbourModesAllConverge) {
  const auto world = testing::three_planes_with_clutter(5);
  const auto target = make_target(world, 1.0);
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.4, 0.2, 0.0, -0.1);
  const auto source = make_source(testing::three_planes_with_clutter(6), T_true);
  for (const NdtNeighbours mode : {NdtNeighbours::kOne, NdtNeighbours::kSeven, NdtNeighbours::kTwentySeven}) {
    NdtMatcherSettings settings;
    settings.neighbours = mode;
    auto matcher = make_matcher(settings);
    auto result = matcher->align(*target, source, pose_xyz_yaw(0.3, 0.3, 0.0, 0.05) * T_true);
    ASSERT_TRUE(result.ok());
    EXPECT_TRUE(result->converged) << static_cast<int>(mode);
    EXPECT_LT(translation_error_m(result->T_target_source, T_true), 0.03) << static_cast<int>(mode);
  }
}

TEST(NdtMatcher, IgnoresNaNSourcePoints) {
  const auto world = testing::three_planes_with_clutter(7);
  const auto target = make_target(world, 1.0);
  auto matcher = make_matcher();
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.2, 0.1, 0.0, 0.05);
  auto source = make_source(testing::three_planes_with_clutter(8), T_true);
  const std::size_t finite = source.size();
  auto with_nan = source;
  for (std::size_t i = 0; i < with_nan.size(); i += 10) {
    with_nan.insert(with_nan.begin() + static_cast<std::ptrdiff_t>(i), Eigen::Vector3f(std::nanf(""), 1.0f, 2.0f));
  }
  with_nan.emplace_back(std::numeric_limits<float>::infinity(), 0.0f, 0.0f);
  const Eigen::Isometry3d guess = pose_xyz_yaw(0.5, -0.5, 0.0, 0.1) * T_true;
  auto clean = matcher->align(*target, source, guess);
  auto dirty = matcher->align(*target, with_nan, guess);
  ASSERT_TRUE(clean.ok() && dirty.ok());
  EXPECT_TRUE(dirty->converged);
  EXPECT_EQ(dirty->num_points, finite);
  EXPECT_LT(translation_error_m(dirty->T_target_source, clean->T_target_source), 1e-6);
  EXPECT_NEAR(dirty->score, clean->score, 1e-6 * clean->score);

  const std::vector<Eigen::Vector3f> only_nan(50, Eigen::Vector3f(std::nanf(""), 0.0f, 0.0f));
  auto none = matcher->align(*target, only_nan, guess);
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->converged);
  EXPECT_EQ(none->termination, NdtTermination::kNoValidSource);
}

TEST(NdtMatcher, EmptyTargetIsAClearFailure) {
  auto target = NdtTarget::from_points({}, NdtVoxelSettings{}, Eigen::Vector3d::Zero());
  ASSERT_TRUE(target.ok());
  auto matcher = make_matcher();
  const auto source = make_source(testing::three_planes_with_clutter(9), Eigen::Isometry3d::Identity());
  auto result = matcher->align(**target, source, Eigen::Isometry3d::Identity());
  ASSERT_TRUE(result.ok());
  EXPECT_FALSE(result->converged);
  EXPECT_EQ(result->termination, NdtTermination::kEmptyTarget);
  EXPECT_FALSE(result->reason.empty());
  EXPECT_EQ(result->iterations, 0);

  // Far away from the map: no correspondences, not a bogus pose.
  const auto world = testing::three_planes_with_clutter(9);
  auto far = matcher->align(*make_target(world, 1.0), source, pose_xyz_yaw(500.0, 0.0, 0.0, 0.0));
  ASSERT_TRUE(far.ok());
  EXPECT_FALSE(far->converged);
  EXPECT_EQ(far->termination, NdtTermination::kNoCorrespondences);
}

TEST(NdtMatcher, RejectsInvalidSettingsAndGuess) {
  NdtMatcherSettings bad;
  bad.outlier_ratio = 1.5;
  EXPECT_EQ(NdtMatcher::create(bad).status().code(), StatusCode::kInvalidArgument);
  bad = {};
  bad.max_iterations = 0;
  EXPECT_EQ(NdtMatcher::create(bad).status().code(), StatusCode::kInvalidArgument);
  auto matcher = make_matcher();
  const auto target = make_target(testing::three_planes_with_clutter(1), 1.0);
  Eigen::Isometry3d nan_guess = Eigen::Isometry3d::Identity();
  nan_guess.translation().x() = std::nan("");
  EXPECT_EQ(matcher->align(*target, {}, nan_guess).status().code(), StatusCode::kInvalidArgument);
}

TEST(NdtMatcher, CovarianceIsSpdAndLargerAlongACorridor) {
  const auto world = testing::long_corridor(10);
  const auto target = make_target(world, 1.0);
  auto matcher = make_matcher();
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.0, 0.0, 1.5, 0.0);
  const auto source = make_source(testing::long_corridor(11), T_true);
  auto result = matcher->align(*target, source, pose_xyz_yaw(0.0, 0.2, 0.1, 0.03) * T_true);
  ASSERT_TRUE(result.ok());
  const Matrix6d& cov = result->covariance;
  EXPECT_LT((cov - cov.transpose()).norm(), 1e-9 * cov.norm());
  Eigen::SelfAdjointEigenSolver<Matrix6d> solver(cov);
  EXPECT_GT(solver.eigenvalues().minCoeff(), 0.0);
  // Along the corridor (x) only its ends and the sampling texture hold the
  // scan: a much larger variance than across it (about 60x here).
  EXPECT_GT(cov(0, 0), 20.0 * cov(1, 1)) << cov;
  EXPECT_GT(cov(0, 0), 20.0 * cov(2, 2)) << cov;
  // Across it the pose is still recovered.
  EXPECT_LT(std::abs(result->T_target_source.translation().y() - T_true.translation().y()), 0.03);
}

// Degeneracy (Zhang et al. 2016): the corridor's axis is reported as the one
// unconstrained translation direction, a scene with walls both ways has none,
// and the inflated covariance keeps the constrained directions as they were.
TEST(NdtDegeneracy, CorridorAxisIsTheDegenerateDirection) {
  const LocalizerSettings defaults;
  const double ratio = defaults.ndt_degenerate_eigen_ratio;
  const double min_std_m = defaults.ndt_degenerate_std_m;
  auto matcher = make_matcher();

  const auto corridor = make_target(testing::long_corridor(10), 1.0);
  const Eigen::Isometry3d T_corridor = pose_xyz_yaw(0.0, 0.0, 1.5, 0.0);
  auto along = matcher->align(*corridor, make_source(testing::long_corridor(11), T_corridor), T_corridor);
  ASSERT_TRUE(along.ok());
  const NdtDegeneracy d = ndt_translation_degeneracy(along->hessian, ratio);
  ASSERT_EQ(d.degenerate_dims, 1) << "eigenvalues " << d.eigenvalues.transpose();
  EXPECT_GT(std::abs(d.eigenvectors.col(0).x()), 0.95) << d.eigenvectors;
  EXPECT_LT(d.eigenvalues(0), ratio * d.eigenvalues(2));

  const Matrix6d inflated = inflate_degenerate_translation(along->covariance, d, min_std_m);
  EXPECT_GE(inflated(0, 0), 0.95 * min_std_m * min_std_m);
  // Across the corridor and in rotation the match's own (small) variance stays.
  EXPECT_LT(inflated(1, 1), 0.01 * inflated(0, 0));
  EXPECT_LT(inflated(2, 2), 0.01 * inflated(0, 0));
  EXPECT_NEAR(inflated(5, 5), along->covariance(5, 5), 1e-12);
  EXPECT_LT((inflated - inflated.transpose()).norm(), 1e-12 * inflated.norm());
  Eigen::SelfAdjointEigenSolver<Matrix6d> spd(inflated);
  EXPECT_GT(spd.eigenvalues().minCoeff(), 0.0);
  // A variance that is already larger is left alone.
  const Matrix6d again = inflate_degenerate_translation(inflated, d, 0.5 * min_std_m);
  EXPECT_LT((again - inflated).norm(), 1e-12 * inflated.norm());

  const auto room = make_target(testing::three_planes_with_clutter(20), 1.0);
  const Eigen::Isometry3d T_room = pose_xyz_yaw(1.0, -0.5, 1.2, 0.2);
  auto fixed = matcher->align(*room, make_source(testing::three_planes_with_clutter(21), T_room), T_room);
  ASSERT_TRUE(fixed.ok());
  const NdtDegeneracy none = ndt_translation_degeneracy(fixed->hessian, ratio);
  EXPECT_EQ(none.degenerate_dims, 0) << "eigenvalues " << none.eigenvalues.transpose();
  EXPECT_EQ(inflate_degenerate_translation(fixed->covariance, none, min_std_m), fixed->covariance);

  // No curvature at all (no points matched): every direction is degenerate.
  EXPECT_EQ(ndt_translation_degeneracy(Matrix6d::Zero(), ratio).degenerate_dims, 3);
}

TEST(NdtMatcher, ThreadCountDoesNotChangeTheAnswer) {
  const auto world = testing::three_planes_with_clutter(12);
  const auto target = make_target(world, 1.0);
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.3, 0.3, 0.0, 0.1);
  const auto source = make_source(testing::three_planes_with_clutter(13), T_true);
  NdtMatcherSettings one;
  one.num_threads = 1;
  NdtMatcherSettings two;
  two.num_threads = 2;
  const Eigen::Isometry3d guess = pose_xyz_yaw(-0.4, 0.5, 0.0, -0.1) * T_true;
  auto a = make_matcher(one)->align(*target, source, guess);
  auto b = make_matcher(two)->align(*target, source, guess);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->iterations, b->iterations);
  EXPECT_LT(translation_error_m(a->T_target_source, b->T_target_source), 1e-6);
}

// The matcher keeps each point's cells between evaluations of one match:
// a matcher that has just matched another scan on another target (other
// cells, other indices) must give exactly what a fresh matcher gives.
TEST(NdtMatcher, ReusedMatcherGivesTheFreshAnswer) {
  const Eigen::Isometry3d T_true = pose_xyz_yaw(0.3, -0.2, 0.0, 0.08);
  const auto target_a = make_target(testing::three_planes_with_clutter(21), 1.0);
  const auto target_b = make_target(testing::three_planes_with_clutter(22), 1.0);
  const auto source_a = make_source(testing::three_planes_with_clutter(23), T_true);
  const auto source_b = make_source(testing::three_planes_with_clutter(24), T_true);
  const Eigen::Isometry3d guess = pose_xyz_yaw(-0.5, 0.4, 0.0, -0.1) * T_true;
  NdtMatcherSettings settings;
  settings.num_threads = 1;  // one summation order for both matchers
  auto reused = make_matcher(settings);
  ASSERT_TRUE(reused->align(*target_a, source_a, guess).ok());
  auto second = reused->align(*target_b, source_b, guess);
  auto fresh = make_matcher(settings)->align(*target_b, source_b, guess);
  ASSERT_TRUE(second.ok() && fresh.ok());
  EXPECT_EQ(second->iterations, fresh->iterations);
  EXPECT_EQ(second->num_inliers, fresh->num_inliers);
  EXPECT_NEAR(second->score, fresh->score, 1e-9 * fresh->score);
  EXPECT_LT(translation_error_m(second->T_target_source, T_true), 0.02);
}

}  // namespace
}  // namespace fleetmap
