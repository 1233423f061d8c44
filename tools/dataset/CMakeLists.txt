# Dataset format (docs/dataset-format.md): writer, validating reader with a
# time-ordered sensor stream, scan codec, PCD and KITTI readers.
fleetmap_add_library(dataset
  dataset_metadata.cpp
  csv_table.cpp
  sensor_csv.cpp
  scan_codec.cpp
  scan_file.cpp
  pcd_io.cpp
  dataset_writer.cpp
  dataset_reader.cpp
  kitti_reader.cpp
  kitti_text.cpp
  kitti_recording.cpp
  kitti_import.cpp
  pcap_udp.cpp
  velodyne_import.cpp
  velodyne_export.cpp
)
target_link_libraries(fleetmap_dataset
  PUBLIC fleetmap::storage fleetmap::mapserver fleetmap::sensors Eigen3::Eigen
  PRIVATE nlohmann_json::nlohmann_json PkgConfig::ZSTD TBB::tbb PkgConfig::PCAP)
