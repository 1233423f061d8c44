// The localizer's settings for a recording: the defaults with what the
// dataset's metadata states (extrinsics, sweep period, the IMU's data-sheet
// noise). Shared by `fleetmap localize` and `fleetmap bench localize`, so a
// benchmark runs exactly what a replay runs.
#pragma once

#include <string>

#include "localizer/localizer_pipeline.hpp"
#include "tools/dataset/dataset_metadata.hpp"

namespace fleetmap::tools {

// A method's defaults, before any recording: what `fleetmap config dump`
// prints and a settings file starts from.
LocalizerSettings localizer_defaults(LocalizerMethod method);

// What the recording states onto `settings`: extrinsics, sweep period, start
// time, the IMU's data-sheet noise; and the thread count.
void apply_dataset_metadata(const dataset::DatasetMetadata& meta, int threads, LocalizerSettings& settings);

// localizer_defaults(method) with apply_dataset_metadata.
LocalizerSettings localizer_settings_for_dataset(const dataset::DatasetMetadata& meta, LocalizerMethod method,
                                                 int threads);

// Where the map's survey saw from (mapserver/survey_viewpoints.hpp), into
// settings.survey_viewpoints: `option` is a CSV path, "none" (off) or empty,
// which takes the dataset's prior_map_viewpoints.csv when it has one. A named
// file that is missing or malformed is an error.
Status load_survey_viewpoints(const std::string& dataset_dir, const std::string& option,
                              TileMismatchSettings& settings);

}  // namespace fleetmap::tools
