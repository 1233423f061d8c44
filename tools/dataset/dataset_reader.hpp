// DatasetReader: opens a fleetmap dataset directory (docs/dataset-format.md),
// validates all of it up front, and replays it as a SensorStream.
//
// open() reads metadata.json and the CSV sensors (small: an 800 s run is a
// few MB) into memory and checks the scan file's header and whole index
// against its size; scans themselves are read one at a time when the stream
// reaches them (one pread each), so replay memory does not grow with the run.
//
// Thread safety: a reader is immutable after open(); streams made from it
// are independent (one per thread) and must not outlive it.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/dataset/dataset_metadata.hpp"
#include "tools/dataset/pcd_io.hpp"
#include "tools/dataset/scan_file.hpp"
#include "tools/dataset/sensor_stream.hpp"

namespace fleetmap::dataset {

// Reads and validates only DIR/metadata.json (e.g. to learn a dataset's
// georeference without loading its sensors).
Result<DatasetMetadata> read_dataset_metadata(const std::string& dir);

class DatasetReader {
 public:
  // Errors name the file (and line for CSV): kNotFound for a missing required
  // file (metadata.json, scans.bin, scans.idx, imu.csv, gnss.csv, wheel.csv),
  // kInvalidArgument for malformed text, kDataLoss for truncated or corrupt
  // binary files. ground_truth.*, prior_map.pcd and truth/ are optional.
  static Result<DatasetReader> open(const std::string& dir);

  const std::string& dir() const { return dir_; }
  const DatasetMetadata& metadata() const { return metadata_; }
  const std::vector<ImuSample>& imu() const { return imu_; }
  const std::vector<GnssFix>& gnss() const { return gnss_; }
  const std::vector<WheelSpeed>& wheel() const { return wheel_; }
  const std::vector<PoseStamped>& ground_truth() const { return ground_truth_; }
  const ScanFileReader& scans() const { return *scans_; }

  // prior_map.pcd, when present (its header is validated by open()).
  std::optional<std::string> prior_map_path() const;
  const std::optional<PcdHeader>& prior_map_header() const { return prior_map_header_; }
  // truth/regions.json text, when present (validated as JSON by open()).
  const std::optional<std::string>& truth_regions_json() const { return truth_regions_json_; }
  std::optional<std::string> truth_scene_path() const;

  std::string path(const char* relative) const { return dir_ + "/" + relative; }

  // A stream over this reader; the reader must outlive it.
  std::unique_ptr<SensorStream> stream(const StreamOptions& options = {}) const;

  // Earliest and latest stamp over all sensors (0, 0 when empty).
  double start_s() const;
  double end_s() const;

 private:
  DatasetReader() = default;
  std::string dir_;
  DatasetMetadata metadata_;
  std::vector<ImuSample> imu_;
  std::vector<GnssFix> gnss_;
  std::vector<WheelSpeed> wheel_;
  std::vector<PoseStamped> ground_truth_;
  std::unique_ptr<ScanFileReader> scans_;
  std::optional<PcdHeader> prior_map_header_;
  std::optional<std::string> truth_regions_json_;
  bool has_truth_scene_ = false;
};

}  // namespace fleetmap::dataset
