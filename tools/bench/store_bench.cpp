// store_bench: the tile codec and the SQLite tile store, measured.
//
//   store_bench [--pcd FILE] [--kitti FILE] [--tiles N] [--reads N] [--reps N]
//
// Prints medians (and p99 for reads) of:
//   - encode / decode time of realistic tiles (the densest 20 m tile of a raw
//     64-beam lidar scan in KITTI layout, of a voxelized survey map
//     (hdl_localization's map2.pcd), and a synthetic tile of three noisy
//     planes), and their size per point against PCD binary_compressed of the
//     same points (PCL's writer: the baseline);
//   - bytes per point over every tile of the map, codec vs PCD;
//   - commit throughput: single commits (one fsync each) and one batch;
//   - head read latency (read_head, and read_head + decode) for random tiles
//     of a store with N tiles, and with two reader threads at once.
// This is a command, not a test: nothing is asserted.
#include <pcl/PCLPointCloud2.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "storage/sqlite_tile_store.hpp"
#include "storage/tile_codec.hpp"

namespace {

using namespace fleetmap;
using Clock = std::chrono::steady_clock;

struct Args {
  std::string pcd = std::string(FLEETMAP_SHARED_DATA_DIR) + "/hdl_map/map2.pcd";
  std::string kitti = std::string(FLEETMAP_SHARED_DATA_DIR) + "/kitti_format_scans/000000.bin";
  int tiles = 3000;
  int reads = 5000;
  int reps = 21;
};

Args parse_args(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "store_bench: %s needs a value\n", flag.c_str());
        std::exit(1);
      }
      return argv[++i];
    };
    if (flag == "--pcd") {
      a.pcd = value();
    } else if (flag == "--kitti") {
      a.kitti = value();
    } else if (flag == "--tiles") {
      a.tiles = std::max(1, std::atoi(value().c_str()));
    } else if (flag == "--reads") {
      a.reads = std::max(1, std::atoi(value().c_str()));
    } else if (flag == "--reps") {
      a.reps = std::max(1, std::atoi(value().c_str()));
    } else {
      std::fprintf(stderr, "usage: store_bench [--pcd FILE] [--kitti FILE] [--tiles N] [--reads N] [--reps N]\n");
      std::exit(flag == "--help" || flag == "-h" ? 0 : 1);
    }
  }
  return a;
}

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto idx = static_cast<std::size_t>(std::round(q * static_cast<double>(v.size() - 1)));
  return v[idx];
}

// CPU time of the calling thread: the machine may be shared, and wall time
// would then measure the neighbours as much as the code.
double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

template <typename F>
double median_cpu_seconds(int reps, F&& f) {
  std::vector<double> t;
  for (int r = 0; r < reps; ++r) {
    const double t0 = thread_cpu_seconds();
    f();
    t.push_back(thread_cpu_seconds() - t0);
  }
  return percentile(t, 0.5);
}

// PCD binary_compressed (LZF over field-major floats) of the same points,
// written by PCL to memory: the interoperable baseline the codec must beat.
std::size_t pcd_binary_compressed_bytes(const TileCloud& tile) {
  pcl::PointCloud<pcl::PointXYZI> cloud;
  cloud.reserve(tile.points.size());
  for (const TilePoint& p : tile.points) {
    pcl::PointXYZI q;
    q.x = p.x_m;
    q.y = p.y_m;
    q.z = p.z_m;
    q.intensity = p.intensity;
    cloud.push_back(q);
  }
  pcl::PCLPointCloud2 blob;
  pcl::toPCLPointCloud2(cloud, blob);
  std::ostringstream out;
  pcl::PCDWriter writer;
  if (writer.writeBinaryCompressed(out, blob) != 0) return 0;
  return out.str().size();
}

// A point cloud cut into 20 m tiles, points relative to each tile's origin.
std::map<TileKey, TileCloud> cut_into_tiles(const pcl::PointCloud<pcl::PointXYZI>& cloud, double tile_m) {
  std::map<TileKey, TileCloud> tiles;
  for (const auto& p : cloud) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    const TileKey key{static_cast<std::int32_t>(std::floor(static_cast<double>(p.x) / tile_m)),
                      static_cast<std::int32_t>(std::floor(static_cast<double>(p.y) / tile_m))};
    TileCloud& t = tiles[key];
    t.key = key;
    t.has_intensity = true;
    t.points.push_back({static_cast<float>(static_cast<double>(p.x) - key.ix * tile_m),
                        static_cast<float>(static_cast<double>(p.y) - key.iy * tile_m), p.z, p.intensity});
  }
  return tiles;
}

pcl::PointCloud<pcl::PointXYZI> load_pcd(const std::string& path) {
  pcl::PointCloud<pcl::PointXYZI> cloud;
  if (!std::filesystem::exists(path) || pcl::io::loadPCDFile(path, cloud) != 0) cloud.clear();
  return cloud;
}

