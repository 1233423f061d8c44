#include "tools/repair_settings.hpp"

#include "repair/loam_settings_from_lidar.hpp"
#include "tools/loam_replay.hpp"

namespace fleetmap::tools {

Result<RepairSettings> repair_settings_for(const dataset::DatasetMetadata* meta, const SettingsFile* file) {
  RepairSettings settings;
  if (meta != nullptr) apply_lidar_description(lidar_description_from_metadata(*meta), settings.rebuild.loam);
  if (file != nullptr) FLEETMAP_RETURN_IF_ERROR(file->apply_to(settings));
  return settings;
}

}  // namespace fleetmap::tools
