// The localization methods fleetmap compares, named as in the paper's
// Table I (Li Qingqing et al.), plus the method that goes beyond it.
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace fleetmap {

enum class LocalizerMethod {
  kGnss,         // "GNSS": the receiver's fixes and heading as they come
  kImu,          // "IMU": dead reckoning, GNSS for the start and while standing still
  kNdtPlus,      // "NDT+": NDT scan matching, GNSS for the initial pose and a reset on jumps
  kNdtPlusPlus,  // "NDT++": NDT corrected UKF with IMU between scans, GNSS as guard
  // "NDT++W": NDT++ plus wheel speed with estimated scale and the
  // non-holonomic constraint, GNSS fused with an estimated bias (the offset
  // the paper measured but did not model), and low-validity tiles left out.
  kNdtPlusPlusWheel,
  // "LOAM": lidar odometry and mapping (Zhang & Singh 2014), GNSS only for
  // the initial pose, no map. It runs in repair/ (repair/loam_localizer.hpp),
  // which the map localizer here cannot depend on: Localizer refuses it.
  kLoam,
};

inline const char* method_name(LocalizerMethod m) {
  switch (m) {
    case LocalizerMethod::kGnss: return "gnss";
    case LocalizerMethod::kImu: return "imu";
    case LocalizerMethod::kNdtPlus: return "ndt+";
    case LocalizerMethod::kNdtPlusPlus: return "ndt++";
    case LocalizerMethod::kNdtPlusPlusWheel: return "ndt++w";
    case LocalizerMethod::kLoam: return "loam";
  }
  return "?";
}

inline std::vector<LocalizerMethod> all_methods() {
  return {LocalizerMethod::kGnss, LocalizerMethod::kImu, LocalizerMethod::kNdtPlus, LocalizerMethod::kNdtPlusPlus,
          LocalizerMethod::kNdtPlusPlusWheel, LocalizerMethod::kLoam};
}

inline std::optional<LocalizerMethod> parse_method(const std::string& text) {
  for (LocalizerMethod m : all_methods()) {
    if (text == method_name(m)) return m;
  }
  return std::nullopt;
}

inline bool method_uses_map(LocalizerMethod m) {
  return m == LocalizerMethod::kNdtPlus || m == LocalizerMethod::kNdtPlusPlus ||
         m == LocalizerMethod::kNdtPlusPlusWheel;
}

}  // namespace fleetmap
