// fleetmap dataset import-rosbag / inspect-bag / export-rosbag: ROS bags
// (rosbag2 directories, .mcap, .db3; ROS 1 .bag for import) to and from dataset directories
// (tools/rosbag/rosbag_import.hpp, rosbag_export.hpp).
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "mapserver/map_frame.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/rosbag/rosbag_export.hpp"
#include "tools/rosbag/rosbag_import.hpp"

namespace fleetmap::tools {

namespace {

struct RosbagCliOptions {
  std::string bag;
  std::string out;
  std::string origin;
  std::string lidar_to_base, imu_to_base, gnss_antenna_in_base;
  std::string ring_elevations;
  std::string noise_file;
  std::string compression = "zstd";
  bool json = false;
  rosbag::RosbagImportOptions import;
};

// "x,y,z,qx,qy,qz,qw" (metres, unit quaternion; T_base_sensor).
Result<dataset::Extrinsic> parse_extrinsic(const std::string& text, const char* option) {
  auto v = parse_number_list(text, 7, 7, option);
  if (!v.ok()) return v.status();
  dataset::Extrinsic e;
  e.translation_m = {(*v)[0], (*v)[1], (*v)[2]};
  e.rotation = Eigen::Quaterniond((*v)[6], (*v)[3], (*v)[4], (*v)[5]);
  if (std::abs(e.rotation.norm() - 1.0) > 1e-3)
    return InvalidArgument(std::string(option) + ": quaternion is not unit");
  e.rotation.normalize();
  return e;
}

Status complete_options(RosbagCliOptions& o) {
  if (!o.origin.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const Wgs84 origin, parse_lat_lon(o.origin));
    o.import.origin = GeoOrigin{origin.lat_deg, origin.lon_deg, origin.alt_m};
  }
  if (!o.lidar_to_base.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(o.import.lidar_to_base, parse_extrinsic(o.lidar_to_base, "--lidar-to-base"));
  }
  if (!o.imu_to_base.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(o.import.imu_to_base, parse_extrinsic(o.imu_to_base, "--imu-to-base"));
  }
  if (!o.gnss_antenna_in_base.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const std::vector<double> a,
                              parse_number_list(o.gnss_antenna_in_base, 3, 3, "--gnss-antenna-in-base"));
    o.import.gnss_antenna_in_base_m = Eigen::Vector3d(a[0], a[1], a[2]);
  }
  if (!o.noise_file.empty()) {
    std::ifstream in(o.noise_file);
    if (!in) return NotFound("--noise: cannot open " + o.noise_file);
    const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
    if (j.is_discarded() || !j.is_object() || !j.contains("noise") || !j["noise"].is_object()) {
      return InvalidArgument("--noise: " + o.noise_file + " is not JSON with a \"noise\" object");
    }
    for (const auto& [sensor, params] : j["noise"].items()) {
      if (!params.is_object()) return InvalidArgument("--noise: noise." + sensor + " is not an object");
      for (const auto& [name, value] : params.items()) {
        if (!value.is_number()) return InvalidArgument("--noise: noise." + sensor + "." + name + " is not a number");
        o.import.noise[sensor][name] = value.get<double>();
      }
    }
  }
  if (!o.ring_elevations.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(o.import.ring_elevations_deg,
                              parse_number_list(o.ring_elevations, 1, 255, "--ring-elevations"));
  }
  return Status::Ok();
}

