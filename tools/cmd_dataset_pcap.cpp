// fleetmap dataset import-pcap: a Velodyne packet capture into a dataset
// directory (tools/dataset/velodyne_import.hpp), so that `dataset info`,
// `localize` and `eval` run on a real sensor's recording; and export-pcap,
// the way back (tools/dataset/velodyne_export.hpp).
#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "mapserver/map_frame.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/dataset/velodyne_export.hpp"
#include "tools/dataset/velodyne_import.hpp"

namespace fleetmap::tools {

namespace {

struct ImportPcapOptions {
  std::string capture;
  std::string out;
  std::string model;
  std::string returns = "auto";
  std::string origin;
  std::string lidar_to_base, imu_to_base;
  double cut_azimuth_deg = 0.0;
  double start_unix_s = -1.0;
  int data_port = 2368;
  int position_port = 8308;
  dataset::VelodyneImportOptions import;
  bool json = false;
};

// "X,Y,Z" or "X,Y,Z,QX,QY,QZ,QW": a sensor's pose in base.
Result<dataset::Extrinsic> parse_extrinsic(const std::string& text, const char* what) {
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<double> v, parse_number_list(text, 3, 7, what));
  if (v.size() != 3 && v.size() != 7) return InvalidArgument(std::string(what) + ": give X,Y,Z or X,Y,Z,QX,QY,QZ,QW");
  dataset::Extrinsic e;
  e.translation_m = Eigen::Vector3d(v[0], v[1], v[2]);
  if (v.size() == 7) {
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (std::abs(q.norm() - 1.0) > 1e-6) return InvalidArgument(std::string(what) + ": the quaternion is not unit");
    e.rotation = q;
  }
  return e;
}

Status run_import_pcap(ImportPcapOptions& o) {
  dataset::VelodyneImportOptions& io = o.import;
  if (!o.model.empty()) {
    io.model = sensors::velodyne_model_from_name(o.model);
    if (!io.model) return InvalidArgument("--model must be VLP-16, VLP-32C or HDL-32E, not '" + o.model + "'");
  }
  if (o.returns == "auto")
    io.returns = sensors::VelodyneReturnSelection::kAuto;
  else if (o.returns == "strongest")
    io.returns = sensors::VelodyneReturnSelection::kStrongest;
  else if (o.returns == "last")
    io.returns = sensors::VelodyneReturnSelection::kLast;
  else if (o.returns == "dual")
    io.returns = sensors::VelodyneReturnSelection::kDual;
  else
    return InvalidArgument("--return must be strongest, last, dual or auto");
  if (o.data_port < 1 || o.data_port > 65535 || o.position_port < 1 || o.position_port > 65535)
    return InvalidArgument("ports must be in [1, 65535]");
  io.data_port = static_cast<std::uint16_t>(o.data_port);
  io.position_port = static_cast<std::uint16_t>(o.position_port);
  io.cut_azimuth_deg = o.cut_azimuth_deg;
  if (o.start_unix_s >= 0.0) io.start_unix_s = o.start_unix_s;
  if (!o.origin.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const Wgs84 origin, parse_lat_lon(o.origin));
    io.origin = GeoOrigin{origin.lat_deg, origin.lon_deg, origin.alt_m};
  }
  if (!o.lidar_to_base.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(io.lidar_to_base, parse_extrinsic(o.lidar_to_base, "--lidar-to-base"));
  }
  if (!o.imu_to_base.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(io.imu_to_base, parse_extrinsic(o.imu_to_base, "--imu-to-base"));
  }
  FLEETMAP_ASSIGN_OR_RETURN(const dataset::VelodyneImportResult r, dataset::import_velodyne_pcap(o.capture, o.out, io));
  if (o.json) {
    nlohmann::json j = {{"capture", o.capture},
                        {"out", o.out},
                        {"model", r.model},
                        {"scans", r.scans},
                        {"points", r.points},
                        {"imu", r.imu},
                        {"gnss", r.gnss},
                        {"wheel", r.wheel},
                        {"ground_truth", r.ground_truth},
                        {"duration_s", r.duration_s},
                        {"start_unix_s", r.start_unix_s},
                        {"data_packets", r.data_packets},
                        {"position_packets", r.position_packets},
                        {"skipped",
                         {{"wrong_size", r.wrong_size},
                          {"corrupt_packets", r.corrupt_packets},
                          {"other_ports", r.other_ports},
                          {"reordered_packets", r.lidar.reordered_packets},
                          {"partial_sweeps", r.partial_sweeps_dropped},
                          {"not_ipv4", r.pcap.not_ipv4},
                          {"not_udp", r.pcap.not_udp},
                          {"fragments", r.pcap.fragments},
                          {"snapped", r.pcap.snapped},
                          {"bad_headers", r.pcap.bad_headers},
                          {"nmea_checksum_errors", r.nmea.checksum_errors},
                          {"nmea_malformed", r.nmea.malformed}}},
                        {"returns",
                         {{"no_return", r.lidar.no_return},
                          {"out_of_range", r.lidar.out_of_range},
                          {"dual_duplicates", r.lidar.dual_duplicates}}},
                        {"warnings", r.warnings}};
    std::printf("%s\n", j.dump(2).c_str());
    return Status::Ok();
  }
  std::printf(
      "%s -> %s: %s, %zu scans (%zu points), %zu imu, %zu gnss, %zu wheel, %zu ground-truth poses, %.3f s\n"
      "  packets: %llu data, %llu position; skipped: %llu wrong size, %llu corrupt, %llu other ports, "
      "%llu reordered, %llu partial sweeps, %llu fragments, %llu not UDP, %llu not IPv4\n",
      o.capture.c_str(), o.out.c_str(), r.model.c_str(), r.scans, r.points, r.imu, r.gnss, r.wheel, r.ground_truth,
      r.duration_s, static_cast<unsigned long long>(r.data_packets),
      static_cast<unsigned long long>(r.position_packets), static_cast<unsigned long long>(r.wrong_size),
      static_cast<unsigned long long>(r.corrupt_packets), static_cast<unsigned long long>(r.other_ports),
      static_cast<unsigned long long>(r.lidar.reordered_packets),
      static_cast<unsigned long long>(r.partial_sweeps_dropped), static_cast<unsigned long long>(r.pcap.fragments),
      static_cast<unsigned long long>(r.pcap.not_udp), static_cast<unsigned long long>(r.pcap.not_ipv4));
  for (const std::string& w : r.warnings)
    std::fprintf(stderr, "fleetmap dataset import-pcap: warning: %s\n", w.c_str());
  return Status::Ok();
}

