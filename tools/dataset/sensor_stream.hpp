// SensorStream: every sensor of a recording as one time-ordered sequence of
// messages, with seek by time. Everything that replays data (localizer,
// repair, evaluation) consumes this interface, whatever the source: a fleetmap
// dataset directory (tools/dataset/dataset_reader.hpp) or a KITTI sequence
// (tools/dataset/kitti_reader.hpp).
#pragma once

#include <cstdint>
#include <variant>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap::dataset {

// Ground truth travels in the stream only when asked for (scoring, tests):
// a localizer must never see it by accident.
struct GroundTruthPose {
  PoseStamped pose;
};

using SensorMessage = std::variant<ImuSample, WheelSpeed, GnssFix, LidarScan, GroundTruthPose>;

enum class SensorKind : std::uint8_t { kImu = 0, kWheel, kGnss, kLidar, kGroundTruth };
inline constexpr int kSensorKindCount = 5;
const char* sensor_kind_name(SensorKind kind);
SensorKind kind_of(const SensorMessage& message);
double stamp_of(const SensorMessage& message);

struct StreamOptions {
  bool imu = true;
  bool wheel = true;
  bool gnss = true;
  bool lidar = true;
  bool ground_truth = false;
  // A sweep's stamp is its first point; a real driver hands the sweep over
  // when it is complete. When true, scans are ordered at stamp + sweep period
  // (the message's stamp_s is unchanged), which is what a causal replay needs.
  bool scans_at_sweep_end = false;
};

class SensorStream {
 public:
  virtual ~SensorStream() = default;
  // Fills `out` with the next message in time order and returns true, or
  // returns false at the end. Ties in time are broken by SensorKind order.
  // When `out` already holds a LidarScan its point buffer is reused.
  virtual Result<bool> next(SensorMessage* out) = 0;
  // Positions the stream so that next() returns the first message whose
  // ordering time is >= stamp_s. O(log n).
  virtual Status seek(double stamp_s) = 0;
  virtual double start_s() const = 0;
  virtual double end_s() const = 0;
};

}  // namespace fleetmap::dataset
