#include "localizer/horizon_sectors.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap {
namespace {
constexpr double kPi = 3.14159265358979323846;
}

double approximate_atan2(double y, double x) {
  // atan(t) ~ t (pi/4 + 0.273 (1 - t)) on [0, 1] (Rajan et al. 2006,
  // "Efficient approximations for the arctangent function"), by octant.
  const double ax = std::abs(x), ay = std::abs(y);
  const bool steep = ay > ax;
  const double t = steep ? ax / ay : (ax > 0.0 ? ay / ax : 0.0);
  double angle = t * (kPi / 4.0 + 0.273 * (1.0 - t));
  if (steep) angle = kPi / 2.0 - angle;
  if (x < 0.0) angle = kPi - angle;
  return y < 0.0 ? -angle : angle;
}

void raise_horizon(double dx_m, double dy_m, double reach_m, std::vector<float>& horizon_m) {
  if (horizon_m.empty()) return;
  const double bins = static_cast<double>(horizon_m.size());
  const long n = static_cast<long>(horizon_m.size());
  const double centre = std::sqrt(dx_m * dx_m + dy_m * dy_m);
  const float r = static_cast<float>(centre + reach_m);
  auto sector = [&](long b) -> float& { return horizon_m[static_cast<std::size_t>(((b % n) + n) % n)]; };
  if (centre > reach_m) {
    // A superset of the sectors below: the angle within its error bound,
    // the half width by asin(x) <= pi x / 2, a margin for rounding.
    const double a = (approximate_atan2(dy_m, dx_m) + kPi) / (2.0 * kPi) * bins;
    const double spread = (reach_m / centre) * bins / 4.0 + kApproximateAtan2Error / (2.0 * kPi) * bins + 1e-6;
    const auto lo = static_cast<long>(std::floor(a - spread)), hi = static_cast<long>(std::floor(a + spread));
    if (hi - lo < n) {
      bool raises = false;
      std::size_t b = static_cast<std::size_t>(((lo % n) + n) % n);  // one division, then wrap by hand
      for (long k = lo; k <= hi && !raises; ++k) {
        raises = horizon_m[b] < r;
        if (++b == horizon_m.size()) b = 0;
      }
      if (!raises) return;
    }
  }
  // Every sector the column's width covers (at 30 m a 2 m column spans
  // 4 degrees, more than a sector), wrapping around -pi.
  const double half_width = centre > reach_m ? std::asin(reach_m / centre) : kPi;
  const double a = (std::atan2(dy_m, dx_m) + kPi) / (2.0 * kPi) * bins, w = half_width / (2.0 * kPi) * bins;
  const auto first = static_cast<long>(std::floor(a - w)), last = static_cast<long>(std::floor(a + w));
  for (long b = first; b <= std::min(last, first + n - 1); ++b) {
    float& h = sector(b);
    h = std::max(h, r);
  }
}

bool box_may_raise(double min_x_m, double min_y_m, double max_x_m, double max_y_m, double reach_m,
                   const std::vector<std::uint8_t>& wanted) {
  const long n = static_cast<long>(wanted.size());
  if (n == 0 || !(min_x_m <= max_x_m && min_y_m <= max_y_m)) return false;  // no sectors, or no columns
  constexpr double kMargin = 1e-3;  // metres: the rounding of the columns' offsets is ~1e-12 of them
  const double x0 = min_x_m - reach_m - kMargin, x1 = max_x_m + reach_m + kMargin;
  const double y0 = min_y_m - reach_m - kMargin, y1 = max_y_m + reach_m + kMargin;
  if (x0 <= 0.0 && x1 >= 0.0 && y0 <= 0.0 && y1 >= 0.0) return true;  // the sensor is inside: every direction
  // The box lies in an open half plane away from the sensor, so its
  // directions span less than pi around that of its centre.
  const double centre = std::atan2(0.5 * (y0 + y1), 0.5 * (x0 + x1));
  double lo = 0.0, hi = 0.0;
  for (const double x : {x0, x1}) {
    for (const double y : {y0, y1}) {
      double d = std::atan2(y, x) - centre;
      if (d > kPi) d -= 2.0 * kPi;
      if (d < -kPi) d += 2.0 * kPi;
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
  }
  const double bins = static_cast<double>(n);
  const long first = static_cast<long>(std::floor((centre + lo + kPi) / (2.0 * kPi) * bins)) - 1;
  const long last = static_cast<long>(std::floor((centre + hi + kPi) / (2.0 * kPi) * bins)) + 1;
  for (long k = first; k <= std::min(last, first + n - 1); ++k) {
    if (wanted[static_cast<std::size_t>(((k % n) + n) % n)]) return true;
  }
  return false;
}

}  // namespace fleetmap
