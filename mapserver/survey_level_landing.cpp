#include "mapserver/survey_level_landing.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap {

bool beam_lands_on_level_place(double depression_rad, double height_m, double distance_m, double reach_m,
                               double attitude_rad) {
  if (!(height_m > 0.0) || !(distance_m > 0.0) || !(reach_m > 0.0)) return false;
  // The depressions that land within reach: steeper lands nearer.
  const double shallowest = std::atan(height_m / (distance_m + reach_m));
  const double steepest = distance_m > reach_m ? std::atan(height_m / (distance_m - reach_m)) : 1.5707963267948966;
  if (!(attitude_rad > 0.0)) return depression_rad >= shallowest && depression_rad <= steepest;
  const double overlap =
      std::min(steepest, depression_rad + attitude_rad) - std::max(shallowest, depression_rad - attitude_rad);
  return overlap >= attitude_rad;  // half of the 2 * attitude_rad band
}

}  // namespace fleetmap
