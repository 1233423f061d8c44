// import_bench: map import throughput, peak memory and tile read latency.
//
//   import_bench [--points N] [--dir DIR] [--memory-mb M] [--reads R] [--no-pcl]
//
// 1. Generates a synthetic city (ground, building facades, trees, poles and
//    parked cars on a block grid, ~20 points/m^2) as a binary PCD, streamed to
//    disk chunk by chunk: the generator never holds the cloud.
// 2. Runs, each in a forked child so that each peak RSS (ru_maxrss from
//    wait4) is its own:
//      read      PcdStreamReader alone: the I/O + parsing floor (baseline);
//      import    the full fleetmap import into a fresh SQLite map;
//      pcl       pcl::io::loadPCDFile of the same file (the usual way: whole
//                cloud in memory), for the memory comparison.
// 3. Reads R random tiles back from the store: read_head, and read + decode.
//
// The stated memory bound of an import: the partitioner budget (--memory-mb)
// + one read chunk (64 Ki points * 32 B = 2 MiB) + 8 tiles being encoded +
// SQLite's page cache, independent of the number of points.
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include "mapserver/map_importer.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "mapserver/pcd_writer.hpp"
#include "storage/open_store.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

struct Args {
  std::uint64_t points = 2'000'000;
  std::string dir;
  std::size_t memory_mb = 256;
  int reads = 2000;
  bool pcl = true;
};

// A city on a 60 m block grid (48 m buildings, 12 m streets), ~20 points/m^2.
class CityGenerator {
 public:
  CityGenerator(std::uint64_t points, unsigned seed)
      : side_m_(std::sqrt(static_cast<double>(points) / 20.0)), rng_(seed) {}
  double side_m() const { return side_m_; }

  SourcePoint next() {
    const double r = u_(rng_);
    SourcePoint p;
    const double half = side_m_ / 2;
    if (r < 0.45) {  // road and pavement, slightly rough
      p.x = (u_(rng_) - 0.5) * side_m_;
      p.y = (u_(rng_) - 0.5) * side_m_;
      p.z = 0.02 * n_(rng_);
      p.intensity = static_cast<float>(20 + static_cast<int>(u_(rng_) * 30));
    } else if (r < 0.85) {  // a facade of the block under a random point
      const double bx = std::floor(((u_(rng_) - 0.5) * side_m_ + half) / 60.0) * 60.0 - half;
      const double by = std::floor(((u_(rng_) - 0.5) * side_m_ + half) / 60.0) * 60.0 - half;
      const double height = 8.0 + std::fmod(std::abs(bx * 13.0 + by * 7.0), 30.0);
      const double along = u_(rng_) * 48.0;
      switch (static_cast<int>(u_(rng_) * 4)) {
        case 0: p.x = bx + 6 + along; p.y = by + 6; break;
        case 1: p.x = bx + 6 + along; p.y = by + 54; break;
        case 2: p.x = bx + 6; p.y = by + 6 + along; break;
        default: p.x = bx + 54; p.y = by + 6 + along; break;
      }
      p.z = u_(rng_) * height;
      p.intensity = static_cast<float>(60 + static_cast<int>(u_(rng_) * 80));
    } else if (r < 0.95) {  // trees along the streets: blobs of leaves
      const double tx = std::round((u_(rng_) - 0.5) * side_m_ / 10.0) * 10.0;
      const double ty = std::floor(((u_(rng_) - 0.5) * side_m_ + half) / 60.0) * 60.0 - half + 3.0;
      p.x = tx + 1.5 * n_(rng_);
      p.y = ty + 1.5 * n_(rng_);
      p.z = 4.0 + 1.2 * n_(rng_);
      p.intensity = static_cast<float>(30 + static_cast<int>(u_(rng_) * 40));
    } else {  // poles and parked cars
      const double cx = std::round((u_(rng_) - 0.5) * side_m_ / 7.0) * 7.0;
      const double cy = std::floor(((u_(rng_) - 0.5) * side_m_ + half) / 60.0) * 60.0 - half + 1.0;
      p.x = cx + 4.0 * u_(rng_);
      p.y = cy + 1.8 * u_(rng_);
      p.z = 1.5 * u_(rng_);
      p.intensity = static_cast<float>(150 + static_cast<int>(u_(rng_) * 100));
    }
    return p;
  }

 private:
  double side_m_;
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> u_{0.0, 1.0};
  std::normal_distribution<double> n_{0.0, 1.0};
};

Status generate(const std::string& path, std::uint64_t points, double& side_m) {
  CityGenerator city(points, 42);
  side_m = city.side_m();
  PcdWriterSettings ws;
  ws.comments.push_back("synthetic city for import_bench");
  FLEETMAP_ASSIGN_OR_RETURN(auto writer, PcdWriter::create(path, ws));
  std::vector<SourcePoint> chunk(1 << 16);
  for (std::uint64_t done = 0; done < points;) {
    const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(chunk.size(), points - done));
    for (std::size_t i = 0; i < n; ++i) chunk[i] = city.next();
    FLEETMAP_RETURN_IF_ERROR(writer->write(chunk.data(), n));
    done += n;
  }
  return writer->finish();
}

