// DatasetWriter: writes a fleetmap dataset directory (docs/dataset-format.md)
// while a recording or a simulation produces it, message by message.
//
// Files are streamed (CSV rows and scan records go straight to disk); only
// the ground-truth poses are kept to write ground_truth.tum at the end.
// metadata.json is written last, by finish(): a directory without it is an
// unfinished dataset and DatasetReader refuses it.
//
// Thread safety: one thread at a time.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/dataset/csv_table.hpp"
#include "tools/dataset/dataset_metadata.hpp"
#include "tools/dataset/scan_file.hpp"

namespace fleetmap::dataset {

struct DatasetWriterOptions {
  ScanEncodeOptions scan_encoding;
  // Refuse a directory that already holds a dataset unless this is set.
  bool overwrite = false;
};

class DatasetWriter {
 public:
  // Creates `dir` (and truth/) if needed. `metadata` gives the lidar ring
  // model and range that fix the scan quantization; its duration may be
  // updated at finish().
  static Result<DatasetWriter> create(const std::string& dir, const DatasetMetadata& metadata,
                                      const DatasetWriterOptions& options = {});

  const std::string& dir() const { return dir_; }
  std::string path(const char* relative) const { return dir_ + "/" + relative; }
  DatasetMetadata& metadata() { return metadata_; }

  // Each sensor's stamps must strictly increase (scans: not decrease).
  Status add(const ImuSample& m);
  Status add(const GnssFix& m);
  Status add(const WheelSpeed& m);
  Status add_ground_truth(const PoseStamped& m);
  Status add(const LidarScan& scan);
  // For parallel producers: encode with encode_scan_record(scan, i, scan_quantization(),
  // scan_options()) anywhere, then append in index order here.
  Status add_encoded_scan(const std::string& record);
  const ScanQuantization& scan_quantization() const { return scans_->quantization(); }
  const ScanEncodeOptions& scan_options() const { return scans_->options(); }
  std::uint32_t next_scan_index() const { return scans_->next_index(); }

  // truth/regions.json (any JSON text; the simulator's scenario truth).
  Status write_truth_regions(const std::string& json_text);

  // Closes all files, writes ground_truth.tum and metadata.json.
  Status finish();

  std::uint64_t scan_bytes() const { return scans_->bytes_written(); }
  std::uint64_t scan_points() const { return scans_->points_written(); }

 private:
  DatasetWriter() = default;
  std::string dir_;
  DatasetMetadata metadata_;
  std::optional<CsvWriter> imu_, gnss_, wheel_, ground_truth_;
  std::optional<ScanFileWriter> scans_;
  std::vector<PoseStamped> ground_truth_poses_;
  double last_imu_s_ = -1e300, last_gnss_s_ = -1e300, last_wheel_s_ = -1e300, last_truth_s_ = -1e300;
  bool finished_ = false;
};

}  // namespace fleetmap::dataset
