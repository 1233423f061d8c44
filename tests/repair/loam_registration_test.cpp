// The least-squares core of LOAM (repair/loam_registration.hpp): the
// analytic gradient against central differences of the cost, for lines and
// planes and every kernel, at a pose far from the origin; Gauss-Newton on a
// synthetic scene with a known offset; the degenerate direction of a
// corridor left alone; and poses kept on SE(3) when they are chained the
// way the odometry chains them every sweep.
#include "repair/loam_registration.hpp"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "repair/loam_deskew.hpp"

namespace fleetmap {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

Eigen::Isometry3d pose(double x, double y, double z, double roll, double pitch, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

double so3_deviation(const Eigen::Isometry3d& T) {
  return (T.linear().transpose() * T.linear() - Eigen::Matrix3d::Identity()).norm();
}

// Random lines and planes near the points, source points in a sensor frame.
std::vector<LoamCorrespondence> random_correspondences(std::mt19937& rng, int count) {
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<LoamCorrespondence> out(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) {
    LoamCorrespondence& c = out[static_cast<std::size_t>(i)];
    c.p_source = Eigen::Vector3f(20.0f * u(rng), 20.0f * u(rng), 3.0f * u(rng));
    c.q_target = Eigen::Vector3f(60.0f + 20.0f * u(rng), -30.0f + 20.0f * u(rng), 3.0f * u(rng));
    c.direction = Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized();
    c.kind = i % 2 == 0 ? LoamCorrespondence::kLine : LoamCorrespondence::kPlane;
  }
  return out;
}

TEST(LoamRegistration, AnalyticGradientMatchesCentralDifferences) {
  std::mt19937 rng(3);
  // Residuals of a few centimetres to metres, so every kernel's regions are hit.
  const std::vector<LoamCorrespondence> cs = random_correspondences(rng, 200);
  const Eigen::Isometry3d T = pose(55.0, -28.0, 0.4, 0.02, -0.03, 0.6);
  for (const RobustKernel kernel : {RobustKernel::kNone, RobustKernel::kHuber, RobustKernel::kCauchy}) {
    const NormalEquations eq = accumulate_normal_equations(cs, T, kernel, 0.5);
    ASSERT_EQ(eq.count, 200);
    const double h = 1e-6;
    for (int i = 0; i < 6; ++i) {
      Vector6d d = Vector6d::Zero();
      d(i) = h;
      // The increment about the sensor (R <- Exp(phi) R, t <- t + rho),
      // without re-orthonormalisation, so the difference is exactly along it.
      auto incremented = [&](const Vector6d& delta) {
        Eigen::Isometry3d out = T;
        out.linear() = loam_so3_exp(delta.tail<3>()) * T.linear();
        out.translation() = T.translation() + delta.head<3>();
        return out;
      };
      const double plus = accumulate_normal_equations(cs, incremented(d), kernel, 0.5).cost;
      const double minus = accumulate_normal_equations(cs, incremented(-d), kernel, 0.5).cost;
      const double numeric = (plus - minus) / (2.0 * h);
      EXPECT_NEAR(eq.g(i), numeric, 1e-4 * std::max(1.0, std::abs(numeric)))
          << "kernel " << static_cast<int>(kernel) << " component " << i;
    }
  }
}

// Points on a box-like scene (ground, three walls, two vertical edges) seen
// from a pose offset by 0.4 m and 3 deg; correspondences to the true
// surfaces. Gauss-Newton from the identity must land on the offset.
TEST(LoamRegistration, GaussNewtonRecoversAKnownOffset) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Isometry3d T_true = pose(0.3, -0.2, 0.1, 0.5 * kDeg, -0.7 * kDeg, 3.0 * kDeg);
  std::vector<LoamCorrespondence> cs;
  auto add = [&](const Eigen::Vector3d& world, const Eigen::Vector3d& q, const Eigen::Vector3d& dir, std::uint8_t kind) {
    LoamCorrespondence c;
    c.p_source = (T_true.inverse() * world).cast<float>();
    c.q_target = q.cast<float>();
    c.direction = dir.normalized().cast<float>();
    c.kind = kind;
    cs.push_back(c);
  };
  for (int i = 0; i < 300; ++i) {
    add({15.0 * u(rng), 15.0 * u(rng), 0.0}, {0.0, 0.0, 0.0}, Eigen::Vector3d::UnitZ(), LoamCorrespondence::kPlane);
    add({12.0, 10.0 * u(rng), 3.0 + 3.0 * u(rng)}, {12.0, 0.0, 0.0}, Eigen::Vector3d::UnitX(), LoamCorrespondence::kPlane);
    add({10.0 * u(rng), -9.0, 3.0 + 3.0 * u(rng)}, {0.0, -9.0, 0.0}, Eigen::Vector3d::UnitY(), LoamCorrespondence::kPlane);
    const Eigen::Vector3d n(1.0, 1.0, 0.0);
    const Eigen::Vector3d along = Eigen::Vector3d(1.0, -1.0, 0.0).normalized();
    add(Eigen::Vector3d(-8.0, -8.0, 0.0) + 8.0 * u(rng) * along + Eigen::Vector3d(0.0, 0.0, 3.0 + 2.0 * u(rng)),
        {-8.0, -8.0, 0.0}, n, LoamCorrespondence::kPlane);
  }
  for (int i = 0; i < 50; ++i) {
    add({6.0, 4.0, 2.5 + 2.0 * u(rng)}, {6.0, 4.0, 0.0}, Eigen::Vector3d::UnitZ(), LoamCorrespondence::kLine);
    add({-3.0, 7.0, 2.5 + 2.0 * u(rng)}, {-3.0, 7.0, 0.0}, Eigen::Vector3d::UnitZ(), LoamCorrespondence::kLine);
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int it = 0; it < 10; ++it) {
    const NormalEquations eq = accumulate_normal_equations(cs, T, RobustKernel::kCauchy, 0.1);
    const SolveStep step = solve_step(eq, 1e-3, 0.02);
    EXPECT_EQ(step.degenerate_directions, 0);
    T = apply_increment(step.delta, T);
  }
  const Eigen::Isometry3d err = T_true.inverse() * T;
  EXPECT_LT(err.translation().norm(), 1e-5) << "estimated " << T.translation().transpose() << " true "
                                            << T_true.translation().transpose();
  EXPECT_LT(Eigen::AngleAxisd(err.linear()).angle(), 1e-6);
}

// Ground and two long walls along x: x is not observed, so the step must
// not move along it (solution remapping) while it fixes y.
TEST(LoamRegistration, LeavesTheUnobservedDirectionOfACorridorAlone) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Isometry3d T_true = pose(0.0, 0.2, 0.0, 0.0, 0.0, 0.0);
  std::vector<LoamCorrespondence> cs;
  auto add_plane = [&](const Eigen::Vector3d& world, const Eigen::Vector3d& q, const Eigen::Vector3d& n) {
    LoamCorrespondence c;
    c.p_source = (T_true.inverse() * world).cast<float>();
    c.q_target = q.cast<float>();
    c.direction = n.cast<float>();
    c.kind = LoamCorrespondence::kPlane;
    cs.push_back(c);
  };
  for (int i = 0; i < 300; ++i) {
    add_plane({20.0 * u(rng), 4.0 * u(rng), 0.0}, {0.0, 0.0, 0.0}, Eigen::Vector3d::UnitZ());
    add_plane({20.0 * u(rng), 5.0, 3.0 + 3.0 * u(rng)}, {0.0, 5.0, 0.0}, Eigen::Vector3d::UnitY());
    add_plane({20.0 * u(rng), -5.0, 3.0 + 3.0 * u(rng)}, {0.0, -5.0, 0.0}, Eigen::Vector3d::UnitY());
  }
  // The prior is 0.5 m off along the corridor, which nothing can correct.
  Eigen::Isometry3d T = pose(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
  SolveStep step;
  for (int it = 0; it < 5; ++it) {
    step = solve_step(accumulate_normal_equations(cs, T, RobustKernel::kNone, 0.1), 0.0, 0.02);
    T = apply_increment(step.delta, T);
  }
  EXPECT_EQ(step.degenerate_directions, 1);
  EXPECT_NEAR(T.translation().x(), 0.5, 1e-9) << "moved along the unobserved axis";
  EXPECT_NEAR(T.translation().y(), 0.2, 1e-6);
}

// The normal matrix of one scene seen from the same relative pose must not
// depend on where the target frame's origin is: with the increment about
// the frame's origin, a sensor 300 m away had its smallest eigenvalue (a
// height/pitch mix) fall by ~100x and the remapping froze it, which made
// pitch run away on long runs. About the sensor the spectra agree.
TEST(LoamRegistration, ConditioningDoesNotDependOnTheDistanceFromTheOrigin) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  // A street: ground, two facades along x, a few poles.
  std::vector<LoamCorrespondence> local;
  auto add = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& dir, std::uint8_t kind) {
    LoamCorrespondence c;
    c.p_source = p.cast<float>();
    c.q_target = p.cast<float>();
    c.direction = dir.normalized().cast<float>();
    c.kind = kind;
    local.push_back(c);
  };
  for (int i = 0; i < 400; ++i) {
    add({30.0 * u(rng), 6.0 * u(rng), -1.8}, Eigen::Vector3d::UnitZ(), LoamCorrespondence::kPlane);
    add({30.0 * u(rng), 7.0, 2.0 + 2.0 * u(rng)}, Eigen::Vector3d::UnitY(), LoamCorrespondence::kPlane);
    add({30.0 * u(rng), -7.0, 2.0 + 2.0 * u(rng)}, Eigen::Vector3d::UnitY(), LoamCorrespondence::kPlane);
  }
  for (int i = 0; i < 40; ++i) add({8.0 * (i % 5) - 16.0, 6.5, 2.0 * u(rng)}, Eigen::Vector3d::UnitZ(), LoamCorrespondence::kLine);
  auto spectrum = [&](const Eigen::Isometry3d& T_target_sensor) {
    std::vector<LoamCorrespondence> cs = local;
    for (LoamCorrespondence& c : cs) c.q_target = (T_target_sensor * c.q_target.cast<double>()).cast<float>();
    const NormalEquations eq = accumulate_normal_equations(cs, T_target_sensor, RobustKernel::kCauchy, 0.1);
    return solve_step(eq, 1e-3, 0.02, 0.001);
  };
  const SolveStep near = spectrum(pose(0.0, 0.0, 0.0, 0.0, 0.0, 0.3));
  const SolveStep far = spectrum(pose(300.0, -200.0, 5.0, 0.0, 0.0, 0.3));
  EXPECT_GT(near.min_eigenvalue, 0.01);
  EXPECT_NEAR(far.min_eigenvalue, near.min_eigenvalue, 1e-6 * near.min_eigenvalue)
      << "near " << near.min_eigenvalue << " far " << far.min_eigenvalue;
  EXPECT_EQ(far.degenerate_directions, near.degenerate_directions);
}

