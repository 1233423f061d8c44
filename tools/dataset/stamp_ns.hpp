// Stamps as recordings hold them: integer nanoseconds (ROS header stamps,
// MCAP and rosbag2 log times). The simulator counts its sensor clocks in
// nanoseconds and the bag tools convert with these same functions, so a
// stamp survives dataset -> bag -> dataset as the same double.
#pragma once

#include <cmath>
#include <cstdint>

namespace fleetmap::dataset {

constexpr std::int64_t kNsPerS = 1000000000;

// The nearest double to `ns` nanoseconds, in seconds: a division, not
// `ns * 1e-9` (whose two roundings can miss the nearest double), so it is
// also what the dataset's decimal CSV stamps read back as.
inline double seconds_from_ns(std::int64_t ns) { return static_cast<double>(ns) / 1e9; }

// The inverse for stamps made by seconds_from_ns (exact below 2^51 ns, 26 days).
inline std::int64_t ns_from_seconds(double stamp_s) { return std::llround(stamp_s * 1e9); }

// A sensor's sample period in whole nanoseconds (rates that do not divide a
// second run slightly off their nominal rate, as real sensor clocks do).
inline std::int64_t period_ns(double rate_hz) { return std::llround(1e9 / rate_hz); }

}  // namespace fleetmap::dataset
