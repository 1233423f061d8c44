// fleetmap config dump: the effective settings as a settings file (TOML,
// docs/configuration.md), every key with its default and a comment of its
// unit, meaning and range. With --config, that file over the defaults; with
// --dataset, what the recording states too (IMU noise), as `localize` would
// run them; --for robot with --rig, what `robot` runs with that rig. The
// output loads back into the same settings.
#include <cstdio>
#include <memory>
#include <optional>
#include <string>

#include "tools/commands.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/loam_replay.hpp"
#include "tools/localize_settings.hpp"
#include "tools/repair_settings.hpp"
#include "tools/robot/robot_settings.hpp"

namespace fleetmap::tools {
namespace {

struct ConfigDumpOptions {
  std::string method;  // empty: the --config file's, else ndt++
  std::string config;
  std::string command = "localize";
  std::string dataset;
  std::string rig;
};

Result<std::string> dump_localize(const ConfigDumpOptions& o, const SettingsFile* file) {
  std::string name = o.method;
  if (name.empty()) name = file != nullptr ? file->localize_method().value_or("ndt++") : "ndt++";
  const std::optional<LocalizerMethod> method = parse_method(name);
  if (!method) return InvalidArgument("unknown method '" + name + "' (gnss, imu, ndt+, ndt++, ndt++w, loam)");
  if (*method == LocalizerMethod::kLoam) {
    if (o.dataset.empty()) return dump_loam_settings(nullptr, file);
    FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(o.dataset));
    return dump_loam_settings(&reader.metadata(), file);
  }
  LocalizerSettings settings = localizer_defaults(*method);
  if (!o.dataset.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(o.dataset));
    apply_dataset_metadata(reader.metadata(), settings.ndt.num_threads, settings);
  }
  if (file != nullptr) FLEETMAP_RETURN_IF_ERROR(file->apply_to(settings));
  settings.method = *method;
  return dump_settings(settings);
}

// The robot's file: its localizer's tables and [robot], over the rig.
Result<std::string> dump_robot(const ConfigDumpOptions& o, const SettingsFile* file) {
  robot::RobotOptions options;
  FLEETMAP_RETURN_IF_ERROR(robot::apply_rig_and_file(o.rig, file, options));
  options.method = o.method;
  FLEETMAP_ASSIGN_OR_RETURN(const LocalizerMethod method, robot::robot_method(options, file));
  FLEETMAP_ASSIGN_OR_RETURN(const LocalizerSettings settings, robot::robot_localizer_settings(options, method, file));
  // Without a rig the rig's defaults are left out: in a file they would
  // override the rig a run names.
  return dump_settings(settings, options, !options.rig.empty() || options.rig_in_file);
}

Status run_config_dump(const ConfigDumpOptions& o) {
  std::optional<SettingsFile> file;
  if (!o.config.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(file, SettingsFile::read(o.config));
  }
  if (o.command != "localize" && o.command != "repair" && !o.dataset.empty()) {
    return InvalidArgument("--dataset is for --for localize or repair");
  }
  if (o.command != "localize" && o.command != "robot" && !o.method.empty()) {
    return InvalidArgument("--method is for --for localize or robot");
  }
  if (o.command != "robot" && !o.rig.empty()) return InvalidArgument("--rig is for --for robot");
  std::string text;
  if (o.command == "localize") {
    FLEETMAP_ASSIGN_OR_RETURN(text, dump_localize(o, file ? &*file : nullptr));
  } else if (o.command == "repair") {
    std::optional<dataset::DatasetReader> reader;
    if (!o.dataset.empty()) {
      FLEETMAP_ASSIGN_OR_RETURN(reader, dataset::DatasetReader::open(o.dataset));
    }
    FLEETMAP_ASSIGN_OR_RETURN(const RepairSettings settings,
                              repair_settings_for(reader ? &reader->metadata() : nullptr, file ? &*file : nullptr));
    text = dump_settings(settings);
  } else if (o.command == "robot") {
    FLEETMAP_ASSIGN_OR_RETURN(text, dump_robot(o, file ? &*file : nullptr));
  } else if (o.command == "serve") {
    ServeOptions options;
    if (file) FLEETMAP_RETURN_IF_ERROR(file->apply_to(options));
    text = dump_settings(options);
  } else {
    return InvalidArgument("--for must be localize, repair, serve or robot, got '" + o.command + "'");
  }
  std::fwrite(text.data(), 1, text.size(), stdout);
  return Status::Ok();
}

}  // namespace

void add_config_command(CLI::App& app, CommandContext& ctx) {
  CLI::App* config = app.add_subcommand("config", "Settings files (TOML): print the effective settings");
  config->require_subcommand(1);
  auto o = std::make_shared<ConfigDumpOptions>();
  CLI::App* dump = config->add_subcommand(
      "dump", "Print the effective settings as a settings file, every key with its default and unit");
  dump->add_option("--method", o->method,
                   "gnss | imu | ndt+ | ndt++ | ndt++w | loam (default: the --config file's, else ndt++)");
  dump->add_option("--config", o->config, "A settings file to apply over the defaults");
  dump->add_option("--for", o->command, "The command whose settings: localize, repair, serve or robot")
      ->capture_default_str();
  dump->add_option("--dataset", o->dataset,
                   "localize, repair: take what this recording states (IMU noise, the lidar's range and noise) as "
                   "the command does with it");
  dump->add_option("--rig", o->rig, "robot: take what this rig states (extrinsics, IMU noise) as `robot --rig` does");
  dump->callback([o, &ctx] {
    const Status s = run_config_dump(*o);
    if (!s.ok()) ctx.exit_code = report_failure("config dump", s);
  });
}

}  // namespace fleetmap::tools
