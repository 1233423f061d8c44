// fleetmap_bench_ndt: fleetmap's NDT against PCL's NormalDistributionsTransform
// on the same scans and map, in one run. Not a timed test: it prints medians
// and ratios measured side by side.
//
//   fleetmap_bench_ndt [--quick] [--basin-only] [--levels 2.5,1] [--neighbours 7] [--data DIR]
//
// Data: (1) the real room pair of PCL's NDT tutorial (scan2 onto scan1);
// (2) simulated urban scans: a street of box buildings, parked cars, poles
// and ground, swept by a 16-beam lidar (ray cast here), the map sampled
// from the same surfaces. Both matchers get the same downsampled source,
// the same resolution and the same initial guesses. PCL is configured so it
// converges (transformation epsilon 1e-3 instead of the tutorial's 0.01,
// which stops after one iteration far from the answer; up to 100
// iterations). PCL's NDT is single-threaded; fleetmap is measured with one
// thread (like for like) and with two.
//
// Also the convergence basin: 20 random starts within +-1.5 m (x, y) and
// +-15 deg of yaw around the truth; a start converges when it ends within
// 10 cm and 0.5 deg.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <time.h>

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/ndt.h>
#include <tbb/parallel_for.h>

#include "localizer/ndt_matcher.hpp"
#include "localizer/ndt_target.hpp"
#include "localizer/voxel_downsample.hpp"
#include "mapserver/pcd_stream_reader.hpp"

namespace {

using fleetmap::NdtMatcher;
using fleetmap::NdtMatcherSettings;
using fleetmap::NdtResult;
using fleetmap::NdtTarget;
using fleetmap::NdtVoxelSettings;
using Clock = std::chrono::steady_clock;

// ---------------------------------------------------------------- scene --

struct Box {
  Eigen::Vector3d lo, hi;
};
struct Pole {
  double x, y, radius, height;
};

// A straight street along x: ground z = 0, building blocks on both sides
// with gaps and setbacks, parked cars, poles. Deterministic for a seed.
struct StreetScene {
  std::vector<Box> boxes;
  std::vector<Pole> poles;
  double length_m = 200.0;

  static StreetScene make(unsigned seed) {
    StreetScene s;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int side = -1; side <= 1; side += 2) {
      for (double x = -10.0; x < s.length_m + 10.0;) {
        const double w = 8.0 + 20.0 * u(rng);
        const double setback = 9.0 + 3.0 * u(rng);
        const double depth = 8.0 + 8.0 * u(rng);
        const double height = 5.0 + 15.0 * u(rng);
        const double y0 = side * setback, y1 = side * (setback + depth);
        s.boxes.push_back({{x, std::min(y0, y1), 0.0}, {x + w, std::max(y0, y1), height}});
        x += w + (u(rng) < 0.3 ? 3.0 + 5.0 * u(rng) : 0.5);  // alleys now and then
      }
      for (double x = 5.0; x < s.length_m; x += 12.0 + 10.0 * u(rng)) {  // parked cars
        const double y = side * (4.2 + 0.4 * u(rng));
        s.boxes.push_back({{x, y - 0.9, 0.2}, {x + 4.3, y + 0.9, 1.5}});
      }
      for (double x = 3.0; x < s.length_m; x += 15.0) s.poles.push_back({x + 2.0 * u(rng), side * 6.5, 0.15, 6.0});
    }
    return s;
  }

