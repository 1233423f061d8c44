// The tables several commands share ([localize.ndt] and [repair.ndt], the
// GNSS and IMU gates of [localize] and [loam]), and the bounds of counts,
// for the schema's files: settings_schema.cpp ([localize]),
// settings_schema_repair.cpp ([repair], [loam]), settings_schema_serve.cpp
// and settings_schema_robot.cpp.
#pragma once

#include <cstdint>

#include "tools/config/settings_schema.hpp"

namespace fleetmap::tools {

// Counts that bound work per scan or per window: large enough for any
// sensor, small enough that a typo cannot ask for unbounded memory.
inline constexpr std::int64_t kMaxCount = 1'000'000'000;
inline constexpr std::int64_t kMaxIterations = 100'000;

void visit_imu_gate(SettingsVisitor& v, ImuGateSettings& s);
void visit_gnss(SettingsVisitor& v, GnssConversionSettings& s);
void visit_ndt_matcher(SettingsVisitor& v, const char* name, NdtMatcherSettings& s);
void visit_ndt_voxel(SettingsVisitor& v, const char* name, NdtVoxelSettings& s);

}  // namespace fleetmap::tools