nlohmann::json inspection_json(const rosbag::BagInspection& in) {
  nlohmann::json topics = nlohmann::json::array();
  for (const auto& t : in.topics) {
    topics.push_back({{"topic", t.name},
                      {"type", t.type},
                      {"messages", t.messages},
                      {"rate_hz", t.rate_hz},
                      {"first_s", t.first_s},
                      {"last_s", t.last_s},
                      {"role", t.role}});
  }
  return {{"bag", in.bag},
          {"topics", topics},
          {"selected",
           {{"lidar", in.lidar_topic},
            {"imu", in.imu_topic},
            {"gnss", in.gnss_topic},
            {"heading", in.heading_topic},
            {"wheel", in.wheel_topic}}},
          {"cloud_fields", in.cloud_fields},
          {"point_time", in.point_time},
          {"ring_elevations_deg", in.ring_elevations_deg},
          {"gnss_antenna_in_base_m",
           {in.gnss_antenna_in_base_m.x(), in.gnss_antenna_in_base_m.y(), in.gnss_antenna_in_base_m.z()}},
          {"tf_static", in.tf_static},
          {"warnings", in.warnings}};
}

void print_inspection(const rosbag::BagInspection& in) {
  std::printf("%s\n%-32s %-32s %10s %9s  %s\n", in.bag.c_str(), "topic", "type", "messages", "rate_hz", "use");
  for (const auto& t : in.topics) {
    std::printf("%-32s %-32s %10llu %9.2f  %s\n", t.name.c_str(), t.type.c_str(),
                static_cast<unsigned long long>(t.messages), t.rate_hz, t.role.c_str());
  }
  if (!in.lidar_topic.empty()) {
    std::string fields;
    for (const auto& f : in.cloud_fields) fields += (fields.empty() ? "" : " ") + f;
    std::printf("lidar: fields %s; point time %s; %zu rings\n", fields.c_str(), in.point_time.c_str(),
                in.ring_elevations_deg.size());
  }
  for (const auto& t : in.tf_static) std::printf("tf_static: %s\n", t.c_str());
  if (!in.gnss_topic.empty()) {
    const Eigen::Vector3d& a = in.gnss_antenna_in_base_m;
    std::printf("gnss antenna in base: %.3f %.3f %.3f m\n", a.x(), a.y(), a.z());
  }
}

void print_warnings(const rosbag::BagInspection& in) {
  for (const auto& w : in.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
}

void add_common_options(CLI::App* cmd, RosbagCliOptions& o) {
  cmd->add_option("bag", o.bag, "rosbag2 directory, .mcap, .db3 or ROS 1 .bag file")->required();
  cmd->add_option("--lidar-topic", o.import.lidar_topic, "PointCloud2 topic (default: found by type)");
  cmd->add_option("--imu-topic", o.import.imu_topic, "Imu topic");
  cmd->add_option("--gnss-topic", o.import.gnss_topic, "NavSatFix topic");
  cmd->add_option("--heading-topic", o.import.heading_topic, "Heading topic (Imu or QuaternionStamped, ENU yaw)");
  cmd->add_option("--wheel-topic", o.import.wheel_topic, "Odometry or TwistStamped topic (twist.linear.x)");
  cmd->add_option("--base-frame", o.import.base_frame, "Body frame of /tf_static (default base_link)");
  cmd->add_option("--ring-elevations", o.ring_elevations,
                  "Beam elevations, deg, ascending, for clouds without a ring field");
  cmd->add_option("--max-range", o.import.max_range_m, "Lidar's maximum range, m (default 100)");
  cmd->add_flag("--json", o.json, "Print the result as JSON");
}

}  // namespace

