// robot_integration: a robot's own loop around fleetmap's Localizer, built
// against the installed SDK (docs/sdk.md).
//
//   robot_integration DATASET_DIR MAP_DB [MAP_NAME]
//
// Tiles come from a local map store (MAP_DB, a SQLite file or a postgresql://
// URI); the sensor messages from a recorded dataset, standing in for the
// robot's drivers: on a robot the same four calls (on_imu, on_gnss, on_wheel,
// on_scan) take each message as it arrives. Prints one line per pose:
//   pose STAMP_S X_M Y_M Z_M QX QY QZ QW STATUS
// then `summary POSES TRACKING`. Exit code 1 on an error, with the reason.
#include <cstdio>
#include <memory>
#include <string>
#include <variant>

#include "localizer/localizer_pipeline.hpp"
#include "mapserver/store_tile_source.hpp"
#include "storage/open_store.hpp"
#include "tools/dataset/dataset_reader.hpp"

namespace {

using namespace fleetmap;

Status run(const std::string& dataset_dir, const std::string& db, const std::string& map_name) {
  FLEETMAP_ASSIGN_OR_RETURN(auto recording, dataset::DatasetReader::open(dataset_dir));
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<TileStore> opened, open_store(db));
  std::shared_ptr<TileStore> store(std::move(opened));
  FLEETMAP_ASSIGN_OR_RETURN(auto tiles, StoreTileSource::open(store, map_name));
  FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(tiles->map().origin));

  // The robot's extrinsics and lidar timing; here the recording's own.
  const dataset::DatasetMetadata& meta = recording.metadata();
  LocalizerSettings settings;
  settings.method = LocalizerMethod::kNdtPlusPlus;
  settings.T_base_imu = meta.imu_to_base.as_isometry();
  settings.T_base_lidar = meta.lidar_to_base.as_isometry();
  settings.gnss_lever_arm_base_m = meta.gnss_antenna_in_base_m;
  settings.sweep_period_s = meta.lidar.sweep_period_s;
  settings.ndt.num_threads = 2;
  FLEETMAP_ASSIGN_OR_RETURN(auto localizer, Localizer::create(settings, frame, tiles.get()));

  // A driver hands a sweep over when it is complete: order scans by their end.
  dataset::StreamOptions options;
  options.scans_at_sweep_end = true;
  auto stream = recording.stream(options);
  dataset::SensorMessage message;
  std::size_t poses = 0, tracking = 0;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(bool more, stream->next(&message));
    if (!more) break;
    Status fed;
    if (auto* imu = std::get_if<ImuSample>(&message)) {
      fed = localizer->on_imu(*imu);
    } else if (auto* gnss = std::get_if<GnssFix>(&message)) {
      fed = localizer->on_gnss(*gnss);
    } else if (auto* wheel = std::get_if<WheelSpeed>(&message)) {
      fed = localizer->on_wheel(*wheel);
    } else if (auto* scan = std::get_if<LidarScan>(&message)) {
      fed = localizer->on_scan(*scan);
    }
    // Malformed input is refused message by message; the loop goes on.
    if (!fed.ok()) std::fprintf(stderr, "robot_integration: skipped a message: %s\n", fed.to_string().c_str());
    for (const PoseEstimate& e : localizer->take_estimates()) {
      ++poses;
      if (e.status == LocalizerStatus::kTracking) ++tracking;
      const Eigen::Quaterniond& q = e.orientation;
      std::printf("pose %.6f %.4f %.4f %.4f %.6f %.6f %.6f %.6f %s\n", e.stamp_s, e.position_m.x(), e.position_m.y(),
                  e.position_m.z(), q.x(), q.y(), q.z(), q.w(), status_name(e.status));
    }
  }
  std::printf("summary %zu %zu\n", poses, tracking);
  return Status::Ok();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3 || argc > 4) {
    std::fprintf(stderr, "usage: robot_integration DATASET_DIR MAP_DB [MAP_NAME]\n");
    return 2;
  }
  const Status s = run(argv[1], argv[2], argc == 4 ? argv[3] : "default");
  if (!s.ok()) {
    std::fprintf(stderr, "robot_integration: error: %s\n", s.to_string().c_str());
    return 1;
  }
  return 0;
}
