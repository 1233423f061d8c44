// fleetmap dataset import-kitti: converts a KITTI odometry sequence or raw
// drive into a fleetmap dataset directory (tools/dataset/kitti_recording.hpp),
// so that `dataset info`, `localize` and `eval` run on it like on a simulated run.
#include <cstdio>
#include <memory>
#include <string>

#include "mapserver/map_frame.hpp"
#include "tools/commands.hpp"
#include "tools/dataset/kitti_recording.hpp"

namespace fleetmap::tools {

namespace {

struct ImportKittiOptions {
  std::string odometry_dir;
  std::string raw_dir;
  std::string out;
  std::string poses;
  std::string calib_dir;
  std::string origin;
  double lidar_height_m = 1.73;
  bool wheel_from_oxts = false;
  bool overwrite = false;
};

Status run_import_kitti(const ImportKittiOptions& o) {
  if (o.odometry_dir.empty() == o.raw_dir.empty()) return InvalidArgument("give exactly one of --odometry and --raw");
  dataset::KittiRecording rec;
  if (!o.odometry_dir.empty()) {
    dataset::KittiOdometryOptions options;
    options.poses_path = o.poses;
    options.lidar_height_m = o.lidar_height_m;
    if (!o.origin.empty()) {
      FLEETMAP_ASSIGN_OR_RETURN(const Wgs84 origin, parse_lat_lon(o.origin));
      options.origin = {origin.lat_deg, origin.lon_deg, origin.alt_m};
    }
    FLEETMAP_ASSIGN_OR_RETURN(rec, dataset::read_kitti_odometry(o.odometry_dir, options));
  } else {
    if (!o.origin.empty()) return InvalidArgument("--origin is for --odometry (raw drives are georeferenced by OXTS)");
    dataset::KittiRawOptions options;
    options.calib_dir = o.calib_dir;
    options.lidar_height_m = o.lidar_height_m;
    options.wheel_from_oxts_velocity = o.wheel_from_oxts;
    FLEETMAP_ASSIGN_OR_RETURN(rec, dataset::read_kitti_raw(o.raw_dir, options));
  }
  dataset::DatasetWriterOptions writer_options;
  writer_options.overwrite = o.overwrite;
  FLEETMAP_ASSIGN_OR_RETURN(const dataset::KittiImportResult r, dataset::import_kitti(rec, o.out, writer_options));
  std::printf(
      "%s -> %s: %zu scans (%zu points, %zu outside every beam dropped), %zu imu, %zu gnss, %zu wheel, "
      "%zu ground-truth poses, %.3f s\n",
      rec.source.c_str(), o.out.c_str(), r.scans, r.points, r.dropped_points, r.imu, r.gnss, r.wheel, r.ground_truth,
      r.duration_s);
  return Status::Ok();
}

}  // namespace

void add_dataset_import_kitti_command(CLI::App& dataset, CommandContext& ctx) {
  auto opts = std::make_shared<ImportKittiOptions>();
  CLI::App* cmd = dataset.add_subcommand(
      "import-kitti", "Convert a KITTI odometry sequence or raw drive into a dataset directory");
  auto* odometry = cmd->add_option("--odometry", opts->odometry_dir,
                                   "Odometry sequence dir (velodyne/, times.txt, calib.txt[, poses.txt])");
  auto* raw = cmd->add_option("--raw", opts->raw_dir, "Raw drive dir (velodyne_points/, oxts/; calib in it or its parent)");
  odometry->excludes(raw);
  cmd->add_option("--out", opts->out, "Output dataset directory")->required();
  cmd->add_option("--poses", opts->poses, "Odometry: poses file (default SEQ/poses.txt or SEQ/../../poses/NN.txt)");
  cmd->add_option("--origin", opts->origin, "Odometry: nominal WGS84 origin LAT,LON[,ALT] of the map frame");
  cmd->add_option("--calib-dir", opts->calib_dir, "Raw: folder with calib_imu_to_velo.txt");
  cmd->add_option("--lidar-height", opts->lidar_height_m, "Height of the Velodyne above the ground (base), m");
  cmd->add_flag("--wheel-from-oxts", opts->wheel_from_oxts, "Raw: write OXTS forward velocity as wheel speed");
  cmd->add_flag("--overwrite", opts->overwrite, "Replace an existing dataset in --out");
  cmd->callback([opts, &ctx] {
    const Status s = run_import_kitti(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("dataset import-kitti", s);
  });
}

}  // namespace fleetmap::tools
