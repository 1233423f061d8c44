#include "tools/dataset/dataset_reader.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <type_traits>

#include <nlohmann/json.hpp>

#include "tools/dataset/internal/read_file.hpp"
#include "tools/dataset/sensor_csv.hpp"

namespace fleetmap::dataset {

namespace {

bool file_exists(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

Result<std::string> read_text(const std::string& path) { return internal::read_whole_file(path); }

template <typename T>
std::size_t lower_bound_stamp(const std::vector<T>& v, double t) {
  auto it = std::lower_bound(v.begin(), v.end(), t, [](const T& m, double s) { return m.stamp_s < s; });
  return static_cast<std::size_t>(it - v.begin());
}

// Merges the reader's per-sensor sequences by time: one cursor per sensor,
// the next message is the smallest (time, kind) among the cursors' heads.
class DatasetStream final : public SensorStream {
 public:
  DatasetStream(const DatasetReader& reader, const StreamOptions& options)
      : reader_(reader),
        options_(options),
        scan_delay_s_(options.scans_at_sweep_end ? reader.metadata().lidar.sweep_period_s : 0.0) {
    enabled_ = {options.imu, options.wheel, options.gnss, options.lidar, options.ground_truth};
  }

  Result<bool> next(SensorMessage* out) override {
    int best = -1;
    double best_t = std::numeric_limits<double>::infinity();
    for (int k = 0; k < kSensorKindCount; ++k) {
      if (!enabled_[k] || cursor_[k] >= count(k)) continue;
      const double t = order_time(k, cursor_[k]);
      if (t < best_t) {  // strict: ties go to the lower kind
        best_t = t;
        best = k;
      }
    }
    if (best < 0) return false;
    const std::size_t i = cursor_[best]++;
    switch (static_cast<SensorKind>(best)) {
      case SensorKind::kImu: *out = reader_.imu()[i]; break;
      case SensorKind::kWheel: *out = reader_.wheel()[i]; break;
      case SensorKind::kGnss: *out = reader_.gnss()[i]; break;
      case SensorKind::kGroundTruth: *out = GroundTruthPose{reader_.ground_truth()[i]}; break;
      case SensorKind::kLidar: {
        if (!std::holds_alternative<LidarScan>(*out)) out->emplace<LidarScan>();
        FLEETMAP_RETURN_IF_ERROR(reader_.scans().read(i, &std::get<LidarScan>(*out), &scratch_));
        break;
      }
    }
    return true;
  }

  Status seek(double stamp_s) override {
    cursor_[0] = lower_bound_stamp(reader_.imu(), stamp_s);
    cursor_[1] = lower_bound_stamp(reader_.wheel(), stamp_s);
    cursor_[2] = lower_bound_stamp(reader_.gnss(), stamp_s);
    cursor_[3] = reader_.scans().lower_bound(stamp_s - scan_delay_s_);
    cursor_[4] = lower_bound_stamp(reader_.ground_truth(), stamp_s);
    return Status::Ok();
  }

  double start_s() const override { return reader_.start_s(); }
  double end_s() const override { return reader_.end_s(); }

 private:
  std::size_t count(int k) const {
    switch (static_cast<SensorKind>(k)) {
      case SensorKind::kImu: return reader_.imu().size();
      case SensorKind::kWheel: return reader_.wheel().size();
      case SensorKind::kGnss: return reader_.gnss().size();
      case SensorKind::kLidar: return reader_.scans().size();
      case SensorKind::kGroundTruth: return reader_.ground_truth().size();
    }
    return 0;
  }
  double order_time(int k, std::size_t i) const {
    switch (static_cast<SensorKind>(k)) {
      case SensorKind::kImu: return reader_.imu()[i].stamp_s;
      case SensorKind::kWheel: return reader_.wheel()[i].stamp_s;
      case SensorKind::kGnss: return reader_.gnss()[i].stamp_s;
      case SensorKind::kLidar: return reader_.scans().index()[i].stamp_s + scan_delay_s_;
      case SensorKind::kGroundTruth: return reader_.ground_truth()[i].stamp_s;
    }
    return 0.0;
  }

  const DatasetReader& reader_;
  StreamOptions options_;
  double scan_delay_s_;
  std::array<bool, kSensorKindCount> enabled_{};
  std::array<std::size_t, kSensorKindCount> cursor_{};
  std::string scratch_;
};

}  // namespace

const char* sensor_kind_name(SensorKind kind) {
  switch (kind) {
    case SensorKind::kImu: return "imu";
    case SensorKind::kWheel: return "wheel";
    case SensorKind::kGnss: return "gnss";
    case SensorKind::kLidar: return "lidar";
    case SensorKind::kGroundTruth: return "ground_truth";
  }
  return "?";
}

SensorKind kind_of(const SensorMessage& message) { return static_cast<SensorKind>(message.index()); }

double stamp_of(const SensorMessage& message) {
  return std::visit(
      [](const auto& m) -> double {
        using T = std::decay_t<decltype(m)>;
        if constexpr (std::is_same_v<T, GroundTruthPose>) {
          return m.pose.stamp_s;
        } else {
          return m.stamp_s;
        }
      },
      message);
}

Result<DatasetMetadata> read_dataset_metadata(const std::string& dir) {
  const std::string path = dir + "/" + files::kMetadata;
  FLEETMAP_ASSIGN_OR_RETURN(const std::string text, read_text(path));
  return metadata_from_json(text, path);
}

Result<DatasetReader> DatasetReader::open(const std::string& dir) {
  struct stat st {};
  if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) return NotFound("dataset directory " + dir + " not found");
  DatasetReader r;
  r.dir_ = dir;
  while (r.dir_.size() > 1 && r.dir_.back() == '/') r.dir_.pop_back();

