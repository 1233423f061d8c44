// `fleetmap dataset export-pcap`: a dataset's sweeps and GNSS fixes as the
// capture a Velodyne would have produced (data packets through
// sensors::VelodyneSweepEncoder, a position packet with $GPRMC per fix,
// PPS locked), for tests, for `import-pcap` round trips and for replaying a
// dataset into a live driver. The dataset's rings must be the model's
// (elevations within 0.01 deg).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "sensors/velodyne_sweep_encoder.hpp"
#include "storage/status.hpp"

namespace fleetmap::dataset {

struct VelodyneExportOptions {
  sensors::VelodyneModel model = sensors::VelodyneModel::kVlp16;
  std::uint16_t data_port = 2368;
  std::uint16_t position_port = 8308;
  bool position_packets = true;  // one per GNSS fix
};

struct VelodyneExportResult {
  std::size_t scans = 0, position_packets = 0;
  double first_azimuth_deg = 0.0;  // where the first sweep starts: the --cut-azimuth that gives the same sweeps
  sensors::VelodyneEncodeCounters lidar;
};

// kInvalidArgument unless the dataset's rings are the model's (within 0.01 deg).
Status check_velodyne_rings(const std::vector<double>& ring_elevations_deg, sensors::VelodyneModel model);
// A position packet with a $GPRMC of `fix`, PPS locked, at absolute time start_unix_s + fix.stamp_s.
void make_velodyne_position_packet(const GnssFix& fix, double start_unix_s, std::uint8_t* out);

Result<VelodyneExportResult> export_velodyne_pcap(const std::string& dataset_dir, const std::string& pcap_path,
                                                  const VelodyneExportOptions& options);

}  // namespace fleetmap::dataset
