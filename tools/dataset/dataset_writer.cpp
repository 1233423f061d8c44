#include "tools/dataset/dataset_writer.hpp"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>

#include "tools/dataset/sensor_csv.hpp"

namespace fleetmap::dataset {

namespace {

Status make_dir(const std::string& path) {
  if (::mkdir(path.c_str(), 0755) == 0 || errno == EEXIST) {
    struct stat st {};
    if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) return Status::Ok();
    return InvalidArgument(path + " exists and is not a directory");
  }
  return Unavailable("cannot create directory " + path + ": " + std::strerror(errno));
}

Status write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return Unavailable("cannot create " + path);
  out << text;
  out.close();
  if (!out) return Unavailable("cannot write " + path);
  return Status::Ok();
}

Status check_increasing(double& last, double now, const char* file) {
  if (!(now > last)) {
    return InvalidArgument(std::string(file) + ": stamp " + std::to_string(now) + " s does not increase");
  }
  last = now;
  return Status::Ok();
}

}  // namespace

Result<DatasetWriter> DatasetWriter::create(const std::string& dir, const DatasetMetadata& metadata,
                                            const DatasetWriterOptions& options) {
  FLEETMAP_RETURN_IF_ERROR(validate_metadata(metadata));
  FLEETMAP_RETURN_IF_ERROR(make_dir(dir));
  DatasetWriter w;
  w.dir_ = dir;
  w.metadata_ = metadata;
  struct stat st {};
  if (!options.overwrite && ::stat(w.path(files::kMetadata).c_str(), &st) == 0) {
    return AlreadyExists(dir + " already holds a dataset (metadata.json); choose another directory or overwrite");
  }
  // Remove an old metadata.json first so an interrupted rewrite cannot look finished.
  ::unlink(w.path(files::kMetadata).c_str());
  FLEETMAP_RETURN_IF_ERROR(make_dir(w.path(files::kTruthDir)));
  FLEETMAP_ASSIGN_OR_RETURN(CsvWriter imu, CsvWriter::create(w.path(files::kImu), imu_columns()));
  FLEETMAP_ASSIGN_OR_RETURN(CsvWriter gnss, CsvWriter::create(w.path(files::kGnss), gnss_columns()));
  FLEETMAP_ASSIGN_OR_RETURN(CsvWriter wheel, CsvWriter::create(w.path(files::kWheel), wheel_columns()));
  FLEETMAP_ASSIGN_OR_RETURN(CsvWriter truth, CsvWriter::create(w.path(files::kGroundTruth), ground_truth_columns()));
  w.imu_.emplace(std::move(imu));
  w.gnss_.emplace(std::move(gnss));
  w.wheel_.emplace(std::move(wheel));
  w.ground_truth_.emplace(std::move(truth));
  const ScanQuantization q = ScanQuantization::for_sensor(metadata.lidar.max_range_m, metadata.lidar.elevations_deg);
  FLEETMAP_ASSIGN_OR_RETURN(ScanFileWriter scans, ScanFileWriter::create(w.path(files::kScans),
                                                                          w.path(files::kScanIndex), q,
                                                                          options.scan_encoding));
  w.scans_.emplace(std::move(scans));
  return w;
}

Status DatasetWriter::add(const ImuSample& m) {
  FLEETMAP_RETURN_IF_ERROR(check_increasing(last_imu_s_, m.stamp_s, files::kImu));
  double row[7];
  to_row(m, row);
  return imu_->append(row);
}

Status DatasetWriter::add(const GnssFix& m) {
  FLEETMAP_RETURN_IF_ERROR(check_increasing(last_gnss_s_, m.stamp_s, files::kGnss));
  double row[8];
  to_row(m, row);
  return gnss_->append(row);
}

Status DatasetWriter::add(const WheelSpeed& m) {
  FLEETMAP_RETURN_IF_ERROR(check_increasing(last_wheel_s_, m.stamp_s, files::kWheel));
  double row[2];
  to_row(m, row);
  return wheel_->append(row);
}

Status DatasetWriter::add_ground_truth(const PoseStamped& m) {
  FLEETMAP_RETURN_IF_ERROR(check_increasing(last_truth_s_, m.stamp_s, files::kGroundTruth));
  double row[8];
  to_row(m, row);
  FLEETMAP_RETURN_IF_ERROR(ground_truth_->append(row));
  ground_truth_poses_.push_back(m);
  return Status::Ok();
}

Status DatasetWriter::add(const LidarScan& scan) { return scans_->append(scan); }

Status DatasetWriter::add_encoded_scan(const std::string& record) { return scans_->append_encoded(record); }

Status DatasetWriter::write_truth_regions(const std::string& json_text) {
  return write_text(path(files::kTruthRegions), json_text);
}

Status DatasetWriter::finish() {
  if (finished_) return FailedPrecondition(dir_ + ": dataset already finished");
  finished_ = true;
  FLEETMAP_RETURN_IF_ERROR(imu_->finish());
  FLEETMAP_RETURN_IF_ERROR(gnss_->finish());
  FLEETMAP_RETURN_IF_ERROR(wheel_->finish());
  FLEETMAP_RETURN_IF_ERROR(ground_truth_->finish());
  FLEETMAP_RETURN_IF_ERROR(scans_->finish());
  FLEETMAP_RETURN_IF_ERROR(write_tum(path(files::kGroundTruthTum), ground_truth_poses_));
  FLEETMAP_RETURN_IF_ERROR(validate_metadata(metadata_));
  return write_text(path(files::kMetadata), metadata_to_json(metadata_));
}

}  // namespace fleetmap::dataset
