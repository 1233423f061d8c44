#include "localizer/fast_exp.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

namespace fleetmap {
namespace {

// Over the range the NDT cost uses (exponents in [-87, 0]) and a little
// above: relative error against double's exp within 4 float ulps.
TEST(FastExp, WithinFourUlpsOfStdExp) {
  std::vector<float> in;
  for (float x = kFastExpMinArg; x <= 10.0f; x += 1.0f / 1024.0f) in.push_back(x);
  in.push_back(0.0f);
  in.push_back(-0.0f);
  in.push_back(1e-30f);
  std::vector<float> out(in.size());
  fast_exp(in.data(), out.data(), in.size());
  double worst = 0.0;
  float worst_x = 0.0f;
  for (std::size_t i = 0; i < in.size(); ++i) {
    const double want = std::exp(static_cast<double>(in[i]));
    const double rel = std::abs(static_cast<double>(out[i]) - want) / want;
    if (rel > worst) worst = rel, worst_x = in[i];
  }
  EXPECT_LT(worst, 4.0 * static_cast<double>(std::numeric_limits<float>::epsilon())) << "at x = " << worst_x;
  EXPECT_EQ(out[in.size() - 3], 1.0f);  // e^0 is exactly 1
}

TEST(FastExp, UnderflowNaNAndSaturation) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<float> in = {-87.5f, -200.0f, -inf, nan, 88.0f, 1000.0f, inf};
  std::vector<float> out(in.size(), -1.0f);
  fast_exp(in.data(), out.data(), in.size());
  EXPECT_EQ(out[0], 0.0f);
  EXPECT_EQ(out[1], 0.0f);
  EXPECT_EQ(out[2], 0.0f);
  EXPECT_EQ(out[3], 0.0f);  // NaN: no contribution, never NaN out
  EXPECT_TRUE(std::isfinite(out[4]));
  EXPECT_NEAR(static_cast<double>(out[4]) / std::exp(88.0), 1.0, 1e-6);
  EXPECT_EQ(out[5], out[4]);  // saturates at e^88, finite
  EXPECT_EQ(out[6], out[4]);
}

// Arrays longer than the internal chunk, in place.
TEST(FastExp, LongArraysInPlace) {
  std::vector<float> v(1000);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = -0.05f * static_cast<float>(i);
  const std::vector<float> in = v;
  fast_exp(v.data(), v.data(), v.size());
  for (std::size_t i = 0; i < v.size(); ++i) {
    const double want = std::exp(static_cast<double>(in[i]));
    ASSERT_NEAR(static_cast<double>(v[i]), want,
                4.0 * static_cast<double>(std::numeric_limits<float>::epsilon()) * want)
        << i;
  }
}

}  // namespace
}  // namespace fleetmap
