// The dataset's PCD files over mapserver's PCD implementation
// (mapserver/pcd_format, pcd_stream_reader, pcd_writer): prior_map.pcd and
// truth/current_scene.pcd are written with PcdWriter (x y z intensity,
// float32, binary); this file adds what is specific to the dataset.
#pragma once

#include <string>

#include "localizer/sensor_data.hpp"
#include "mapserver/pcd_format.hpp"
#include "mapserver/pcd_writer.hpp"
#include "storage/status.hpp"

namespace fleetmap::dataset {

// Opens the PCD and checks it as PcdStreamReader::open does (header, x/y/z
// present, a binary body of exactly the declared size: short is kDataLoss)
// without reading the points; returns the header.
Result<PcdHeader> read_pcd_file_header(const std::string& path);

// Settings for the dataset's clouds: x y z intensity, all float32.
PcdWriterSettings cloud_pcd_settings();

// x y z intensity (F4), ring (U2), time (F4, seconds since the sweep's stamp).
Status write_scan_pcd(const std::string& path, const LidarScan& scan);

}  // namespace fleetmap::dataset
