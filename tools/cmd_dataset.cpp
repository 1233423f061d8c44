// fleetmap dataset info|export-scan: look into a dataset directory
// (docs/dataset-format.md) without writing code.
#include <cstdio>
#include <map>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "tools/commands.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/pcd_io.hpp"

namespace fleetmap::tools {

namespace {

struct DatasetOptions {
  std::string dir;
  bool json = false;
  std::size_t scan_index = 0;
  std::string out;
};

template <typename T>
nlohmann::json sensor_summary(const std::vector<T>& v, double nominal_hz) {
  nlohmann::json j = {{"count", v.size()}, {"nominal_rate_hz", nominal_hz}};
  if (v.size() >= 2) {
    const double span = v.back().stamp_s - v.front().stamp_s;
    j["first_s"] = v.front().stamp_s;
    j["last_s"] = v.back().stamp_s;
    j["measured_rate_hz"] = span > 0.0 ? static_cast<double>(v.size() - 1) / span : 0.0;
  }
  return j;
}

nlohmann::json info_json(const dataset::DatasetReader& r) {
  const dataset::DatasetMetadata& m = r.metadata();
  nlohmann::json j;
  j["dir"] = r.dir();
  j["description"] = m.description;
  j["format_version"] = m.format_version;
  j["duration_s"] = m.duration_s;
  j["start_s"] = r.start_s();
  j["end_s"] = r.end_s();
  j["origin"] = {{"lat_deg", m.origin.lat_deg}, {"lon_deg", m.origin.lon_deg}, {"alt_m", m.origin.alt_m}};
  j["sensors"]["imu"] = sensor_summary(r.imu(), m.rates.imu_hz);
  j["sensors"]["gnss"] = sensor_summary(r.gnss(), m.rates.gnss_hz);
  j["sensors"]["wheel"] = sensor_summary(r.wheel(), m.rates.wheel_hz);
  j["sensors"]["ground_truth"] = sensor_summary(r.ground_truth(), m.rates.ground_truth_hz);
  const auto& index = r.scans().index();
  std::uint64_t points = 0;
  for (const auto& e : index) points += e.point_count;
  nlohmann::json lidar = {{"count", index.size()},
                          {"nominal_rate_hz", m.rates.lidar_hz},
                          {"rings", m.lidar.ring_count()},
                          {"points", points},
                          {"scans_bin_bytes", r.scans().file_bytes()}};
  if (index.size() >= 2) {
    const double span = index.back().stamp_s - index.front().stamp_s;
    lidar["measured_rate_hz"] = span > 0.0 ? static_cast<double>(index.size() - 1) / span : 0.0;
    lidar["mean_points_per_scan"] = static_cast<double>(points) / static_cast<double>(index.size());
    lidar["bytes_per_point"] = points ? static_cast<double>(r.scans().file_bytes()) / static_cast<double>(points) : 0.0;
  }
  j["sensors"]["lidar"] = lidar;
  j["prior_map"] = r.prior_map_header() ? nlohmann::json{{"points", r.prior_map_header()->points}}
                                        : nlohmann::json(nullptr);
  j["scenario"] = {{"simulated", m.scenario.simulated},
                   {"seed", m.scenario.seed},
                   {"world_seed", m.scenario.world_seed},
                   {"laps", m.scenario.laps},
                   {"actors", m.scenario.actors},
                   {"route_length_m", m.scenario.route_length_m}};
  if (r.truth_regions_json()) {
    const nlohmann::json truth = nlohmann::json::parse(*r.truth_regions_json(), nullptr, false);
    std::map<std::string, int> kinds;
    for (const char* group : {"corruptions", "changes"}) {
      if (!truth.contains(group) || !truth[group].is_array()) continue;
      for (const auto& region : truth[group]) {
        if (region.contains("kind") && region["kind"].is_string()) ++kinds[region["kind"].get<std::string>()];
      }
    }
    j["truth"]["regions_by_kind"] = kinds;
    if (truth.contains("moving_actors")) j["truth"]["moving_actors"] = truth["moving_actors"];
  }
  j["truth"]["current_scene"] = r.truth_scene_path().has_value();
  return j;
}

void print_info(const nlohmann::json& j) {
  std::printf("dataset      %s\n", j["dir"].get<std::string>().c_str());
  std::printf("description  %s\n", j["description"].get<std::string>().c_str());
  std::printf("duration     %.2f s (stamps %.2f .. %.2f)\n", j["duration_s"].get<double>(), j["start_s"].get<double>(),
              j["end_s"].get<double>());
  std::printf("origin       %.8f, %.8f, %.2f m (WGS84; map frame ENU)\n", j["origin"]["lat_deg"].get<double>(),
              j["origin"]["lon_deg"].get<double>(), j["origin"]["alt_m"].get<double>());
  for (const char* name : {"lidar", "imu", "gnss", "wheel", "ground_truth"}) {
    const auto& s = j["sensors"][name];
    std::printf("%-12s %8llu messages, nominal %6.1f Hz", name, s["count"].get<unsigned long long>(),
                s["nominal_rate_hz"].get<double>());
    if (s.contains("measured_rate_hz")) std::printf(", measured %7.2f Hz", s["measured_rate_hz"].get<double>());
    if (std::string(name) == "lidar" && s.contains("mean_points_per_scan")) {
      std::printf(", %llu points (%.0f per scan, %.2f B/point on disk)", s["points"].get<unsigned long long>(),
                  s["mean_points_per_scan"].get<double>(), s["bytes_per_point"].get<double>());
    }
    std::printf("\n");
  }
  if (!j["prior_map"].is_null()) std::printf("prior map    %llu points\n", j["prior_map"]["points"].get<unsigned long long>());
  const auto& sc = j["scenario"];
  if (sc["simulated"].get<bool>()) {
    std::printf("scenario     simulated, seed %llu, world seed %llu, %d lap(s) of %.0f m, actors %s\n",
                sc["seed"].get<unsigned long long>(), sc["world_seed"].get<unsigned long long>(), sc["laps"].get<int>(),
                sc["route_length_m"].get<double>(), sc["actors"].get<bool>() ? "on" : "off");
  }
  if (j.contains("truth") && j["truth"].contains("regions_by_kind")) {
    std::printf("truth        regions:");
    if (j["truth"]["regions_by_kind"].empty()) std::printf(" none");
    for (const auto& [kind, n] : j["truth"]["regions_by_kind"].items()) std::printf(" %s x%d", kind.c_str(), n.get<int>());
    std::printf("; current scene cloud %s\n", j["truth"]["current_scene"].get<bool>() ? "yes" : "no");
  }
}

Status run_info(const DatasetOptions& o) {
  FLEETMAP_ASSIGN_OR_RETURN(const dataset::DatasetReader reader, dataset::DatasetReader::open(o.dir));
  const nlohmann::json j = info_json(reader);
  if (o.json) {
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    print_info(j);
  }
  return Status::Ok();
}

Status run_export_scan(const DatasetOptions& o) {
  FLEETMAP_ASSIGN_OR_RETURN(const dataset::DatasetReader reader, dataset::DatasetReader::open(o.dir));
  if (o.scan_index >= reader.scans().size()) {
    return OutOfRange("scan " + std::to_string(o.scan_index) + " does not exist: the dataset has " +
                      std::to_string(reader.scans().size()) + " scans");
  }
  FLEETMAP_ASSIGN_OR_RETURN(const LidarScan scan, reader.scans().read(o.scan_index));
  FLEETMAP_RETURN_IF_ERROR(dataset::write_scan_pcd(o.out, scan));
  std::printf("wrote scan %zu (stamp %.3f s, %zu points, lidar frame) to %s\n", o.scan_index, scan.stamp_s,
              scan.points.size(), o.out.c_str());
  return Status::Ok();
}

}  // namespace

void add_dataset_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<DatasetOptions>();
  CLI::App* cmd = app.add_subcommand("dataset", "Inspect a dataset directory and export its scans");
  cmd->require_subcommand(1);

  CLI::App* info = cmd->add_subcommand("info", "Duration, counts and rates per sensor, georeference, scenario truth");
  info->add_option("dir", opts->dir, "Dataset directory")->required();
  info->add_flag("--json", opts->json, "Machine-readable output");
  info->callback([opts, &ctx] {
    const Status s = run_info(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("dataset info", s);
  });

  CLI::App* exp = cmd->add_subcommand("export-scan", "Write one scan as PCD (x y z intensity ring time)");
  exp->add_option("dir", opts->dir, "Dataset directory")->required();
  exp->add_option("index", opts->scan_index, "Scan index (0-based)")->required();
  exp->add_option("out", opts->out, "Output .pcd file")->required();
  exp->callback([opts, &ctx] {
    const Status s = run_export_scan(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("dataset export-scan", s);
  });
}

}  // namespace fleetmap::tools
