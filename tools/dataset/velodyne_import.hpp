// `fleetmap dataset import-pcap`: a Velodyne packet capture (libpcap) into a
// dataset directory (docs/dataset-format.md, "Velodyne captures").
//
// Data packets (UDP, default port 2368) become sweeps through
// sensors::VelodyneSweepDecoder; position packets (port 8308) give GNSS fixes
// from their $GPRMC unless a GNSS file is given. IMU, wheel and ground truth
// come from CSV files in the dataset's own format, whose stamps are in the
// output's time base (seconds since start_unix_s).
//
// Time: the sensor's clock (µs past the hour in each packet), its hour taken
// from the capture's first packet timestamp and unwrapped across hours;
// start_unix_s is the first data packet's time rounded down to the second
// unless given. The output is written to OUT.partial and renamed onto OUT
// only when everything succeeded.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "sensors/nmea.hpp"
#include "sensors/velodyne_sweep_decoder.hpp"
#include "storage/status.hpp"
#include "storage/tile_store.hpp"
#include "tools/dataset/dataset_metadata.hpp"
#include "tools/dataset/pcap_udp.hpp"

namespace fleetmap::dataset {

struct VelodyneImportOptions {
  std::optional<sensors::VelodyneModel> model;  // from the packets' product ID when unset
  std::uint16_t data_port = 2368;
  std::uint16_t position_port = 8308;
  double cut_azimuth_deg = 0.0;  // Velodyne azimuth: clockwise from the sensor's forward axis
  sensors::VelodyneReturnSelection returns = sensors::VelodyneReturnSelection::kAuto;
  double min_range_m = 0.0;
  std::string imu_csv, gnss_csv, wheel_csv, ground_truth_csv, prior_map_pcd;
  std::optional<double> start_unix_s;
  std::optional<GeoOrigin> origin;  // default: the first GNSS fix
  // T_base_lidar and T_base_imu (default identity: base is the lidar frame).
  std::optional<Extrinsic> lidar_to_base, imu_to_base;
  // An RMC reports no accuracy: the 1-sigma written for its fixes.
  double rmc_position_std_m = 2.5;
  bool overwrite = false;
};

struct VelodyneImportResult {
  std::string model;
  std::size_t scans = 0, points = 0, imu = 0, gnss = 0, wheel = 0, ground_truth = 0;
  double duration_s = 0.0;
  double start_unix_s = 0.0;
  PcapReadCounters pcap;
  sensors::VelodyneDecodeCounters lidar;
  sensors::NmeaCounters nmea;
  std::uint64_t data_packets = 0, position_packets = 0;
  std::uint64_t wrong_size = 0;       // on the data or position port but not 1206 / 512 bytes
  std::uint64_t corrupt_packets = 0;  // right size, bad content (block flag, azimuth, timestamp)
  std::uint64_t other_ports = 0;
  std::uint64_t partial_sweeps_dropped = 0;
  std::vector<std::string> warnings;
};

Result<VelodyneImportResult> import_velodyne_pcap(const std::string& pcap_path, const std::string& out_dir,
                                                  const VelodyneImportOptions& options);

}  // namespace fleetmap::dataset