// KITTI velodyne layout: N x (x, y, z, reflectance) float32, little-endian.
pcl::PointCloud<pcl::PointXYZI> load_kitti_bin(const std::string& path) {
  pcl::PointCloud<pcl::PointXYZI> cloud;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return cloud;
  float v[4];
  while (std::fread(v, sizeof(float), 4, f) == 4) {
    pcl::PointXYZI p;
    p.x = v[0];
    p.y = v[1];
    p.z = v[2];
    p.intensity = v[3];
    cloud.push_back(p);
  }
  std::fclose(f);
  return cloud;
}

// Ground plus two walls with 2 cm noise, integer intensities: the shape of a
// street tile, for when the real map is absent (and as a second data point).
TileCloud synthetic_planes_tile(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 20.0f), h(0.0f, 8.0f);
  std::normal_distribution<float> noise(0.0f, 0.02f);
  std::uniform_int_distribution<int> intensity(0, 255);
  TileCloud t;
  t.key = {1, 2};
  t.has_intensity = true;
  for (std::size_t i = 0; i < n; ++i) {
    TilePoint p;
    switch (i % 3) {
      case 0: p = {u(rng), u(rng), noise(rng), 0}; break;
      case 1: p = {u(rng), 2.0f + noise(rng), h(rng), 0}; break;
      default: p = {18.0f + noise(rng), u(rng), h(rng), 0}; break;
    }
    p.intensity = static_cast<float>(intensity(rng));
    t.points.push_back(p);
  }
  return t;
}

void bench_tile(const char* name, const TileCloud& tile, int reps) {
  if (tile.points.empty()) return;
  const double n = static_cast<double>(tile.points.size());
  std::string blob = encode_tile(tile).value();
  TileCodecOptions ordered;
  ordered.preserve_order = true;
  const std::size_t ordered_bytes = encode_tile(tile, ordered).value().size();
  const std::size_t pcd = pcd_binary_compressed_bytes(tile);
  const double encode_s = median_cpu_seconds(reps, [&] { blob = encode_tile(tile).value(); });
  TileCloud out;
  const double decode_s = median_cpu_seconds(reps, [&] { (void)decode_tile_into(blob, out); });
  const double pcd_s = median_cpu_seconds(std::max(3, reps / 4), [&] { (void)pcd_binary_compressed_bytes(tile); });
  std::printf("tile %-26s %7.0f points\n", name, n);
  std::printf("  fleetmap codec     %7.2f B/point  (%zu B)  encode %7.3f ms  decode %7.3f ms (CPU)\n", blob.size() / n,
              blob.size(), encode_s * 1e3, decode_s * 1e3);
  std::printf("  codec, input order %7.2f B/point\n", ordered_bytes / n);
  std::printf("  PCD bin_compressed %7.2f B/point  (%zu B)  write  %7.3f ms (CPU) -> codec is %.2fx smaller\n", pcd / n,
              pcd, pcd_s * 1e3, static_cast<double>(pcd) / static_cast<double>(blob.size()));
  std::printf("  raw float xyzi     %7.2f B/point\n", 16.0);
}

void bench_real_cloud(const char* what, const std::string& path, const pcl::PointCloud<pcl::PointXYZI>& cloud,
                      int reps) {
  const auto tiles = cut_into_tiles(cloud, 20.0);
  if (tiles.empty()) {
    std::printf("(%s not readable: figures for it skipped)\n", path.c_str());
  } else {
    const TileCloud* densest = nullptr;
    std::size_t points = 0, codec_bytes = 0, pcd_bytes = 0;
    for (const auto& [key, t] : tiles) {
      if (densest == nullptr || t.points.size() > densest->points.size()) densest = &t;
      points += t.points.size();
      codec_bytes += encode_tile(t).value().size();
      pcd_bytes += pcd_binary_compressed_bytes(t);
    }
    std::printf("%s %s: %zu points in %zu tiles of 20 m\n", what, path.c_str(), points, tiles.size());
    std::printf("  all tiles: codec %.2f B/point, PCD binary_compressed %.2f B/point (ratio %.2fx)\n",
                static_cast<double>(codec_bytes) / static_cast<double>(points),
                static_cast<double>(pcd_bytes) / static_cast<double>(points),
                static_cast<double>(pcd_bytes) / static_cast<double>(codec_bytes));
    bench_tile((std::string("densest ") + what + " tile").c_str(), *densest, reps);
  }
}

void bench_codec(const Args& args) {
  std::printf("== codec (1 mm quantization, zstd level 3; medians of %d runs) ==\n", args.reps);
  bench_real_cloud("lidar scan", args.kitti, load_kitti_bin(args.kitti), args.reps);
  bench_real_cloud("voxel map", args.pcd, load_pcd(args.pcd), args.reps);
  bench_tile("synthetic 3 planes", synthetic_planes_tile(20000, 7), args.reps);
}