  // Nearest hit of origin + t * dir (unit), t in (0, max_t]; false for none.
  bool cast(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_t, double* t_hit) const {
    double best = max_t;
    bool hit = false;
    if (d.z() < -1e-9) {  // ground
      const double t = -o.z() / d.z();
      if (t > 0.0 && t < best) best = t, hit = true;
    }
    for (const Box& b : boxes) {  // slab test
      double t0 = 0.0, t1 = best;
      bool miss = false;
      for (int a = 0; a < 3 && !miss; ++a) {
        if (std::abs(d(a)) < 1e-12) {
          miss = o(a) < b.lo(a) || o(a) > b.hi(a);
          continue;
        }
        double ta = (b.lo(a) - o(a)) / d(a), tb = (b.hi(a) - o(a)) / d(a);
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        miss = t0 > t1;
      }
      if (!miss && t0 > 1e-6 && t0 < best) best = t0, hit = true;
    }
    for (const Pole& p : poles) {  // vertical cylinder, side only
      const double ox = o.x() - p.x, oy = o.y() - p.y;
      const double A = d.x() * d.x() + d.y() * d.y();
      if (A < 1e-12) continue;
      const double B = 2.0 * (ox * d.x() + oy * d.y()), C = ox * ox + oy * oy - p.radius * p.radius;
      const double disc = B * B - 4.0 * A * C;
      if (disc < 0.0) continue;
      const double t = (-B - std::sqrt(disc)) / (2.0 * A);
      const double z = o.z() + t * d.z();
      if (t > 1e-6 && t < best && z >= 0.0 && z <= p.height) best = t, hit = true;
    }
    *t_hit = best;
    return hit;
  }

  // The survey map: the surfaces sampled every ~spacing (jittered), as a
  // mobile-mapping run would see them (ground only near the street).
  std::vector<Eigen::Vector3d> sample_map(double spacing_m, unsigned seed) const {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> jitter(-0.5 * spacing_m, 0.5 * spacing_m);
    std::normal_distribution<double> noise(0.0, 0.01);
    std::vector<Eigen::Vector3d> out;
    auto face = [&](int axis, double value, double a0, double a1, double b0, double b1) {
      const int ia = (axis + 1) % 3, ib = (axis + 2) % 3;
      for (double a = a0; a < a1; a += spacing_m) {
        for (double b = b0; b < b1; b += spacing_m) {
          Eigen::Vector3d p;
          p(axis) = value + noise(rng);
          p(ia) = std::clamp(a + 0.5 * spacing_m + jitter(rng), a0, a1);
          p(ib) = std::clamp(b + 0.5 * spacing_m + jitter(rng), b0, b1);
          out.push_back(p);
        }
      }
    };
    face(2, 0.0, -20.0, length_m + 20.0, -14.0, 14.0);  // ground: axes x (a), y (b)
    for (const Box& b : boxes) {
      face(0, b.lo.x(), b.lo.y(), b.hi.y(), b.lo.z(), b.hi.z());  // axes y, z
      face(0, b.hi.x(), b.lo.y(), b.hi.y(), b.lo.z(), b.hi.z());
      face(1, b.lo.y(), b.lo.z(), b.hi.z(), b.lo.x(), b.hi.x());  // axes z, x
      face(1, b.hi.y(), b.lo.z(), b.hi.z(), b.lo.x(), b.hi.x());
      face(2, b.hi.z(), b.lo.x(), b.hi.x(), b.lo.y(), b.hi.y());
    }
    for (const Pole& p : poles) {
      const int around = std::max(8, static_cast<int>(2.0 * M_PI * p.radius / spacing_m));
      for (int k = 0; k < around; ++k) {
        const double a = 2.0 * M_PI * k / around;
        for (double z = 0.0; z < p.height; z += spacing_m) {
          out.emplace_back(p.x + p.radius * std::cos(a), p.y + p.radius * std::sin(a), z);
        }
      }
    }
    return out;
  }

  // One 16-beam sweep (+-15 deg, 2 deg apart; 0.2 deg azimuth; 100 m;
  // 1 cm range noise) from a lidar at T_map_lidar, in the lidar frame.
  std::vector<Eigen::Vector3f> sweep(const Eigen::Isometry3d& T_map_lidar, unsigned seed) const {
    constexpr int kRings = 16, kColumns = 1800;
    std::vector<Eigen::Vector3f> out(static_cast<std::size_t>(kRings * kColumns),
                                     Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN()));
    tbb::parallel_for(0, kColumns, [&](int c) {
      std::mt19937 rng(seed * 7919u + static_cast<unsigned>(c));
      std::normal_distribution<double> noise(0.0, 0.01);
      const double az = 2.0 * M_PI * c / kColumns;
      for (int ring = 0; ring < kRings; ++ring) {
        const double el = (-15.0 + 2.0 * ring) * M_PI / 180.0;
        const Eigen::Vector3d d_lidar(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
        double t = 0.0;
        if (cast(T_map_lidar.translation(), T_map_lidar.linear() * d_lidar, 100.0, &t)) {
          out[static_cast<std::size_t>(c * kRings + ring)] = ((t + noise(rng)) * d_lidar).cast<float>();
        }
      }
    });
    // Misses stay NaN (as a driver reports them); the matcher skips them.
    return out;
  }
};

