// KITTI recordings as fleetmap recordings: the odometry benchmark's
// sequences and the raw data's drives (Geiger et al., IJRR 2013), read into
// the sensor messages of localizer/sensor_data.hpp with fleetmap's frames,
// units and time base, then written as a fleetmap dataset directory.
//
// Why convert rather than stream KITTI directly: a converted directory is a
// dataset like a simulated one, so `fleetmap dataset info`, `localize`,
// `eval` and everything that takes a DatasetReader work on it unchanged, its
// stream, seek and validation are the tested ones, and the slow parts
// (thousands of small text files, ring recovery) are paid once.
//
// Frames (docs/dataset-format.md, "KITTI recordings", has the full mapping):
//  - lidar = the Velodyne frame (x forward, y left, z up);
//  - base  = the Velodyne frame moved down to the ground by lidar_height_m
//    (KITTI's car carries the HDL-64E 1.73 m up with its axes along the car);
//  - imu   = the OXTS RT3003 frame (raw drives: T_velo_imu from
//    calib_imu_to_velo.txt);
//  - map   = ENU at the first OXTS fix (raw), or, for odometry sequences that
//    have no georeference, the pose of base at the first scan with its x
//    axis taken as east (the origin is then nominal, options.origin).
#pragma once

#include <string>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/dataset/dataset_metadata.hpp"
#include "tools/dataset/dataset_writer.hpp"
#include "tools/dataset/kitti_reader.hpp"

namespace fleetmap::dataset {

// One velodyne .bin of a recording and when it was taken. KITTI timestamps a
// sweep at the moment the lidar faced forward (the camera trigger) unless the
// drive has velodyne_points/timestamps_start.txt; fleetmap stamps a sweep at
// its first point, so the stamp is derived when the scan is read.
struct KittiScanRef {
  std::string path;
  double reference_s = 0.0;      // seconds since the recording's start
  bool reference_is_start = false;  // true: reference_s is the sweep's start
};

struct KittiRecording {
  std::string source;           // the sequence or drive directory
  DatasetMetadata metadata;     // real-recording metadata (simulated = false)
  std::vector<KittiScanRef> scans;
  std::vector<ImuSample> imu;
  std::vector<GnssFix> gnss;
  std::vector<WheelSpeed> wheel;
  std::vector<PoseStamped> ground_truth;  // T_map_base
  Eigen::Isometry3d T_base_lidar = Eigen::Isometry3d::Identity();
};

struct KittiOdometryOptions {
  // poses.txt of the sequence; empty = SEQUENCE/poses.txt when it exists, else
  // SEQUENCE/../../poses/<name>.txt (the benchmark's layout). No poses file
  // (test sequences 11-21) means no ground truth.
  std::string poses_path;
  // Odometry sequences carry no GNSS: the map frame's WGS84 origin is nominal
  // (default: Karlsruhe, where KITTI was recorded).
  GeoOrigin origin{49.0110, 8.4237, 112.0};
  double lidar_height_m = 1.73;
  double sweep_period_s = 0.1;
};

struct KittiRawOptions {
  // Where calib_imu_to_velo.txt is; empty = DRIVE, then DRIVE/.. (the raw
  // data's date folder).
  std::string calib_dir;
  double lidar_height_m = 1.73;
  double sweep_period_s = 0.1;
  // KITTI has no wheel encoders. When true, wheel.csv gets the OXTS forward
  // velocity vf (an INS output, so not independent of the GNSS/IMU).
  bool wheel_from_oxts_velocity = false;
};

// SEQUENCE/{velodyne/*.bin, times.txt, calib.txt[, poses.txt]}.
// Errors name the file (and line): kNotFound for a missing file or folder,
// kInvalidArgument for malformed, NaN, unordered or miscounted text.
Result<KittiRecording> read_kitti_odometry(const std::string& sequence_dir, const KittiOdometryOptions& options = {});

// DRIVE/{velodyne_points/{data/*.bin, timestamps.txt[, timestamps_start.txt]},
// oxts/{data/*.txt, timestamps.txt}} plus calib_imu_to_velo.txt. Same errors.
Result<KittiRecording> read_kitti_raw(const std::string& drive_dir, const KittiRawOptions& options = {});

// Reads scan `index` with rings and per-point times recovered
// (kitti_reader.hpp) and stamps it at its first point. `out` is reused.
// Points no HDL-64E beam can have measured are dropped and counted in
// `dropped_points` (when given): elevations more than
// kKittiElevationMarginDeg beyond the ring model's lowest or highest beam
// (KITTI's motion compensation and per-laser calibration push a few points
// there) and ranges beyond its max_range_m.
inline constexpr double kKittiElevationMarginDeg = 0.6;  // inside the scan codec's +-0.635 deg residual
Status read_kitti_recording_scan(const KittiRecording& recording, std::size_t index, LidarScan* out,
                                 std::size_t* dropped_points = nullptr);

struct KittiImportResult {
  std::size_t scans = 0;
  std::size_t points = 0;
  std::size_t dropped_points = 0;  // see read_kitti_recording_scan
  std::size_t imu = 0;
  std::size_t gnss = 0;
  std::size_t wheel = 0;
  std::size_t ground_truth = 0;
  double duration_s = 0.0;
};

// Writes `recording` as a fleetmap dataset directory (DatasetWriter).
Result<KittiImportResult> import_kitti(const KittiRecording& recording, const std::string& out_dir,
                                       const DatasetWriterOptions& options = {});

}  // namespace fleetmap::dataset
