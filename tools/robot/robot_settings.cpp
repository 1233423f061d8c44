#include "tools/robot/robot_settings.hpp"

#include <fstream>
#include <sstream>

#include "tools/dataset/dataset_reader.hpp"
#include "tools/localize_settings.hpp"

namespace fleetmap::tools::robot {

Result<dataset::DatasetMetadata> read_rig(const std::string& path) {
  if (path.size() >= 5 && path.compare(path.size() - 5, 5, ".json") == 0) {
    std::ifstream in(path);
    if (!in) return NotFound("--rig: cannot read " + path);
    std::stringstream text;
    text << in.rdbuf();
    return dataset::metadata_from_json(text.str(), path);
  }
  return dataset::read_dataset_metadata(path);
}

Status apply_rig_and_file(const std::string& rig_flag, const SettingsFile* file, RobotOptions& options) {
  std::string rig = rig_flag;
  if (rig.empty() && file != nullptr) {
    RobotOptions from_file;
    FLEETMAP_RETURN_IF_ERROR(file->apply_to(from_file));
    rig = from_file.rig;
  }
  if (!rig.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(options.rig_metadata, read_rig(rig));
  }
  if (file != nullptr) {
    FLEETMAP_RETURN_IF_ERROR(file->apply_to(options));
    options.rig_in_file = file->holds("robot.sensors");
  }
  options.rig = rig;
  return Status::Ok();
}

Result<LocalizerMethod> robot_method(const RobotOptions& options, const SettingsFile* file) {
  const std::string name = !options.method.empty()
                               ? options.method
                               : (file != nullptr ? file->localize_method().value_or("ndt++") : std::string("ndt++"));
  const auto method = parse_method(name);
  if (!method || !method_uses_map(*method))
    return InvalidArgument("--method must be a map method: ndt+, ndt++ or ndt++w, not '" + name + "'");
  return *method;
}

Result<LocalizerSettings> robot_localizer_settings(const RobotOptions& options, LocalizerMethod method,
                                                   const SettingsFile* file) {
  LocalizerSettings settings = localizer_settings_for_dataset(options.rig_metadata, method, options.threads);
  // Live, the matcher goes on with the current map window while the next
  // one is built; a replay blocks for deterministic output.
  settings.wait_for_tiles = false;
  if (file != nullptr) FLEETMAP_RETURN_IF_ERROR(file->apply_to(settings));
  settings.method = method;
  if (options.wait_for_tiles) settings.wait_for_tiles = true;
  if (options.detect_mismatch) settings.detect_mismatch = true;
  settings.mismatch.robot_id = options.robot_id;
  return settings;
}

}  // namespace fleetmap::tools::robot
