// A dataset's recording as the repair engine reads it (repair/tile_rebuild.hpp
// RepairSweepSource): `fleetmap repair` and `fleetmap repair-gaps` rebuild
// from the same sweeps, IMU and lidar description.
#pragma once

#include <memory>
#include <string>

#include "repair/tile_rebuild.hpp"
#include "tools/dataset/dataset_reader.hpp"

namespace fleetmap::tools {

// The reader must outlive the source (its reads go through it).
inline Result<RepairSweepSource> dataset_sweep_source(const dataset::DatasetReader& reader) {
  const dataset::DatasetMetadata& meta = reader.metadata();
  RepairSweepSource sweeps;
  for (const auto& e : reader.scans().index()) sweeps.stamps_s.push_back(e.stamp_s);
  const dataset::ScanFileReader& scans = reader.scans();
  // One decode buffer per source; the source is read from one thread.
  auto scratch = std::make_shared<std::string>();
  sweeps.read = [&scans, scratch](std::size_t i, LidarScan& out) { return scans.read(i, &out, scratch.get()); };
  sweeps.imu = &reader.imu();
  sweeps.sweep_period_s = meta.lidar.sweep_period_s;
  sweeps.T_base_lidar = meta.lidar_to_base.as_isometry();
  sweeps.T_base_imu = meta.imu_to_base.as_isometry();
  FLEETMAP_ASSIGN_OR_RETURN(sweeps.ring_model,
                            RingModel::create(meta.lidar.elevations_deg, meta.lidar.azimuth_resolution_deg));
  return sweeps;
}

}  // namespace fleetmap::tools
