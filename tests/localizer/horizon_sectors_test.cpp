#include "localizer/horizon_sectors.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <utility>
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

// box_may_raise is a superset test: when it says a box cannot raise a
// wanted sector, no column centred in the box covers one (by the exact
// angles), whatever the horizon held. Boxes near, far, around the sensor,
// astride -pi and thin; columns on the box's corners and edges too.
TEST(HorizonSectors, BoxesThatCannotRaiseAWantedSectorCoverNone) {
  std::mt19937 rng(18);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double reach = 0.7072 * 2.0;
  std::size_t skipped = 0, kept = 0;
  for (const int bins : {1, 2, 7, 180, 360, 4096}) {
    for (int trial = 0; trial < 4000; ++trial) {
      // Box: a random corner up to 120 m away, sides 0 to 40 m; every 8th astride the -x axis (-pi).
      double x0 = -120.0 + 240.0 * unit(rng), y0 = -120.0 + 240.0 * unit(rng);
      if (trial % 8 == 0) y0 = -20.0 * unit(rng);
      if (trial % 8 == 0 && x0 > 0.0) x0 = -x0;
      const double w = trial % 5 == 0 ? 0.0 : 40.0 * unit(rng), h = trial % 7 == 0 ? 0.0 : 40.0 * unit(rng);
      // A few wanted sectors (as an unsupported point or five would set).
      std::vector<std::uint8_t> wanted(static_cast<std::size_t>(bins), 0);
      const int count = 1 + static_cast<int>(unit(rng) * 6);
      for (int k = 0; k < count; ++k) wanted[static_cast<std::size_t>(unit(rng) * bins) % bins] = 1;
      if (box_may_raise(x0, y0, x0 + w, y0 + h, reach, wanted)) {
        ++kept;
        continue;
      }
      ++skipped;
      for (int c = 0; c < 200; ++c) {
        // Columns anywhere in the box, a third of them on its border.
        double dx = x0 + w * unit(rng), dy = y0 + h * unit(rng);
        if (c % 3 == 0) dx = c % 2 ? x0 : x0 + w;
        if (c % 3 == 1 && c % 2) dy = c % 4 == 1 ? y0 : y0 + h;
        std::vector<float> horizon(static_cast<std::size_t>(bins), 0.0f);
        raise_horizon_reference(dx, dy, reach, horizon);
        for (int b = 0; b < bins; ++b) {
          ASSERT_FALSE(wanted[static_cast<std::size_t>(b)] && horizon[static_cast<std::size_t>(b)] > 0.0f)
              << "bins " << bins << " box " << x0 << ", " << y0 << " + " << w << " x " << h << " column " << dx << ", "
              << dy << " sector " << b;
        }
      }
    }
  }
  // The test means something: most boxes are skipped, some are not.
  EXPECT_GT(skipped, 10000u);
  EXPECT_GT(kept, 1000u);
}

// No wanted sector, an empty box (no columns) or no sectors: nothing to raise.
TEST(HorizonSectors, NothingWantedOrNoColumnsRaisesNothing) {
  const std::vector<std::uint8_t> none(180, 0), all(180, 1), empty;
  EXPECT_FALSE(box_may_raise(10.0, 10.0, 20.0, 20.0, 1.4, none));
  EXPECT_TRUE(box_may_raise(10.0, 10.0, 20.0, 20.0, 1.4, all));
  EXPECT_FALSE(box_may_raise(1.0, 1.0, -1.0, -1.0, 1.4, all));  // min > max: a tile without columns
  EXPECT_FALSE(box_may_raise(10.0, 10.0, 20.0, 20.0, 1.4, empty));
  // The sensor inside the grown box: every direction.
  std::vector<std::uint8_t> one(180, 0);
  one[0] = 1;
  EXPECT_TRUE(box_may_raise(1.0, 1.0, 5.0, 5.0, 1.4, one));
}

// FreeSpaceChecker::map_horizon raises the tiles' columns farthest first
// (so that the near ones mostly settle on raise_horizon's cheap test): the
// horizon must not depend on the order of the columns, bit for bit.
TEST(HorizonSectors, TheOrderOfTheColumnsChangesNoSector) {
  std::mt19937 rng(22);
  std::uniform_real_distribution<double> coordinate(-90.0, 90.0);
  const double reach = 0.7072 * 2.0;
  for (const std::size_t bins : {7, 180, 360}) {
    for (int trial = 0; trial < 20; ++trial) {
      std::vector<std::pair<double, double>> columns(500);
      for (auto& c : columns) c = {coordinate(rng), coordinate(rng)};
      auto horizon_of = [&](const std::vector<std::pair<double, double>>& order) {
        std::vector<float> horizon(bins, 0.0f);
        for (const auto& [dx, dy] : order) raise_horizon(dx, dy, reach, horizon);
        return horizon;
      };
      const std::vector<float> as_given = horizon_of(columns);
      auto farthest_first = columns;
      std::sort(farthest_first.begin(), farthest_first.end(), [](const auto& a, const auto& b) {
        return a.first * a.first + a.second * a.second > b.first * b.first + b.second * b.second;
      });
      auto shuffled = columns;
      std::shuffle(shuffled.begin(), shuffled.end(), rng);
      EXPECT_EQ(horizon_of(farthest_first), as_given) << "bins " << bins << " trial " << trial;
      EXPECT_EQ(horizon_of(shuffled), as_given) << "bins " << bins << " trial " << trial;
      EXPECT_GT(*std::max_element(as_given.begin(), as_given.end()), 0.0f);
    }
  }
}

}  // namespace
}  // namespace fleetmap