  FLEETMAP_ASSIGN_OR_RETURN(const std::string meta_text, read_text(r.path(files::kMetadata)));
  FLEETMAP_ASSIGN_OR_RETURN(r.metadata_, metadata_from_json(meta_text, r.path(files::kMetadata)));
  FLEETMAP_ASSIGN_OR_RETURN(r.imu_, read_imu_csv(r.path(files::kImu)));
  FLEETMAP_ASSIGN_OR_RETURN(r.gnss_, read_gnss_csv(r.path(files::kGnss)));
  FLEETMAP_ASSIGN_OR_RETURN(r.wheel_, read_wheel_csv(r.path(files::kWheel)));
  if (file_exists(r.path(files::kGroundTruth))) {
    FLEETMAP_ASSIGN_OR_RETURN(r.ground_truth_, read_ground_truth_csv(r.path(files::kGroundTruth)));
    if (file_exists(r.path(files::kGroundTruthTum))) {
      FLEETMAP_ASSIGN_OR_RETURN(const auto tum, read_tum(r.path(files::kGroundTruthTum)));
      if (tum.size() != r.ground_truth_.size()) {
        return InvalidArgument(r.path(files::kGroundTruthTum) + ": " + std::to_string(tum.size()) + " poses but " +
                               files::kGroundTruth + " has " + std::to_string(r.ground_truth_.size()));
      }
    }
  }

  FLEETMAP_ASSIGN_OR_RETURN(ScanFileReader scans,
                            ScanFileReader::open(r.path(files::kScans), r.path(files::kScanIndex)));
  if (scans.quantization().ring_elevations_deg.size() != r.metadata_.lidar.elevations_deg.size()) {
    return InvalidArgument(r.path(files::kScans) + ": has " +
                           std::to_string(scans.quantization().ring_elevations_deg.size()) + " rings, " +
                           files::kMetadata + " says " + std::to_string(r.metadata_.lidar.elevations_deg.size()));
  }
  r.scans_ = std::make_unique<ScanFileReader>(std::move(scans));

  if (file_exists(r.path(files::kPriorMap))) {
    // read_pcd_file_header also refuses a cloud without x, y, z.
    FLEETMAP_ASSIGN_OR_RETURN(PcdHeader h, read_pcd_file_header(r.path(files::kPriorMap)));
    r.prior_map_header_ = std::move(h);
  }
  if (file_exists(r.path(files::kTruthRegions))) {
    FLEETMAP_ASSIGN_OR_RETURN(std::string text, read_text(r.path(files::kTruthRegions)));
    if (nlohmann::json::parse(text, nullptr, false).is_discarded()) {
      return InvalidArgument(r.path(files::kTruthRegions) + ": not valid JSON");
    }
    r.truth_regions_json_ = std::move(text);
  }
  if (file_exists(r.path(files::kTruthImuBias))) {
    FLEETMAP_RETURN_IF_ERROR(validate_truth_imu_bias_csv(r.path(files::kTruthImuBias)));
  }
  if (file_exists(r.path(files::kTruthGnssError))) {
    FLEETMAP_RETURN_IF_ERROR(validate_truth_gnss_error_csv(r.path(files::kTruthGnssError)));
  }
  if (file_exists(r.path(files::kTruthScene))) {
    FLEETMAP_ASSIGN_OR_RETURN(const PcdHeader h, read_pcd_file_header(r.path(files::kTruthScene)));
    (void)h;
    r.has_truth_scene_ = true;
  }
  return r;
}

std::optional<std::string> DatasetReader::prior_map_path() const {
  if (!prior_map_header_) return std::nullopt;
  return path(files::kPriorMap);
}

std::optional<std::string> DatasetReader::truth_scene_path() const {
  if (!has_truth_scene_) return std::nullopt;
  return path(files::kTruthScene);
}

std::unique_ptr<SensorStream> DatasetReader::stream(const StreamOptions& options) const {
  return std::make_unique<DatasetStream>(*this, options);
}

double DatasetReader::start_s() const {
  double t = std::numeric_limits<double>::infinity();
  if (!imu_.empty()) t = std::min(t, imu_.front().stamp_s);
  if (!gnss_.empty()) t = std::min(t, gnss_.front().stamp_s);
  if (!wheel_.empty()) t = std::min(t, wheel_.front().stamp_s);
  if (!ground_truth_.empty()) t = std::min(t, ground_truth_.front().stamp_s);
  if (scans_ && scans_->size() > 0) t = std::min(t, scans_->index().front().stamp_s);
  return std::isfinite(t) ? t : 0.0;
}

double DatasetReader::end_s() const {
  double t = -std::numeric_limits<double>::infinity();
  if (!imu_.empty()) t = std::max(t, imu_.back().stamp_s);
  if (!gnss_.empty()) t = std::max(t, gnss_.back().stamp_s);
  if (!wheel_.empty()) t = std::max(t, wheel_.back().stamp_s);
  if (!ground_truth_.empty()) t = std::max(t, ground_truth_.back().stamp_s);
  if (scans_ && scans_->size() > 0) t = std::max(t, scans_->index().back().stamp_s + metadata_.lidar.sweep_period_s);
  return std::isfinite(t) ? t : 0.0;
}

}  // namespace fleetmap::dataset
