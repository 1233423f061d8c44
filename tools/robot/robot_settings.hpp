// Where `fleetmap robot`'s settings come from (docs/robot.md, "Settings"):
// the defaults < what the rig states (--rig, else the file's robot.rig) <
// the settings file's [robot] and [localize] tables < the flags given. The
// command and `fleetmap config dump --for robot` share these, so the dump
// prints what the robot runs.
#pragma once

#include <string>

#include "localizer/localizer_pipeline.hpp"
#include "storage/status.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/dataset/dataset_metadata.hpp"
#include "tools/robot/robot_options.hpp"

namespace fleetmap::tools::robot {

// A dataset directory or its metadata.json.
Result<dataset::DatasetMetadata> read_rig(const std::string& path);

// Onto `options` (the defaults, with the flags when the caller has them):
// the rig, `rig_flag` if not empty, else the file's robot.rig (its metadata
// into rig_metadata), then the file's [robot] tables. The caller applies
// the flags it was given afterwards.
Status apply_rig_and_file(const std::string& rig_flag, const SettingsFile* file, RobotOptions& options);

// The localizer's settings: the method's defaults with what the rig states,
// live defaults (no blocking on tile loads), the file's [localize] tables,
// then the options (threads, --wait-for-tiles and --detect-mismatch turn
// on, robot id).
Result<LocalizerSettings> robot_localizer_settings(const RobotOptions& options, LocalizerMethod method,
                                                   const SettingsFile* file);

// The method: --method, else the file's, else ndt++; a map method.
Result<LocalizerMethod> robot_method(const RobotOptions& options, const SettingsFile* file);

}  // namespace fleetmap::tools::robot