// --------------------------------------------------------------- helpers --

Eigen::Isometry3d pose_xyz_yaw(double x, double y, double z, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}
double translation_error_m(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}
double rotation_error_deg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle() * 180.0 / M_PI;
}
double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// CPU seconds of the whole process (all threads): on a shared, loaded
// machine wall time measures the neighbours, CPU time measures the work.
double process_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

pcl::PointCloud<pcl::PointXYZ>::Ptr to_pcl(const std::vector<Eigen::Vector3f>& points) {
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (const auto& p : points) {
    if (p.allFinite()) cloud->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  }
  return cloud;
}
pcl::PointCloud<pcl::PointXYZ>::Ptr to_pcl(const std::vector<Eigen::Vector3d>& points) {
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  for (const auto& p : points) {
    cloud->push_back(pcl::PointXYZ(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())));
  }
  return cloud;
}

std::vector<Eigen::Vector3d> load_pcd(const std::string& path) {
  std::vector<Eigen::Vector3d> out;
  auto reader = fleetmap::PcdStreamReader::open(path);
  if (!reader.ok()) {
    std::fprintf(stderr, "cannot read %s: %s\n", path.c_str(), reader.status().to_string().c_str());
    return out;
  }
  std::vector<fleetmap::SourcePoint> chunk(1 << 16);
  while (true) {
    auto n = (*reader)->read(chunk.data(), chunk.size());
    if (!n.ok() || *n == 0) break;
    for (std::size_t i = 0; i < *n; ++i) {
      const Eigen::Vector3d p(chunk[i].x, chunk[i].y, chunk[i].z);
      if (p.allFinite()) out.push_back(p);
    }
  }
  return out;
}

// One alignment's outcome, for either matcher.
struct Run {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  double time_s = 0.0;  // wall
  double cpu_s = 0.0;   // process CPU (all threads)
  int iterations = 0;
  bool converged = false;
  const char* termination = "";
};

// PCL's NDT with the target set once (its voxel grid and kd-tree are built
// outside the timed region, like our target).
class PclNdt {
 public:
  PclNdt(const std::vector<Eigen::Vector3d>& map, double resolution_m, double epsilon) {
    ndt_.setResolution(static_cast<float>(resolution_m));
    ndt_.setStepSize(0.1);                  // the tutorial's More-Thuente step
    ndt_.setTransformationEpsilon(epsilon);  // 0.01 stops far from the answer
    ndt_.setMaximumIterations(100);
    ndt_.setOulierRatio(0.55);  // (sic: PCL 1.13 spelling)
    ndt_.setInputTarget(to_pcl(map));
  }
  Run align(const std::vector<Eigen::Vector3f>& source, const Eigen::Isometry3d& guess) {
    Run run;
    auto cloud = to_pcl(source);
    pcl::PointCloud<pcl::PointXYZ> aligned;
    const auto t0 = Clock::now();
    const double c0 = process_cpu_s();
    ndt_.setInputSource(cloud);
    ndt_.align(aligned, guess.matrix().cast<float>());
    run.cpu_s = process_cpu_s() - c0;
    run.time_s = seconds_since(t0);
    run.T.matrix() = ndt_.getFinalTransformation().cast<double>();
    run.T.linear() = Eigen::Quaterniond(run.T.linear()).normalized().toRotationMatrix();
    run.iterations = ndt_.getFinalNumIteration();
    run.converged = ndt_.hasConverged();
    return run;
  }