// What a child reports back through its pipe.
struct ChildResult {
  int ok = 0;
  double seconds = 0;
  std::uint64_t points = 0, tiles = 0, blob_bytes = 0, runs = 0, spilled_bytes = 0;
  char error[256] = {0};
};

// Runs `work` in a child; returns its result and peak RSS in KiB.
struct ChildUsage {
  long max_rss_kib = 0;
  double cpu_s = 0;  // user + system: what the work cost, whatever else loads the machine
};

template <typename F>
ChildResult in_child(F work, ChildUsage& usage) {
  int fds[2];
  if (::pipe(fds) != 0) std::abort();
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(fds[0]);
    ChildResult r = work();
    if (::write(fds[1], &r, sizeof r) != static_cast<ssize_t>(sizeof r)) _exit(2);
    _exit(0);
  }
  ::close(fds[1]);
  ChildResult r;
  if (::read(fds[0], &r, sizeof r) != static_cast<ssize_t>(sizeof r)) {
    std::snprintf(r.error, sizeof r.error, "child died");
  }
  ::close(fds[0]);
  int status = 0;
  struct rusage ru {};
  ::wait4(pid, &status, 0, &ru);
  usage.max_rss_kib = ru.ru_maxrss;
  usage.cpu_s = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
                1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
  return r;
}

ChildResult failed(const Status& s) {
  ChildResult r;
  std::snprintf(r.error, sizeof r.error, "%s", s.to_string().c_str());
  return r;
}

