// The keys of a settings file (docs/configuration.md): which field of which
// settings struct each one sets, its unit and its allowed range. One file
// may hold the tables of all three commands ([localize...], [repair...],
// [serve]); each command applies its own and checks the others.
//
// Not in the file, on purpose: what a recording states about itself
// (extrinsics, sweep period, start time), what the machine decides (thread
// counts) and per-run names (robot id, survey viewpoints): those come from
// the dataset and the command line.
#pragma once

#include "localizer/localizer_pipeline.hpp"
#include "repair/repair_gate.hpp"
#include "repair/repair_validation.hpp"
#include "repair/tile_rebuild.hpp"
#include "tools/config/settings_visitor.hpp"
#include "tools/serve_options.hpp"

namespace fleetmap::tools {

// What `fleetmap repair` takes from a settings file.
struct RepairSettings {
  TileRebuildSettings rebuild;
  RepairValidationSettings validation;
  RepairGateSettings gate;
};

// Each visits the command's table and everything below it: [localize]
// (with `method`), [repair], [serve].
void visit_localize_settings(SettingsVisitor& v, LocalizerSettings& s);
void visit_repair_settings(SettingsVisitor& v, RepairSettings& s);
void visit_serve_options(SettingsVisitor& v, ServeOptions& s);

}  // namespace fleetmap::tools