 private:
  pcl::NormalDistributionsTransform<pcl::PointXYZ, pcl::PointXYZ> ndt_;
};

// fleetmap's NDT: one target per level (coarse to fine).
class OurNdt {
 public:
  OurNdt(const std::vector<Eigen::Vector3d>& map, const std::vector<double>& resolutions, int threads,
         int neighbours = 7) {
    for (double r : resolutions) {
      NdtVoxelSettings voxel;
      voxel.resolution_m = r;
      auto level = NdtTarget::from_points(map, voxel, Eigen::Vector3d::Zero());
      if (!level.ok()) {
        std::fprintf(stderr, "target: %s\n", level.status().to_string().c_str());
        std::exit(1);
      }
      levels_.push_back(*level);
      pointers_.push_back(levels_.back().get());
    }
    NdtMatcherSettings settings;
    settings.num_threads = threads;
    settings.max_iterations = 50;
    settings.neighbours = static_cast<fleetmap::NdtNeighbours>(neighbours);
    matcher_ = NdtMatcher::create(settings).value();
  }
  Run align(const std::vector<Eigen::Vector3f>& source, const Eigen::Isometry3d& guess) {
    Run run;
    const auto t0 = Clock::now();
    const double c0 = process_cpu_s();
    auto result = matcher_->align(pointers_, source, guess);
    run.cpu_s = process_cpu_s() - c0;
    run.time_s = seconds_since(t0);
    if (!result.ok()) return run;
    run.T = result->T_target_source;
    run.iterations = result->iterations;
    run.converged = result->converged;
    run.termination = fleetmap::ndt_termination_name(result->termination);
    return run;
  }

 private:
  std::vector<std::shared_ptr<const NdtTarget>> levels_;
  std::vector<const NdtTarget*> pointers_;
  std::unique_ptr<NdtMatcher> matcher_;
};

struct Summary {
  std::vector<double> time_ms, cpu_ms, iterations, err_m, err_deg;
  int converged = 0;
  void add(const Run& r, const Eigen::Isometry3d& truth) {
    time_ms.push_back(1e3 * r.time_s);
    cpu_ms.push_back(1e3 * r.cpu_s);
    iterations.push_back(r.iterations);
    err_m.push_back(translation_error_m(r.T, truth));
    err_deg.push_back(rotation_error_deg(r.T, truth));
    converged += r.converged;
  }
  void print(const char* name) const {
    std::printf("  %-30s median wall %8.2f ms  cpu %8.2f ms/scan  iterations %5.1f  error %.4f m / %.4f deg (max %.4f m)"
                "  converged %d/%zu\n",
                name, median(time_ms), median(cpu_ms), median(iterations), median(err_m), median(err_deg),
                err_m.empty() ? 0.0 : *std::max_element(err_m.begin(), err_m.end()), converged, time_ms.size());
  }
};

void print_ratio(const Summary& pcl, const Summary& ours, const char* name) {
  std::printf("  speed-up %-26s wall %6.1fx   cpu %6.1fx  (PCL median / fleetmap median)\n", name,
              median(pcl.time_ms) / median(ours.time_ms), median(pcl.cpu_ms) / median(ours.cpu_ms));
}

// ------------------------------------------------------------ scenarios --

// The coarse-to-fine levels of the "fleetmap pyramid" runs (--levels).
std::vector<double> g_levels = {5.0, 2.5, 1.0};
int g_pyramid_neighbours = 7;  // --neighbours: the finest level of the pyramid runs (coarse levels use 27)
bool g_basin_only = false;  // --basin-only: skip the timing runs and PCL (quick tuning of --levels)
std::string levels_name() {
  std::string name = "fleetmap ";
  for (std::size_t i = 0; i < g_levels.size(); ++i) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%s%g", i ? "->" : "", g_levels[i]);
    name += buf;
  }
  return name + " m/" + std::to_string(g_pyramid_neighbours) + "nb, 2 thr";
}

