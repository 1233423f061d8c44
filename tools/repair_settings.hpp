// `fleetmap repair`'s settings for a recording: the defaults with what its
// lidar states (LOAM's range limits, range noise and sweep period, fed as
// `localize --method loam` feeds them) < the settings file's [repair]
// tables. Shared by the command and `fleetmap config dump --for repair
// --dataset`, so the dump prints what a repair of that recording runs.
#pragma once

#include "storage/status.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/dataset/dataset_metadata.hpp"

namespace fleetmap::tools {

// `meta` null: no recording, the defaults. `file` may be null.
Result<RepairSettings> repair_settings_for(const dataset::DatasetMetadata* meta, const SettingsFile* file);

}  // namespace fleetmap::tools