struct ExportPcapOptions {
  std::string dataset;
  std::string out;
  std::string model = "VLP-16";
  int data_port = 2368;
  int position_port = 8308;
  bool no_position = false;
};

Status run_export_pcap(const ExportPcapOptions& o) {
  dataset::VelodyneExportOptions eo;
  const auto model = sensors::velodyne_model_from_name(o.model);
  if (!model) return InvalidArgument("--model must be VLP-16, VLP-32C or HDL-32E, not '" + o.model + "'");
  eo.model = *model;
  if (o.data_port < 1 || o.data_port > 65535 || o.position_port < 1 || o.position_port > 65535)
    return InvalidArgument("ports must be in [1, 65535]");
  eo.data_port = static_cast<std::uint16_t>(o.data_port);
  eo.position_port = static_cast<std::uint16_t>(o.position_port);
  eo.position_packets = !o.no_position;
  FLEETMAP_ASSIGN_OR_RETURN(const dataset::VelodyneExportResult r, dataset::export_velodyne_pcap(o.dataset, o.out, eo));
  std::printf(
      "%s -> %s: %zu scans in %llu data packets (%llu points; dropped: %llu in an occupied slot, %llu late, %llu "
      "unencodable), %zu position packets; sweeps start at azimuth %.2f deg (import with --cut-azimuth %.2f)\n",
      o.dataset.c_str(), o.out.c_str(), r.scans, static_cast<unsigned long long>(r.lidar.packets),
      static_cast<unsigned long long>(r.lidar.points), static_cast<unsigned long long>(r.lidar.collisions),
      static_cast<unsigned long long>(r.lidar.late), static_cast<unsigned long long>(r.lidar.bad_points),
      r.position_packets, r.first_azimuth_deg, r.first_azimuth_deg);
  return Status::Ok();
}

}  // namespace