void bench_room(const std::string& data_dir, int repeats) {
  const std::string dir = data_dir + "/pcl_ndt_tutorial/";
  const auto target = load_pcd(dir + "room_scan1.pcd");
  const auto source_full = load_pcd(dir + "room_scan2.pcd");
  if (target.empty() || source_full.empty()) {
    std::printf("room pair: skipped (no data in %s)\n", dir.c_str());
    return;
  }
  std::vector<Eigen::Vector3f> source_f;
  for (const auto& p : source_full) source_f.push_back(p.cast<float>());
  const auto source = *fleetmap::voxel_downsample(source_f, 0.2);
  std::printf("\n== real room pair (PCL NDT tutorial): scan2 (%zu pts, %zu after 0.2 m voxel grid) onto scan1 (%zu pts), "
              "resolution 1.0 m\n",
              source_full.size(), source.size(), target.size());
  // The tutorial's initial guess.
  const Eigen::Isometry3d guess = pose_xyz_yaw(1.79387, 0.720047, 0.0, 0.6931);

  PclNdt pcl_ndt(target, 1.0, 1e-3), pcl_tight(target, 1.0, 1e-5);
  // Reference: PCL run to a tight epsilon (the README's reference transform).
  pcl::NormalDistributionsTransform<pcl::PointXYZ, pcl::PointXYZ> tight;
  tight.setResolution(1.0f);
  tight.setStepSize(0.1);
  tight.setTransformationEpsilon(1e-6);
  tight.setMaximumIterations(300);
  tight.setInputTarget(to_pcl(target));
  tight.setInputSource(to_pcl(source));
  pcl::PointCloud<pcl::PointXYZ> unused;
  tight.align(unused, guess.matrix().cast<float>());
  Eigen::Isometry3d reference;
  reference.matrix() = tight.getFinalTransformation().cast<double>();
  std::printf("  reference (PCL, epsilon 1e-6): t = (%.4f, %.4f, %.4f) yaw %.4f deg, %d iterations\n",
              reference.translation().x(), reference.translation().y(), reference.translation().z(),
              std::atan2(reference(1, 0), reference(0, 0)) * 180.0 / M_PI, tight.getFinalNumIteration());

  OurNdt ours1(target, {1.0}, 1), ours2(target, {1.0}, 2), pyramid(target, g_levels, 2, g_pyramid_neighbours);
  Summary s_pcl, s_pcl_tight, s_ours1, s_ours2, s_pyr;
  for (int r = 0; r < repeats; ++r) {
    s_pcl.add(pcl_ndt.align(source, guess), reference);
    s_pcl_tight.add(pcl_tight.align(source, guess), reference);
    s_ours1.add(ours1.align(source, guess), reference);
    s_ours2.add(ours2.align(source, guess), reference);
    s_pyr.add(pyramid.align(source, guess), reference);
  }
  std::printf("  (errors against the PCL reference: the two cost functions differ slightly, so a few mm is model, not error)\n");
  s_pcl.print("PCL NDT eps 1e-3 (1 thread)");
  s_pcl_tight.print("PCL NDT eps 1e-5 (1 thread)");
  s_ours1.print("fleetmap NDT, 1 thread");
  s_ours2.print("fleetmap NDT, 2 threads");
  s_pyr.print(levels_name().c_str());
  print_ratio(s_pcl, s_ours1, "1 thr vs PCL eps 1e-3");
  print_ratio(s_pcl_tight, s_ours1, "1 thr vs PCL eps 1e-5");
  print_ratio(s_pcl_tight, s_ours2, "2 thr vs PCL eps 1e-5");
}

