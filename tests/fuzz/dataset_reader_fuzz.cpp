// Fuzz target: DatasetReader::open and a full replay of its stream, on a small
// valid dataset one of whose files is replaced by the input. The input's first
// byte picks the file (metadata.json, imu.csv, gnss.csv, wheel.csv,
// ground_truth.csv, scans.idx, scans.bin, truth/gnss_error.csv,
// truth/imu_bias.csv), the rest is its content; every other file stays valid,
// so the fuzzer reaches each file's checks rather than the first one's.
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/dataset_writer.hpp"
#include "tools/dataset/sensor_csv.hpp"

namespace {

namespace fs = std::filesystem;
using namespace fleetmap;

constexpr std::array<const char*, 9> kFiles = {
    dataset::files::kMetadata,    dataset::files::kImu,       dataset::files::kGnss,  dataset::files::kWheel,
    dataset::files::kGroundTruth, dataset::files::kScanIndex, dataset::files::kScans, dataset::files::kTruthGnssError,
    dataset::files::kTruthImuBias};

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary | std::ios::ate);  // tellg-sized, as in fuzz_replay_main.cpp
  std::string bytes(static_cast<std::size_t>(std::max<std::streamoff>(0, in.tellg())), '\0');
  in.seekg(0);
  in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return bytes;
}

void write_bytes(const fs::path& p, const char* data, std::size_t size) {
  std::FILE* f = std::fopen(p.c_str(), "wb");
  if (f == nullptr) std::abort();
  if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
}

// Half a second of every sensor, and five small sweeps.
struct Baseline {
  fs::path dir;
  std::array<std::string, kFiles.size()> original;

  Baseline() {
    dir = fs::temp_directory_path() / ("fleetmap-fuzz-dataset-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    dataset::DatasetMetadata m;
    m.origin = {39.79, 116.50, 30.0};
    m.duration_s = 0.5;
    m.lidar = dataset::make_16_beam_ring_model();
    auto w = dataset::DatasetWriter::create(dir.string(), m);
    if (!w.ok()) std::abort();
    for (int k = 0; k <= 50; ++k) {
      ImuSample s;
      s.stamp_s = k * 0.01;
      s.linear_acceleration_mps2 = Eigen::Vector3d(0.1, 0.0, 9.81);
      if (!w->add(s).ok()) std::abort();
    }
    for (int k = 0; k <= 2; ++k) {
      GnssFix f;
      f.stamp_s = k * 0.2;
      f.lat_deg = 39.79;
      f.lon_deg = 116.50;
      if (!w->add(f).ok()) std::abort();
    }
    for (int k = 0; k <= 25; ++k) {
      if (!w->add(WheelSpeed{k * 0.02, 1.0}).ok()) std::abort();
    }
    for (int k = 0; k <= 50; ++k) {
      PoseStamped p;
      p.stamp_s = k * 0.01;
      if (!w->add_ground_truth(p).ok()) std::abort();
    }
    for (int k = 0; k < 5; ++k) {
      LidarScan scan;
      scan.stamp_s = k * 0.1;
      for (int c = 0; c < 36; ++c) {
        for (std::uint16_t ring = 0; ring < 16; ++ring) {
          const double az = c * 0.1745, el = (-15.0 + 2.0 * ring) * 0.01745;
          LidarPoint p;
          p.x_m = static_cast<float>(10.0 * std::cos(el) * std::cos(az));
          p.y_m = static_cast<float>(10.0 * std::cos(el) * std::sin(az));
          p.z_m = static_cast<float>(10.0 * std::sin(el));
          p.ring = ring;
          p.time_offset_s = static_cast<float>(0.1 * c / 36.0);
          scan.points.push_back(p);
        }
      }
      if (!w->add(scan).ok()) std::abort();
    }
    if (!w->finish().ok()) std::abort();
    {
      const std::string e =
          "stamp_s,error_east_m,error_north_m,error_up_m,heading_error_rad,multipath,"
          "near_tall_building\n0.000000,0.1,0.2,0.3,0.01,0,1\n";
      write_bytes(dir / dataset::files::kTruthGnssError, e.data(), e.size());
      const std::string b =
          "stamp_s,gyro_bias_x_radps,gyro_bias_y_radps,gyro_bias_z_radps,acc_bias_x_mps2,"
          "acc_bias_y_mps2,acc_bias_z_mps2\n0.000000,0,0,0,0,0,0\n";
      write_bytes(dir / dataset::files::kTruthImuBias, b.data(), b.size());
    }
    for (std::size_t i = 0; i < kFiles.size(); ++i) original[i] = read_bytes(dir / kFiles[i]);
    if (!dataset::DatasetReader::open(dir.string()).ok()) std::abort();  // the baseline itself must be valid
  }
  ~Baseline() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const Baseline baseline;
  if (size == 0) return 0;
  const std::size_t which = data[0] % kFiles.size();
  const fs::path target = baseline.dir / kFiles[which];
  write_bytes(target, reinterpret_cast<const char*>(data + 1), size - 1);
  auto reader = dataset::DatasetReader::open(baseline.dir.string());
  if (reader.ok()) {
    auto stream = reader->stream();
    dataset::SensorMessage message;
    for (;;) {
      auto more = stream->next(&message);
      if (!more.ok() || !*more) break;
    }
  }
  const std::string& original = baseline.original[which];
  write_bytes(target, original.data(), original.size());
  return 0;
}