void add_dataset_import_pcap_command(CLI::App& dataset, CommandContext& ctx) {
  auto opts = std::make_shared<ImportPcapOptions>();
  CLI::App* cmd = dataset.add_subcommand("import-pcap", "Convert a Velodyne packet capture (pcap) into a dataset");
  cmd->add_option("capture", opts->capture, "Capture file (libpcap)")->required();
  cmd->add_option("--out", opts->out, "Output dataset directory")->required();
  cmd->add_option("--model", opts->model, "VLP-16, VLP-32C or HDL-32E (default: from the packets' product ID)");
  cmd->add_option("--return", opts->returns, "strongest, last, dual, or auto (dual captures: strongest)");
  cmd->add_option("--cut-azimuth", opts->cut_azimuth_deg,
                  "Azimuth where a sweep starts, deg clockwise from the sensor's forward axis");
  cmd->add_option("--data-port", opts->data_port, "UDP port of the data packets");
  cmd->add_option("--position-port", opts->position_port, "UDP port of the position packets");
  cmd->add_option("--imu", opts->import.imu_csv, "IMU samples, imu.csv format, stamps in the output's time base");
  cmd->add_option("--gnss", opts->import.gnss_csv, "GNSS fixes, gnss.csv format (instead of the position packets)");
  cmd->add_option("--wheel", opts->import.wheel_csv, "Wheel speeds, wheel.csv format");
  cmd->add_option("--ground-truth", opts->import.ground_truth_csv, "Poses, ground_truth.csv format");
  cmd->add_option("--prior-map", opts->import.prior_map_pcd, "Prior map PCD to copy into the dataset");
  cmd->add_option("--start-unix", opts->start_unix_s,
                  "Unix time of stamp 0 (default: the first data packet, rounded down to the second)");
  cmd->add_option("--origin", opts->origin, "WGS84 origin LAT,LON[,ALT] of the map frame (default: first fix)");
  cmd->add_option("--lidar-to-base", opts->lidar_to_base, "Lidar pose in base: X,Y,Z[,QX,QY,QZ,QW] (default identity)");
  cmd->add_option("--imu-to-base", opts->imu_to_base, "IMU pose in base: X,Y,Z[,QX,QY,QZ,QW] (default identity)");
  cmd->add_option("--rmc-std", opts->import.rmc_position_std_m, "1-sigma written for $GPRMC fixes, m");
  cmd->add_option("--min-range", opts->import.min_range_m, "Drop returns closer than this, m");
  cmd->add_flag("--overwrite", opts->import.overwrite, "Replace an existing --out");
  cmd->add_flag("--json", opts->json, "Print the result as JSON");
  cmd->callback([opts, &ctx] {
    const Status s = run_import_pcap(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("dataset import-pcap", s);
  });

  auto eopts = std::make_shared<ExportPcapOptions>();
  CLI::App* ecmd =
      dataset.add_subcommand("export-pcap", "Write a dataset's sweeps and GNSS fixes as a Velodyne packet capture");
  ecmd->add_option("dataset", eopts->dataset, "Dataset directory")->required();
  ecmd->add_option("--out", eopts->out, "Output capture file")->required();
  ecmd->add_option("--model", eopts->model, "VLP-16, VLP-32C or HDL-32E (its rings must be the dataset's)");
  ecmd->add_option("--data-port", eopts->data_port, "UDP port of the data packets");
  ecmd->add_option("--position-port", eopts->position_port, "UDP port of the position packets");
  ecmd->add_flag("--no-position", eopts->no_position, "Write no position packets");
  ecmd->callback([eopts, &ctx] {
    const Status s = run_export_pcap(*eopts);
    if (!s.ok()) ctx.exit_code = report_failure("dataset export-pcap", s);
  });
}

}  // namespace fleetmap::tools
