// The keys of a settings file (docs/configuration.md): which field of which
// settings struct each one sets, its unit and its allowed range. One file
// may hold the tables of every command ([localize...], [repair...],
// [serve], [robot...]); each command applies its own and checks the others.
//
// Not in the file, on purpose: what a recording states about itself
// (extrinsics, sweep period, start time), what the machine decides (thread
// counts) and per-run names (survey viewpoints, a replay's robot id): those
// come from the dataset and the command line. A live robot has no
// recording: its rig and its name are in [robot].
#pragma once

#include "localizer/localizer_pipeline.hpp"
#include "repair/loam_localizer.hpp"
#include "repair/repair_gate.hpp"
#include "repair/repair_validation.hpp"
#include "repair/tile_rebuild.hpp"
#include "tools/config/settings_visitor.hpp"
#include "tools/robot/robot_options.hpp"
#include "tools/serve_options.hpp"

namespace fleetmap::tools {

// What `fleetmap repair` takes from a settings file.
struct RepairSettings {
  TileRebuildSettings rebuild;
  RepairValidationSettings validation;
  RepairGateSettings gate;
};

// Each visits the command's table and everything below it: [localize]
// (with `method`), [repair], [serve], [robot].
void visit_localize_settings(SettingsVisitor& v, LocalizerSettings& s);
void visit_repair_settings(SettingsVisitor& v, RepairSettings& s);
void visit_serve_options(SettingsVisitor& v, ServeOptions& s);
// `localize --method loam`'s LOAM: [loam].
void visit_loam_settings(SettingsVisitor& v, LoamLocalizerSettings& s);
// The robot's own options; its localizer takes [localize]. Without
// `rig_table`, [robot.sensors] is left out (a dump without a rig: defaults there
// would override the rig a run names).
void visit_robot_options(SettingsVisitor& v, robot::RobotOptions& s, bool rig_table = true);

}  // namespace fleetmap::tools
