// The dataset's per-sensor CSV files: their file names, columns, and the
// conversions between rows and the sensor message types
// (localizer/sensor_data.hpp). docs/dataset-format.md documents each column.
#pragma once

#include <string>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/dataset/csv_table.hpp"

namespace fleetmap::dataset {

// File names inside a dataset directory.
namespace files {
inline constexpr const char* kMetadata = "metadata.json";
inline constexpr const char* kImu = "imu.csv";
inline constexpr const char* kGnss = "gnss.csv";
inline constexpr const char* kWheel = "wheel.csv";
inline constexpr const char* kGroundTruth = "ground_truth.csv";
inline constexpr const char* kGroundTruthTum = "ground_truth.tum";
inline constexpr const char* kScans = "scans.bin";
inline constexpr const char* kScanIndex = "scans.idx";
inline constexpr const char* kPriorMap = "prior_map.pcd";
inline constexpr const char* kPriorMapViewpoints = "prior_map_viewpoints.csv";  // mapserver/survey_viewpoints.hpp
inline constexpr const char* kTruthDir = "truth";
inline constexpr const char* kTruthRegions = "truth/regions.json";
inline constexpr const char* kTruthScene = "truth/current_scene.pcd";
inline constexpr const char* kTruthImuBias = "truth/imu_bias.csv";
inline constexpr const char* kTruthGnssError = "truth/gnss_error.csv";
}  // namespace files

std::vector<CsvColumn> imu_columns();
std::vector<CsvColumn> gnss_columns();
std::vector<CsvColumn> wheel_columns();
std::vector<CsvColumn> ground_truth_columns();
std::vector<CsvColumn> truth_imu_bias_columns();
std::vector<CsvColumn> truth_gnss_error_columns();
std::vector<std::string> column_names(const std::vector<CsvColumn>& columns);

// Row <-> message. Rows have as many values as the matching *_columns().
void to_row(const ImuSample& m, double* row);
void to_row(const GnssFix& m, double* row);
void to_row(const WheelSpeed& m, double* row);
void to_row(const PoseStamped& m, double* row);

// Whole files, validated (file:line errors; see csv_table.hpp). GNSS rows
// are also range-checked: latitude, longitude, positive std, heading_valid 0
// or 1, and a valid heading within ±2π (a heading in degrees is refused).
Result<std::vector<ImuSample>> read_imu_csv(const std::string& path);
Result<std::vector<GnssFix>> read_gnss_csv(const std::string& path);
Result<std::vector<WheelSpeed>> read_wheel_csv(const std::string& path);
Result<std::vector<PoseStamped>> read_ground_truth_csv(const std::string& path);
// The simulator's truth files, checked (columns, stamps, 0/1 flags) and dropped.
Status validate_truth_imu_bias_csv(const std::string& path);
Status validate_truth_gnss_error_csv(const std::string& path);

// TUM trajectory format (`t x y z qx qy qz qw`, space separated), read by evo.
Status write_tum(const std::string& path, const std::vector<PoseStamped>& poses);
Result<std::vector<PoseStamped>> read_tum(const std::string& path);

}  // namespace fleetmap::dataset