void add_dataset_rosbag_commands(CLI::App& dataset, CommandContext& ctx) {
  auto inspect = std::make_shared<RosbagCliOptions>();
  CLI::App* cmd = dataset.add_subcommand("inspect-bag", "List a ROS bag's topics and what import-rosbag would take");
  add_common_options(cmd, *inspect);
  cmd->callback([inspect, &ctx] {
    Status s = complete_options(*inspect);
    if (s.ok()) {
      auto in = rosbag::inspect_bag(inspect->bag, inspect->import);
      if (in.ok()) {
        if (inspect->json)
          std::printf("%s\n", inspection_json(*in).dump(2).c_str());
        else
          print_inspection(*in);
        print_warnings(*in);
      }
      s = in.status();
    }
    if (!s.ok()) ctx.exit_code = report_failure("dataset inspect-bag", s);
  });

  auto import = std::make_shared<RosbagCliOptions>();
  cmd = dataset.add_subcommand("import-rosbag",
                               "Convert a ROS bag (rosbag2 dir, .mcap, .db3, ROS 1 .bag) into a dataset");
  add_common_options(cmd, *import);
  cmd->add_option("--out", import->out, "Output dataset directory")->required();
  cmd->add_option("--origin", import->origin, "WGS84 origin LAT,LON[,ALT] of the map frame (default: first fix)");
  cmd->add_option("--lidar-to-base", import->lidar_to_base, "T_base_lidar as x,y,z,qx,qy,qz,qw (overrides /tf_static)");
  cmd->add_option("--imu-to-base", import->imu_to_base, "T_base_imu as x,y,z,qx,qy,qz,qw (overrides /tf_static)");
  cmd->add_option("--gnss-antenna-in-base", import->gnss_antenna_in_base,
                  "GNSS antenna position in base as x,y,z m, the lever arm (overrides /tf_static)");
  cmd->add_option(
      "--noise", import->noise_file,
      "JSON with a \"noise\" object as in metadata.json (the sensors' data sheets; e.g. a dataset's metadata.json)");
  cmd->add_flag("--overwrite", import->import.overwrite, "Replace an existing dataset in --out");
  cmd->callback([import, &ctx] {
    Status s = complete_options(*import);
    if (s.ok()) {
      auto r = rosbag::import_rosbag(import->bag, import->out, import->import);
      if (r.ok()) {
        print_warnings(r->inspection);
        nlohmann::json j = {{"bag", import->bag},
                            {"out", import->out},
                            {"scans", r->scans},
                            {"points", r->points},
                            {"dropped_points", r->dropped_points},
                            {"imu", r->imu},
                            {"gnss", r->gnss},
                            {"gnss_without_fix", r->gnss_without_fix},
                            {"wheel", r->wheel},
                            {"out_of_order", r->out_of_order},
                            {"duration_s", r->duration_s},
                            {"inspection", inspection_json(r->inspection)}};
        if (import->json) {
          std::printf("%s\n", j.dump(2).c_str());
        } else {
          std::printf(
              "%s -> %s: %zu scans (%zu points, %zu dropped), %zu imu, %zu gnss (%zu without a fix), %zu wheel, "
              "%zu out of order, %.3f s\n",
              import->bag.c_str(), import->out.c_str(), r->scans, r->points, r->dropped_points, r->imu, r->gnss,
              r->gnss_without_fix, r->wheel, r->out_of_order, r->duration_s);
        }
      }
      s = r.status();
    }
    if (!s.ok()) ctx.exit_code = report_failure("dataset import-rosbag", s);
  });

  auto exp = std::make_shared<RosbagCliOptions>();
  cmd = dataset.add_subcommand("export-rosbag", "Write a dataset as a ROS 2 bag (.mcap or .db3)");
  cmd->add_option("dataset", exp->bag, "Dataset directory")->required();
  cmd->add_option("--out", exp->out, "Output bag: NAME.mcap or NAME.db3")->required();
  cmd->add_option("--compression", exp->compression, "MCAP chunk compression: zstd, lz4 or none");
  cmd->callback([exp, &ctx] {
    rosbag::RosbagExportOptions options;
    options.mcap.compression = exp->compression == "none" ? "" : exp->compression;
    auto r = rosbag::export_dataset_to_bag(exp->bag, exp->out, options);
    if (r.ok())
      std::printf("%s -> %s: %zu messages, %zu scans\n", exp->bag.c_str(), exp->out.c_str(), r->messages, r->scans);
    else
      ctx.exit_code = report_failure("dataset export-rosbag", r.status());
  });
}

}  // namespace fleetmap::tools
