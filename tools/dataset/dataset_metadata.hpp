// DatasetMetadata: the contents of a dataset's metadata.json (see
// docs/dataset-format.md for the file itself). Everything a replay needs to
// interpret the sensor files: the georeference of the map frame, sensor rates,
// the sensor extrinsics, the lidar's ring model, noise parameters, and, for
// simulated runs, the seeds and scenario switches that produced it.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::dataset {

// Current version of the layout; readers refuse newer major versions.
inline constexpr int kDatasetFormatVersion = 1;

// A rigid transform T_base_sensor: maps points from the sensor frame into base.
struct Extrinsic {
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();

  Eigen::Isometry3d as_isometry() const;
};

// One elevation per ring, ring 0 = lowest beam. Drives the scan codec, the
// KITTI ring recovery and, in the simulator, the beam pattern.
struct LidarRingModel {
  std::vector<double> elevations_deg;
  double azimuth_resolution_deg = 0.2;
  double min_range_m = 0.5;
  double max_range_m = 100.0;
  double sweep_period_s = 0.1;
  std::string model = "generic";

  int ring_count() const { return static_cast<int>(elevations_deg.size()); }
  int points_per_ring() const;
};

// A VLP-16-like sensor: 16 beams, -15..+15 deg at 2 deg, 0.2 deg azimuth, 100 m.
LidarRingModel make_16_beam_ring_model();

struct SensorRates {
  double lidar_hz = 10.0;
  double imu_hz = 100.0;
  double gnss_hz = 5.0;
  double wheel_hz = 50.0;
  double ground_truth_hz = 100.0;
};

// How a dataset was produced (simulated runs fill all of it; real recordings
// leave seeds at 0 and `simulated` false).
struct ScenarioInfo {
  bool simulated = false;
  std::uint64_t seed = 0;
  std::uint64_t world_seed = 0;
  int laps = 1;
  int corrupt_regions = 0;
  int changed_regions = 0;
  bool actors = false;
  double route_length_m = 0.0;
};

struct DatasetMetadata {
  int format_version = kDatasetFormatVersion;
  std::string description;
  GeoOrigin origin;           // the map frame: ENU tangent plane at this WGS84 point
  double start_unix_s = 0.0;  // wall-clock of stamp_s == 0 (informative)
  double duration_s = 0.0;
  SensorRates rates;
  Extrinsic lidar_to_base;  // T_base_lidar
  Extrinsic imu_to_base;    // T_base_imu
  // The GNSS antenna's phase centre in base (the lever arm the localizer
  // removes from each fix); zero: fixes are of the base origin.
  Eigen::Vector3d gnss_antenna_in_base_m = Eigen::Vector3d::Zero();
  LidarRingModel lidar;
  // Noise parameters per sensor: noise["imu"]["gyro_noise_density_radps_sqrthz"].
  // Free-form so that recordings can state what their sensors' data sheets say.
  std::map<std::string, std::map<std::string, double>> noise;
  ScenarioInfo scenario;
};

// JSON text (pretty, keys sorted, so that the same metadata gives the same bytes).
std::string metadata_to_json(const DatasetMetadata& metadata);
// Parses and validates; errors name `source` (a path) and the offending key.
Result<DatasetMetadata> metadata_from_json(const std::string& text, const std::string& source);
// Semantic checks shared by the writer and the reader: finite origin, positive
// rates, unit quaternions, ascending ring elevations.
Status validate_metadata(const DatasetMetadata& metadata);

}  // namespace fleetmap::dataset
