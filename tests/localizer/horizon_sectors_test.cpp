#include "localizer/horizon_sectors.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace fleetmap {
namespace {

constexpr double kPi = 3.14159265358979323846;

// The obvious horizon update: the exact angles for every column.
void raise_horizon_reference(double dx, double dy, double reach, std::vector<float>& horizon) {
  const double bins = static_cast<double>(horizon.size());
  const long n = static_cast<long>(horizon.size());
  const double centre = std::sqrt(dx * dx + dy * dy);
  const float r = static_cast<float>(centre + reach);
  const double half_width = centre > reach ? std::asin(reach / centre) : kPi;
  const double a = (std::atan2(dy, dx) + kPi) / (2.0 * kPi) * bins, w = half_width / (2.0 * kPi) * bins;
  const auto first = static_cast<long>(std::floor(a - w)), last = static_cast<long>(std::floor(a + w));
  for (long b = first; b <= std::min(last, first + n - 1); ++b) {
    float& h = horizon[static_cast<std::size_t>(((b % n) + n) % n)];
    h = std::max(h, r);
  }
}

// The cheap angle's error is a smooth function of t = min / max in each
// octant (derivative below 1.1), so a step of 1e-7 in t bounds it between
// samples to within 1e-7 of the largest sampled error.
TEST(HorizonSectors, ApproximateAtan2StaysWithinItsBound) {
  double worst = 0.0;
  for (int octant = 0; octant < 8; ++octant) {
    for (int i = 0; i <= 10000000; i += 1) {
      const double t = i * 1e-7;
      double x = 1.0, y = t;
      if (octant & 1) std::swap(x, y);
      if (octant & 2) x = -x;
      if (octant & 4) y = -y;
      double e = std::abs(approximate_atan2(y, x) - std::atan2(y, x));
      e = std::min(e, 2.0 * kPi - e);  // the same direction across -pi
      worst = std::max(worst, e);
    }
  }
  EXPECT_LT(worst + 1e-7, kApproximateAtan2Error);
  EXPECT_GT(worst, 0.001);  // the bound is not vacuous: the approximation is rough
  EXPECT_EQ(approximate_atan2(0.0, 0.0), 0.0);
}

// Columns in random order, near (inside their own width) and far, on the
// sector borders and across -pi: after every column the horizon is the
// reference's bit for bit, at several sector counts.
TEST(HorizonSectors, RaisesTheSectorsTheExactAnglesGive) {
  std::mt19937 rng(16);
  for (const std::size_t bins : {1, 2, 7, 180, 360, 4096}) {
    std::vector<float> fast(bins, 0.0f), reference(bins, 0.0f);
    std::uniform_real_distribution<double> coordinate(-80.0, 80.0), near(-2.0, 2.0), angle(-kPi, kPi), range(0.5, 90.0);
    const double reach = 0.7072 * 2.0;
    for (int column = 0; column < 20000; ++column) {
      double dx = 0.0, dy = 0.0;
      switch (column % 4) {
        case 0:
          dx = coordinate(rng);
          dy = coordinate(rng);
          break;
        case 1:
          dx = near(rng);
          dy = near(rng);
          break;
        case 2: {  // on a sector border
          const double border = -kPi + 2.0 * kPi * static_cast<double>(rng() % bins) / static_cast<double>(bins);
          const double d = range(rng);
          dx = d * std::cos(border);
          dy = d * std::sin(border);
          break;
        }
        default: {  // just either side of -pi
          const double d = range(rng);
          dx = -d;
          dy = (rng() % 2 ? 1e-12 : -1e-12) * d;
          break;
        }
      }
      raise_horizon(dx, dy, reach, fast);
      raise_horizon_reference(dx, dy, reach, reference);
      ASSERT_EQ(fast, reference) << "bins " << bins << " column " << column << " at " << dx << ", " << dy;
    }
  }
}

}  // namespace
}  // namespace fleetmap