void bench_street(int num_scans, bool with_pcl_basin) {
  const StreetScene scene = StreetScene::make(42);
  const auto t_map = Clock::now();
  const auto map = scene.sample_map(0.1, 43);
  std::printf("\n== simulated street: %zu boxes, %zu poles; map %zu points sampled at 0.1 m (%.1f s)\n", scene.boxes.size(),
              scene.poles.size(), map.size(), seconds_since(t_map));

  std::mt19937 rng(44);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Isometry3d> truths;
  std::vector<std::vector<Eigen::Vector3f>> scans;
  std::size_t raw_points = 0;
  for (int i = 0; i < num_scans; ++i) {
    const double x = 20.0 + 160.0 * (i + 0.5) / num_scans;
    const Eigen::Isometry3d T = pose_xyz_yaw(x, 1.5 * u(rng), 1.8, 0.1 * u(rng));
    const auto sweep = scene.sweep(T, 100u + static_cast<unsigned>(i));
    raw_points += sweep.size();
    truths.push_back(T);
    scans.push_back(*fleetmap::voxel_downsample(sweep, 0.5));
  }
  std::size_t down_points = 0;
  for (const auto& s : scans) down_points += s.size();
  std::printf("  %d scans of 16 x 1800 rays (%zu incl. misses), %zu points/scan after 0.5 m voxel grid\n", num_scans,
              raw_points / static_cast<std::size_t>(num_scans), down_points / static_cast<std::size_t>(num_scans));

  const auto t_targets = Clock::now();
  PclNdt pcl_ndt(map, 1.0, 1e-3);
  const double pcl_build_s = seconds_since(t_targets);
  PclNdt pcl_tight(map, 1.0, 1e-5);
  const auto t_ours = Clock::now();
  OurNdt ours1(map, {1.0}, 1);
  const double our_build_s = seconds_since(t_ours);
  OurNdt ours2(map, {1.0}, 2), pyramid(map, g_levels, 2, g_pyramid_neighbours);
  std::printf("  target build (not in the per-scan times): PCL %.0f ms, fleetmap %.0f ms\n", 1e3 * pcl_build_s,
              1e3 * our_build_s);

  // Tracking-sized initial errors: up to 0.5 m and 3 deg, as after an IMU prediction.
  Summary s_pcl, s_pcl_tight, s_ours1, s_ours2, s_pyr;
  for (int i = 0; i < (g_basin_only ? 0 : num_scans); ++i) {
    // Perturbations act in the sensor frame (right-multiplied): a yaw error
    // turns the scan about the sensor, not about the distant map origin.
    const Eigen::Isometry3d guess =
        truths[i] * pose_xyz_yaw(0.5 * u(rng), 0.5 * u(rng), 0.1 * u(rng), 3.0 * M_PI / 180.0 * u(rng));
    s_pcl.add(pcl_ndt.align(scans[i], guess), truths[i]);
    s_pcl_tight.add(pcl_tight.align(scans[i], guess), truths[i]);
    s_ours1.add(ours1.align(scans[i], guess), truths[i]);
    s_ours2.add(ours2.align(scans[i], guess), truths[i]);
    s_pyr.add(pyramid.align(scans[i], guess), truths[i]);
  }
  if (!g_basin_only) {
  std::printf("  errors against the simulation's ground truth; start within 0.5 m / 3 deg:\n");
  s_pcl.print("PCL NDT eps 1e-3 (1 thread)");
  s_pcl_tight.print("PCL NDT eps 1e-5 (1 thread)");
  s_ours1.print("fleetmap NDT, 1 thread");
  s_ours2.print("fleetmap NDT, 2 threads");
  s_pyr.print(levels_name().c_str());
  print_ratio(s_pcl, s_ours1, "1 thr vs PCL eps 1e-3");
  print_ratio(s_pcl_tight, s_ours1, "1 thr vs PCL eps 1e-5");
  print_ratio(s_pcl_tight, s_ours2, "2 thr vs PCL eps 1e-5");
  }
  with_pcl_basin = with_pcl_basin && !g_basin_only;

  // Convergence basin: 20 starts within +-1.5 m and +-15 deg yaw.
  const int kStarts = 20;
  const double kTolM = 0.10, kTolDeg = 0.5;
  std::printf("  basin: %d random starts within +-1.5 m (x, y) and +-15 deg yaw, success = within %.2f m / %.1f deg\n",
              kStarts, kTolM, kTolDeg);
  std::mt19937 basin_rng(45);
  std::uniform_real_distribution<double> ub(-1.0, 1.0);
  int ok_pyr = 0, ok_single = 0, ok_pcl = 0;
  std::vector<double> t_pyr, t_pcl;
  double worst_pyr_m = 0.0;
  for (int k = 0; k < kStarts; ++k) {
    const int scan = k % num_scans;
    const Eigen::Isometry3d guess =
        truths[static_cast<std::size_t>(scan)] *
        pose_xyz_yaw(1.5 * ub(basin_rng), 1.5 * ub(basin_rng), 0.0, 15.0 * M_PI / 180.0 * ub(basin_rng));
    auto good = [&](const Run& r) {
      return translation_error_m(r.T, truths[static_cast<std::size_t>(scan)]) < kTolM &&
             rotation_error_deg(r.T, truths[static_cast<std::size_t>(scan)]) < kTolDeg;
    };
    const Run rp = pyramid.align(scans[static_cast<std::size_t>(scan)], guess);
    ok_pyr += good(rp);
    if (!good(rp)) {
      const Eigen::Isometry3d off = truths[static_cast<std::size_t>(scan)].inverse() * guess;
      std::printf("    start %2d (scan %d, offset %.2f %.2f m, %.1f deg) missed: error %.3f m / %.2f deg (%s)\n", k, scan,
                  off.translation().x(), off.translation().y(), std::atan2(off(1, 0), off(0, 0)) * 180.0 / M_PI,
                  translation_error_m(rp.T, truths[static_cast<std::size_t>(scan)]),
                  rotation_error_deg(rp.T, truths[static_cast<std::size_t>(scan)]), rp.termination);
    }
    t_pyr.push_back(1e3 * rp.time_s);
    worst_pyr_m = std::max(worst_pyr_m, translation_error_m(rp.T, truths[static_cast<std::size_t>(scan)]));
    ok_single += good(ours2.align(scans[static_cast<std::size_t>(scan)], guess));
    if (with_pcl_basin) {
      const Run rc = pcl_tight.align(scans[static_cast<std::size_t>(scan)], guess);
      ok_pcl += good(rc);
      t_pcl.push_back(1e3 * rc.time_s);
    }
  }
  std::printf("  basin %s: %d/%d converged (worst error %.3f m, median wall %.1f ms)\n", levels_name().c_str(), ok_pyr,
              kStarts, worst_pyr_m, median(t_pyr));
  std::printf("  basin fleetmap 1.0 m only: %d/%d converged\n", ok_single, kStarts);
  if (with_pcl_basin) {
    std::printf("  basin PCL NDT 1.0 m eps 1e-5: %d/%d converged (median %.1f ms)\n", ok_pcl, kStarts, median(t_pcl));
  }
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::string data_dir = FLEETMAP_SHARED_DATA_DIR;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      quick = true;
    } else if (std::strcmp(argv[i], "--neighbours") == 0 && i + 1 < argc) {
      g_pyramid_neighbours = std::atoi(argv[++i]);
    } else if (std::strcmp(argv[i], "--basin-only") == 0) {
      g_basin_only = true;
    } else if (std::strcmp(argv[i], "--levels") == 0 && i + 1 < argc) {
      g_levels.clear();
      for (char* tok = std::strtok(argv[++i], ","); tok; tok = std::strtok(nullptr, ",")) g_levels.push_back(std::atof(tok));
      if (g_levels.empty() || g_levels.back() <= 0.0) {
        std::fprintf(stderr, "--levels: comma-separated resolutions, coarse to fine\n");
        return 2;
      }
    } else if (std::strcmp(argv[i], "--data") == 0 && i + 1 < argc) {
      data_dir = argv[++i];
    } else {
      std::fprintf(stderr, "usage: %s [--quick] [--basin-only] [--levels R1,R2,...] [--neighbours 1|7|27] [--data DIR]\n", argv[0]);
      return 2;
    }
  }
  std::printf("fleetmap NDT vs PCL %s NormalDistributionsTransform (same scans, map, resolution, guesses)\n",
              PCL_VERSION_PRETTY);
  if (!g_basin_only) bench_room(data_dir, quick ? 3 : 7);
  bench_street(quick ? 6 : 12, /*with_pcl_basin=*/true);
  return 0;
}
