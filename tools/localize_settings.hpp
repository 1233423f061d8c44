// The localizer's settings for a recording: the defaults with what the
// dataset's metadata states (extrinsics, sweep period, the IMU's data-sheet
// noise). Shared by `fleetmap localize` and `fleetmap bench localize`, so a
// benchmark runs exactly what a replay runs.
#pragma once

#include "localizer/localizer_pipeline.hpp"
#include "tools/dataset/dataset_metadata.hpp"

namespace fleetmap::tools {

LocalizerSettings localizer_settings_for_dataset(const dataset::DatasetMetadata& meta, LocalizerMethod method,
                                                 int threads);

}  // namespace fleetmap::tools
