// import_kitti: a KittiRecording written through DatasetWriter. Scans are
// read (ring/time recovery) and encoded in parallel batches, appended in order.
#include <algorithm>
#include <cmath>

#include <tbb/parallel_for.h>

#include "tools/dataset/kitti_recording.hpp"
#include "tools/dataset/scan_codec.hpp"

namespace fleetmap::dataset {

namespace {
// Enough sweeps per batch to keep two cores busy, few enough to bound memory
// (a KITTI sweep is ~120 k points = ~2.9 MB as LidarPoints).
constexpr std::size_t kScanBatch = 16;
}  // namespace

Result<KittiImportResult> import_kitti(const KittiRecording& rec, const std::string& out_dir,
                                       const DatasetWriterOptions& options) {
  FLEETMAP_ASSIGN_OR_RETURN(DatasetWriter writer, DatasetWriter::create(out_dir, rec.metadata, options));
  KittiImportResult result;
  for (const auto& m : rec.imu) FLEETMAP_RETURN_IF_ERROR(writer.add(m));
  for (const auto& m : rec.gnss) FLEETMAP_RETURN_IF_ERROR(writer.add(m));
  for (const auto& m : rec.wheel) FLEETMAP_RETURN_IF_ERROR(writer.add(m));
  for (const auto& m : rec.ground_truth) FLEETMAP_RETURN_IF_ERROR(writer.add_ground_truth(m));
  result.imu = rec.imu.size();
  result.gnss = rec.gnss.size();
  result.wheel = rec.wheel.size();
  result.ground_truth = rec.ground_truth.size();

  std::vector<LidarScan> scans(kScanBatch);
  std::vector<Result<std::string>> records(kScanBatch, std::string());
  std::vector<Status> read_status(kScanBatch);
  std::vector<std::size_t> dropped(kScanBatch, 0);
  double last_stamp_s = 0.0;
  for (std::size_t first = 0; first < rec.scans.size(); first += kScanBatch) {
    const std::size_t n = std::min(kScanBatch, rec.scans.size() - first);
    tbb::parallel_for(std::size_t{0}, n, [&](std::size_t k) {
      read_status[k] = read_kitti_recording_scan(rec, first + k, &scans[k], &dropped[k]);
    });
    for (std::size_t k = 0; k < n; ++k) {
      FLEETMAP_RETURN_IF_ERROR(read_status[k]);
      result.dropped_points += dropped[k];
      // Derived first-point stamps can only go backwards under timestamp
      // jitter larger than the azimuth correction; keep them monotone.
      scans[k].stamp_s = std::max(scans[k].stamp_s, last_stamp_s);
      last_stamp_s = scans[k].stamp_s;
    }
    const std::uint32_t base_index = writer.next_scan_index();
    tbb::parallel_for(std::size_t{0}, n, [&](std::size_t k) {
      records[k] = encode_scan_record(scans[k], base_index + static_cast<std::uint32_t>(k), writer.scan_quantization(),
                                      writer.scan_options());
    });
    for (std::size_t k = 0; k < n; ++k) {
      if (!records[k].ok()) return records[k].status();
      FLEETMAP_RETURN_IF_ERROR(writer.add_encoded_scan(*records[k]));
      result.points += scans[k].points.size();
    }
    result.scans += n;
  }
  result.duration_s = rec.metadata.duration_s;
  FLEETMAP_RETURN_IF_ERROR(writer.finish());
  return result;
}

}  // namespace fleetmap::dataset