double load_average() {
  double l[1] = {0};
  return ::getloadavg(l, 1) == 1 ? l[0] : 0.0;
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

int run(const Args& a) {
  const std::string dir = a.dir.empty() ? (std::filesystem::temp_directory_path() / "fleetmap_import_bench").string()
                                        : a.dir;
  std::filesystem::create_directories(dir);
  const std::string pcd = dir + "/city.pcd", db = dir + "/city.db";
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(db + suffix);

  double side_m = 0;
  auto t = Clock::now();
  if (Status s = generate(pcd, a.points, side_m); !s.ok()) {
    std::fprintf(stderr, "import_bench: %s\n", s.to_string().c_str());
    return 1;
  }
  const double gen_s = since(t);
  const auto pcd_bytes = std::filesystem::file_size(pcd);
  std::printf("import_bench: %llu points, synthetic city %.0f x %.0f m, binary PCD %.1f MB (generated in %.1f s)\n",
              static_cast<unsigned long long>(a.points), side_m, side_m, static_cast<double>(pcd_bytes) / 1e6, gen_s);

  ChildUsage use_read, use_import, use_pcl;
  const ChildResult read_only = in_child([&] {
    ChildResult r;
    const auto t0 = Clock::now();
    auto reader = PcdStreamReader::open(pcd);
    if (!reader.ok()) return failed(reader.status());
    std::vector<SourcePoint> chunk(1 << 16);
    double checksum = 0;
    for (;;) {
      auto n = (*reader)->read(chunk.data(), chunk.size());
      if (!n.ok()) return failed(n.status());
      if (*n == 0) break;
      for (std::size_t i = 0; i < *n; ++i) checksum += chunk[i].z;
      r.points += *n;
    }
    r.seconds = since(t0);
    r.ok = checksum != 0.5;  // keeps the loop from being optimised away
    return r;
  }, use_read);

  const ChildResult imp = in_child([&] {
    ChildResult r;
    const auto t0 = Clock::now();
    auto store = open_store(db);
    if (!store.ok()) return failed(store.status());
    auto reader = PcdStreamReader::open(pcd);
    if (!reader.ok()) return failed(reader.status());
    ImportSettings s;
    s.map_name = "city";
    s.origin = GeoOrigin{48.1372, 11.5756, 520.0};
    s.partition.memory_budget_bytes = a.memory_mb << 20;
    s.partition.temp_dir = dir;
    auto report = import_points(**store, **reader, s);
    if (!report.ok()) return failed(report.status());
    r.seconds = since(t0);
    r.ok = 1;
    r.points = report->points_stored;
    r.tiles = report->tiles_created;
    r.blob_bytes = report->blob_bytes;
    r.runs = report->partition.runs_spilled;
    r.spilled_bytes = report->partition.bytes_spilled;
    return r;
  }, use_import);

  ChildResult pcl_r;
  if (a.pcl) {
    pcl_r = in_child([&] {
      ChildResult r;
      const auto t0 = Clock::now();
      pcl::PointCloud<pcl::PointXYZI> cloud;
      if (pcl::io::loadPCDFile(pcd, cloud) != 0) return failed(Internal("PCL could not load"));
      r.seconds = since(t0);
      r.points = cloud.size();
      r.ok = 1;
      return r;
    }, use_pcl);
  }

  for (const ChildResult* r : {&read_only, &imp}) {
    if (!r->ok) {
      std::fprintf(stderr, "import_bench: failed: %s\n", r->error);
      return 1;
    }
  }
  const double n = static_cast<double>(a.points);
  auto line = [&](const char* what, const ChildResult& r, const ChildUsage& u, const char* note) {
    std::printf("  %-30s %7.2f Mpts/s  wall %6.2f s  cpu %6.2f s  peak RSS %7.1f MiB  %s\n", what,
                n / r.seconds * 1e-6, r.seconds, u.cpu_s, static_cast<double>(u.max_rss_kib) / 1024.0, note);
  };
  line("read only (PcdStreamReader)", read_only, use_read, "(baseline: I/O + parsing)");
  const std::string budget_note = "(partitioner budget " + std::to_string(a.memory_mb) + " MiB)";
  line("fleetmap import", imp, use_import, budget_note.c_str());
  if (a.pcl && pcl_r.ok) line("PCL loadPCDFile (no tiling)", pcl_r, use_pcl, "(whole cloud in memory)");
  std::printf("  import / read-only: wall %.1fx, cpu %.1fx; load average now %.1f on %ld cores\n",
              imp.seconds / read_only.seconds, use_import.cpu_s / std::max(use_read.cpu_s, 1e-9), load_average(),
              ::sysconf(_SC_NPROCESSORS_ONLN));
  std::printf("  tiles %llu, blob bytes %llu (%.2f B/point vs 16 B/point in the PCD), spill runs %llu (%.1f MB)\n",
              static_cast<unsigned long long>(imp.tiles), static_cast<unsigned long long>(imp.blob_bytes),
              static_cast<double>(imp.blob_bytes) / n, static_cast<unsigned long long>(imp.runs),
              static_cast<double>(imp.spilled_bytes) / 1e6);
  std::printf("  database %.1f MB\n", static_cast<double>(std::filesystem::file_size(db)) / 1e6);

  // Tile read latency from the store, random tiles, warm page cache.
  auto store = open_store(db);
  if (!store.ok()) return std::fprintf(stderr, "import_bench: %s\n", store.status().to_string().c_str()), 1;
  const MapInfo map = (*store)->map_info("city").value();
  const auto heads = (*store)->list_heads(map.id, std::nullopt).value();
  std::mt19937 rng(1);
  std::vector<double> read_ms, decode_ms;
  std::uint64_t points_read = 0;
  for (int i = 0; i < a.reads && !heads.empty(); ++i) {
    const TileKey key = heads[rng() % heads.size()].key;
    const auto t0 = Clock::now();
    auto blob = (*store)->read_head(map.id, key);
    const double t_read = since(t0);
    if (!blob.ok()) return std::fprintf(stderr, "import_bench: %s\n", blob.status().to_string().c_str()), 1;
    auto cloud = decode_tile(blob->bytes);
    const double t_all = since(t0);
    if (!cloud.ok()) return std::fprintf(stderr, "import_bench: %s\n", cloud.status().to_string().c_str()), 1;
    points_read += cloud->points.size();
    read_ms.push_back(t_read * 1e3);
    decode_ms.push_back(t_all * 1e3);
  }
  std::printf("  tile read latency (%d random tiles, %.0f points each on average):\n", a.reads,
              static_cast<double>(points_read) / std::max(1, a.reads));
  std::printf("    read_head           median %.3f ms  p95 %.3f ms\n", percentile(read_ms, 0.5),
              percentile(read_ms, 0.95));
  std::printf("    read_head + decode  median %.3f ms  p95 %.3f ms\n", percentile(decode_ms, 0.5),
              percentile(decode_ms, 0.95));
  std::printf("  memory bound of an import: budget %zu MiB + 2 MiB read chunk + 8 tiles in flight + SQLite cache,\n"
              "  independent of the point count (measured peak above)\n",
              a.memory_mb);
  std::filesystem::remove(pcd);
  return 0;
}

}  // namespace
}  // namespace fleetmap

int main(int argc, char** argv) {
  fleetmap::Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "import_bench: %s needs a value\n", arg.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (arg == "--points") a.points = std::strtoull(value().c_str(), nullptr, 10);
    else if (arg == "--dir") a.dir = value();
    else if (arg == "--memory-mb") a.memory_mb = std::strtoull(value().c_str(), nullptr, 10);
    else if (arg == "--reads") a.reads = std::atoi(value().c_str());
    else if (arg == "--no-pcl") a.pcl = false;
    else {
      std::printf("usage: import_bench [--points N (default 2000000; use 20000000 for the issue's figure)]\n"
                  "                    [--dir DIR] [--memory-mb M (default 256)] [--reads R] [--no-pcl]\n");
      return arg == "--help" || arg == "-h" ? 0 : 2;
    }
  }
  if (a.points == 0 || a.memory_mb == 0) {
    std::fprintf(stderr, "import_bench: --points and --memory-mb must be positive\n");
    return 2;
  }
  return fleetmap::run(a);
}
