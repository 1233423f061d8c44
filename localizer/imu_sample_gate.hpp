// ImuSampleGate: keeps readings that cannot be measurements out of the filter.
//
// The strapdown model integrates every sample it is given: one corrupted row
// (an accelerometer reading of 1e6 m/s², a gyro reading of 100 rad/s) puts
// the filter kilometres or a heading off for good (issue 17). Two checks, on
// the raw sample in the IMU frame:
//  - physical limits: a reading beyond the full-scale range of the IMUs a
//    ground robot carries is refused (MEMS parts top out at ±2000 °/s and
//    ±16 g);
//  - single-sample spikes: a reading that jumps from the last accepted one
//    by more than a ground vehicle's dynamics allow between two samples is
//    refused, unless the jump persists: after max_consecutive_spikes refused
//    in a row the next sample is taken as the new level, so a real step (or
//    a recalibrated sensor) is never locked out.
// A refused sample is dropped: the next accepted one is integrated over the
// gap (ukf.hpp), which at 100-200 Hz costs nothing measurable.
//
// Thread safety: none; one gate per Localizer.
#pragma once

#include <cstddef>
#include <optional>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct ImuGateSettings {
  bool enabled = true;
  double max_angular_rate_radps = 35.0;    // per axis; 2000 °/s = 34.9 rad/s
  double max_specific_force_mps2 = 160.0;  // per axis; 16 g = 156.9 m/s²
  // Largest change between neighbouring samples (per axis) that is taken
  // without confirmation, when they are at most max_neighbour_gap_s apart.
  double max_gyro_step_radps = 5.0;
  double max_accel_step_mps2 = 50.0;
  double max_neighbour_gap_s = 0.05;
  int max_consecutive_spikes = 3;

  Status validate() const;
};

enum class ImuGateVerdict { kAccepted, kBeyondLimits, kSpike };

struct ImuGateCounts {
  std::size_t accepted = 0;
  std::size_t beyond_limits = 0;  // refused: beyond the physical limits
  std::size_t spikes = 0;         // refused: a single-sample jump
  std::size_t rejected() const { return beyond_limits + spikes; }
};

class ImuSampleGate {
 public:
  explicit ImuSampleGate(const ImuGateSettings& settings = {}) : settings_(settings) {}

  // The sample's verdict; counts it. Samples come in stamp order.
  ImuGateVerdict check(const ImuSample& sample);

  const ImuGateCounts& counts() const { return counts_; }
  const ImuGateSettings& settings() const { return settings_; }

 private:
  ImuGateSettings settings_;
  ImuGateCounts counts_;
  std::optional<ImuSample> last_accepted_;
  int consecutive_spikes_ = 0;
};

}  // namespace fleetmap