void bench_store(const Args& args) {
  std::printf("== SQLite store (WAL, synchronous=FULL) ==\n");
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("fleetmap_store_bench_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  {
    SqliteStoreOptions options;
    options.path = (dir / "bench.db").string();
    auto store = SqliteTileStore::open(options).value();
    MapInfo info;
    info.name = "bench";
    const MapId map = store->create_map(info).value().id;

    // Tiles of ~2000 points (a typical 20 m tile after 10 cm downsampling).
    const int side = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(args.tiles))));
    std::vector<CommitRequest> requests;
    for (int i = 0; i < args.tiles; ++i) {
      TileCloud t = synthetic_planes_tile(2000, static_cast<unsigned>(i));
      t.key = {i / side, i % side};
      CommitRequest r;
      r.key = t.key;
      r.blob = encode_tile(t).value();
      r.point_count = t.points.size();
      r.author = "bench";
      requests.push_back(std::move(r));
    }
    std::size_t total_bytes = 0;
    for (const auto& r : requests) total_bytes += r.blob.size();

    auto t0 = Clock::now();
    {
      auto batch = store->begin_batch(map).value();
      for (const auto& r : requests) (void)batch->commit(r).value();
      (void)batch->finish();
    }
    const double batch_s = seconds_since(t0);
    std::printf("batch commit  %d tiles (%.1f MB) in one transaction: %.0f tiles/s (%.2f s)\n", args.tiles,
                static_cast<double>(total_bytes) / 1e6, args.tiles / batch_s, batch_s);

    const int singles = std::min(200, args.tiles);
    std::vector<double> commit_s;
    for (int i = 0; i < singles; ++i) {
      CommitRequest r = requests[static_cast<std::size_t>(i)];
      r.based_on_version = 1;
      const auto c0 = Clock::now();
      (void)store->commit(map, r).value();
      commit_s.push_back(seconds_since(c0));
    }
    std::printf("single commits (fsync each): median %.3f ms, p99 %.3f ms -> %.0f commits/s\n",
                percentile(commit_s, 0.5) * 1e3, percentile(commit_s, 0.99) * 1e3, 1.0 / percentile(commit_s, 0.5));

    std::mt19937 rng(1);
    std::uniform_int_distribution<int> pick(0, args.tiles - 1);
    auto random_key = [&] {
      const int i = pick(rng);
      return TileKey{i / side, i % side};
    };
    std::vector<double> read_s, decode_s;
    TileCloud cloud;
    for (int i = 0; i < args.reads; ++i) {
      const TileKey key = random_key();
      const auto r0 = Clock::now();
      auto blob = store->read_head(map, key).value();
      read_s.push_back(seconds_since(r0));
      (void)decode_tile_into(blob.bytes, cloud);
      decode_s.push_back(seconds_since(r0));
    }
    std::printf("read_head, %d random tiles of %d: median %.1f us, p99 %.1f us\n", args.reads, args.tiles,
                percentile(read_s, 0.5) * 1e6, percentile(read_s, 0.99) * 1e6);
    std::printf("read_head + decode:                  median %.1f us, p99 %.1f us\n", percentile(decode_s, 0.5) * 1e6,
                percentile(decode_s, 0.99) * 1e6);
    std::vector<double> head_s;
    for (int i = 0; i < args.reads; ++i) {
      const TileKey key = random_key();
      const auto r0 = Clock::now();
      (void)store->head(map, key).value();
      head_s.push_back(seconds_since(r0));
    }
    std::printf("head (metadata only):                median %.1f us, p99 %.1f us\n", percentile(head_s, 0.5) * 1e6,
                percentile(head_s, 0.99) * 1e6);

    // Reader throughput with 1 and 2 threads: the pool lets them run in
    // parallel (scaling is bounded by free cores on a shared machine).
    auto reads_per_second = [&](int threads) {
      const auto r0 = Clock::now();
      std::vector<std::thread> readers;
      for (int th = 0; th < threads; ++th) {
        readers.emplace_back([&, th] {
          std::mt19937 local(static_cast<unsigned>(th + 10));
          std::uniform_int_distribution<int> p(0, args.tiles - 1);
          for (int i = 0; i < args.reads; ++i) {
            const int k = p(local);
            (void)store->read_head(map, TileKey{k / side, k % side}).value();
          }
        });
      }
      for (auto& r : readers) r.join();
      return threads * args.reads / seconds_since(r0);
    };
    const double one = reads_per_second(1);
    const double two = reads_per_second(2);
    std::printf("read_head throughput: 1 thread %.0f reads/s, 2 threads %.0f reads/s (x%.2f)\n", one, two, two / one);
  }
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = parse_args(argc, argv);
  bench_codec(args);
  bench_store(args);
  return 0;
}