// The odometry chains its pose every sweep as T_curr = T_prev * (T_prev^-1 *
// T_solved). Eigen's Isometry inverse() transposes the rotation, so a
// rotation off SO(3) by e gives back one off by 2e: unprojected, rounding
// doubles every sweep. loam_orthonormalized keeps the chain on SO(3).
TEST(LoamRegistration, ChainedPosesStayOnSO3) {
  Eigen::Isometry3d T = pose(40.0, 10.0, 1.0, 0.01, 0.02, 0.3);
  T.linear() *= 1.0 + 1e-10;  // a rotation slightly off SO(3)
  const double initial = so3_deviation(T);
  Eigen::Isometry3d raw = T;
  Eigen::Isometry3d projected = loam_orthonormalized(T);
  EXPECT_LT(so3_deviation(projected), 1e-14);
  const Eigen::Isometry3d step = pose(0.15, 0.0, 0.0, 0.0, 0.0, 0.01);
  for (int k = 0; k < 20; ++k) {
    // The solver's output is on SO(3) (apply_increment projects it).
    const Eigen::Isometry3d solved_raw = apply_increment(Vector6d::Zero(), raw * step);
    raw = raw * (raw.inverse() * solved_raw);
    const Eigen::Isometry3d solved = apply_increment(Vector6d::Zero(), projected * step);
    projected = loam_orthonormalized(projected * loam_orthonormalized(projected.inverse() * solved));
  }
  EXPECT_GT(so3_deviation(raw), 1000.0 * initial) << "the mechanism this guards against";
  EXPECT_LT(so3_deviation(projected), 1e-14);
}

}  // namespace
}  // namespace fleetmap
