// fleetmap_bench_ndt: fleetmap's NDT against PCL's NormalDistributionsTransform
// on the same scans and map, in one run. Not a timed test: it prints medians
// and ratios measured side by side.
//
//   fleetmap_bench_ndt [--quick] [--basin-only] [--factors 4,2] [--neighbours 7] [--room-leaf 0.1] [--data DIR]
//
// The configuration measured is the localizer's own: LocalizerSettings{}'s
// voxel settings (1 m cells plus the coarse levels composed from them) and
// matcher settings, with 2 threads; --factors / --neighbours override it for
// experiments. A single 1 m level (no coarse levels) is printed beside it.
//
// Data: (1) the real room pair of PCL's NDT tutorial (scan2 onto scan1);
// (2) real consecutive 64-beam scans (KITTI layout, scan k+1 onto scan k);
// (3) simulated urban scans: a street of box buildings, parked cars, poles
// and ground, swept by a 16-beam lidar (ray cast here), the map sampled
// from the same surfaces. Both matchers get the same downsampled source,
// the same resolution and the same initial guesses. PCL is configured so it
// converges (transformation epsilon 1e-3 instead of the tutorial's 0.01,
// which stops after one iteration far from the answer; up to 100
// iterations); a run at 1e-5 is printed too. PCL's NDT is single-threaded.
//
// Also the convergence basin, for both matchers with the same settings as
// the timing: 20 random starts within +-1.5 m (x, y) and +-15 deg of yaw
// around the answer; a start converges when it ends within 10 cm and 0.5 deg.
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/gicp.h>
#include <pcl/registration/ndt.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "localizer/cloud_alignment.hpp"
#include "localizer/localizer_pipeline.hpp"
#include "localizer/ndt_matcher.hpp"
#include "localizer/ndt_target.hpp"
#include "localizer/voxel_downsample.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "tools/bench/street_scene.hpp"

namespace {

using fleetmap::NdtMatcher;
using fleetmap::NdtMatcherSettings;
using fleetmap::NdtResult;
using fleetmap::NdtTarget;
using fleetmap::NdtVoxelSettings;
using fleetmap::bench::StreetScene;
using Clock = std::chrono::steady_clock;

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
double min_of(const std::vector<double>& v) { return v.empty() ? std::nan("") : *std::min_element(v.begin(), v.end()); }
double max_of(const std::vector<double>& v) { return v.empty() ? std::nan("") : *std::max_element(v.begin(), v.end()); }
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
    ndt_.setStepSize(0.1);                   // the tutorial's More-Thuente step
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

// PCL's Generalized-ICP (Segal et al. 2009) with the target set once (its
// kd-tree and covariances are built outside the timed region; the source's
// covariances are part of every alignment, as they must be for a new scan).
// Correspondences within 1 m, as the NDT cells are 1 m.
class PclGicp {
 public:
  explicit PclGicp(const std::vector<Eigen::Vector3d>& map) {
    gicp_.setMaxCorrespondenceDistance(1.0);
    gicp_.setTransformationEpsilon(1e-4);
    gicp_.setMaximumIterations(50);
    gicp_.setInputTarget(to_pcl(map));
    // One alignment of a few map points builds the target's kd-tree and
    // covariances, which later alignments reuse.
    std::vector<Eigen::Vector3d> few;
    for (std::size_t i = 0; i < map.size(); i += 100) few.push_back(map[i]);
    pcl::PointCloud<pcl::PointXYZ> warmup;
    gicp_.setInputSource(to_pcl(few));
    gicp_.align(warmup);
  }
  Run align(const std::vector<Eigen::Vector3f>& source, const Eigen::Isometry3d& guess) {
    Run run;
    auto cloud = to_pcl(source);
    pcl::PointCloud<pcl::PointXYZ> aligned;
    const auto t0 = Clock::now();
    const double c0 = process_cpu_s();
    gicp_.setInputSource(cloud);
    gicp_.align(aligned, guess.matrix().cast<float>());
    run.cpu_s = process_cpu_s() - c0;
    run.time_s = seconds_since(t0);
    run.T.matrix() = gicp_.getFinalTransformation().cast<double>();
    run.T.linear() = Eigen::Quaterniond(run.T.linear()).normalized().toRotationMatrix();
    run.iterations = 0;
    run.converged = gicp_.hasConverged();
    return run;
  }

 private:
  pcl::GeneralizedIterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> gicp_;
};

// The configuration under test: the localizer's defaults, unless overridden.
struct OurConfig {
  NdtVoxelSettings voxel = fleetmap::LocalizerSettings{}.voxel;
  NdtMatcherSettings matcher = fleetmap::LocalizerSettings{}.ndt;
};
OurConfig g_config;

// fleetmap's NDT on one target built from the map points (coarse levels
// composed from the fine statistics as configured), aligned with align(target).
class OurNdt {
 public:
  OurNdt(const std::vector<Eigen::Vector3d>& map, const OurConfig& config, int threads) {
    auto target = NdtTarget::from_points(map, config.voxel, Eigen::Vector3d::Zero());
    if (!target.ok()) {
      std::fprintf(stderr, "target: %s\n", target.status().to_string().c_str());
      std::exit(1);
    }
    target_ = *target;
    NdtMatcherSettings settings = config.matcher;
    settings.num_threads = threads;
    auto matcher = NdtMatcher::create(settings);
    if (!matcher.ok()) {
      std::fprintf(stderr, "matcher: %s\n", matcher.status().to_string().c_str());
      std::exit(1);
    }
    matcher_ = std::move(*matcher);
  }
  Run align(const std::vector<Eigen::Vector3f>& source, const Eigen::Isometry3d& guess) {
    Run run;
    const auto t0 = Clock::now();
    const double c0 = process_cpu_s();
    auto result = matcher_->align(*target_, source, guess);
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
  std::shared_ptr<const NdtTarget> target_;
  std::unique_ptr<NdtMatcher> matcher_;
};

// The same matcher settings on the 1 m level alone (what session 1 measured).
OurConfig single_level() {
  OurConfig c = g_config;
  c.voxel.coarse_factors.clear();
  return c;
}

std::string config_name() {
  std::string name = "fleetmap ";
  for (const int f : g_config.voxel.coarse_factors)
    name += std::to_string(f * g_config.voxel.resolution_m).substr(0, 4) + "->";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%g m/%dnb", g_config.voxel.resolution_m,
                static_cast<int>(g_config.matcher.neighbours));
  return name + buf;
}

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
    std::printf(
        "  %-30s median wall %8.2f ms [%.2f-%.2f]  cpu %8.2f ms/scan  iterations %5.1f  error %.4f m / %.4f deg (max "
        "%.4f m)  converged %d/%zu\n",
        name, median(time_ms), min_of(time_ms), max_of(time_ms), median(cpu_ms), median(iterations), median(err_m),
        median(err_deg), max_of(err_m), converged, time_ms.size());
  }
};

void print_ratio(const Summary& pcl, const Summary& ours, const char* name) {
  std::printf("  speed-up %-26s wall %6.1fx   cpu %6.1fx  (PCL median / fleetmap median)\n", name,
              median(pcl.time_ms) / median(ours.time_ms), median(pcl.cpu_ms) / median(ours.cpu_ms));
}

// ------------------------------------------------------------ scenarios --

double g_room_leaf_m = 0.2;  // --room-leaf: the room source's voxel grid (0.1 m: about 17k points)
bool g_basin_only = false;   // --basin-only: skip the timing runs (quick tuning of --factors)
bool g_street_only = false;  // --street-only: skip the real pairs
bool g_room_only = false;    // --room-only: the room pair alone
bool g_align_only = false;   // --align-only: on the room pair, PCL timed but no PCL basin
bool g_eval_micro = false;   // --eval-micro: CPU per cost evaluation on the room pair
bool g_no_pcl = false;       // --align-only --no-pcl: only the reference from PCL (quick tuning)
int g_align_repeats = 11;    // --align-repeats: timed runs of `fleetmap align`'s pipeline

// Scans on one map with their true (or reference) poses and timing guesses.
struct Scenario {
  std::string name;
  std::vector<Eigen::Vector3d> map;
  std::vector<std::vector<Eigen::Vector3f>> scans;
  std::vector<Eigen::Isometry3d> truths;
  std::vector<Eigen::Isometry3d> guesses;  // one per timing run, of scan i % scans
  const char* error_note = "";
};

// PCL's medians of one scenario, for the ratios of `fleetmap align` (bench_align_pipeline) in the same run.
struct PclMedians {
  double ndt_wall_ms = std::nan(""), ndt_cpu_ms = std::nan("");
  double gicp_wall_ms = std::nan(""), gicp_cpu_ms = std::nan("");
};

PclMedians run_scenario(const Scenario& sc, bool pcl_basin) {
  PclMedians pcl_medians;
  const auto t_targets = Clock::now();
  PclNdt pcl_ndt(sc.map, g_config.voxel.resolution_m, 1e-3);
  const double pcl_build_s = seconds_since(t_targets);
  PclNdt pcl_tight(sc.map, g_config.voxel.resolution_m, 1e-5);
  PclGicp pcl_gicp(sc.map);
  const auto t_ours = Clock::now();
  OurNdt ours2(sc.map, g_config, 2);
  const double our_build_s = seconds_since(t_ours);
  OurNdt ours1(sc.map, g_config, 1), single(sc.map, single_level(), 2);
  std::printf("  target build (not in the per-scan times): PCL %.0f ms, fleetmap (all levels) %.0f ms\n",
              1e3 * pcl_build_s, 1e3 * our_build_s);
  const std::string name2 = config_name() + ", 2 thr", name1 = config_name() + ", 1 thr";
  if (!g_basin_only) {
    Summary s_pcl, s_pcl_tight, s_gicp, s_ours1, s_ours2, s_single;
    for (std::size_t k = 0; k < sc.guesses.size(); ++k) {
      const std::size_t i = k % sc.scans.size();
      s_pcl.add(pcl_ndt.align(sc.scans[i], sc.guesses[k]), sc.truths[i]);
      s_pcl_tight.add(pcl_tight.align(sc.scans[i], sc.guesses[k]), sc.truths[i]);
      s_gicp.add(pcl_gicp.align(sc.scans[i], sc.guesses[k]), sc.truths[i]);
      s_ours2.add(ours2.align(sc.scans[i], sc.guesses[k]), sc.truths[i]);
      s_ours1.add(ours1.align(sc.scans[i], sc.guesses[k]), sc.truths[i]);
      s_single.add(single.align(sc.scans[i], sc.guesses[k]), sc.truths[i]);
    }
    std::printf("  %zu alignments; %s\n", sc.guesses.size(), sc.error_note);
    s_pcl.print("PCL NDT eps 1e-3 (1 thread)");
    s_pcl_tight.print("PCL NDT eps 1e-5 (1 thread)");
    s_gicp.print("PCL GICP 1 m (1 thread)");
    s_ours2.print(name2.c_str());
    s_ours1.print(name1.c_str());
    s_single.print("fleetmap 1 m only, 2 thr");
    print_ratio(s_pcl, s_ours2, "config 2 thr vs PCL 1e-3");
    print_ratio(s_pcl_tight, s_ours2, "config 2 thr vs PCL 1e-5");
    print_ratio(s_gicp, s_ours2, "config 2 thr vs PCL GICP");
    print_ratio(s_pcl, s_ours1, "config 1 thr vs PCL 1e-3");
    print_ratio(s_pcl, s_single, "1 m only 2 thr vs PCL 1e-3");
    pcl_medians = {median(s_pcl.time_ms), median(s_pcl.cpu_ms), median(s_gicp.time_ms), median(s_gicp.cpu_ms)};
  }

  // Convergence basin: 20 starts within +-1.5 m and +-15 deg yaw, the
  // perturbation in the sensor frame (a yaw error turns the scan about the
  // sensor, not about the distant map origin).
  const int kStarts = 20;
  const double kTolM = 0.10, kTolDeg = 0.5;
  std::printf("  basin: %d random starts within +-1.5 m (x, y) and +-15 deg yaw, success = within %.2f m / %.1f deg\n",
              kStarts, kTolM, kTolDeg);
  std::mt19937 basin_rng(45);
  std::uniform_real_distribution<double> ub(-1.0, 1.0);
  Summary b_ours, b_single, b_pcl;
  int ok_ours = 0, ok_single = 0, ok_pcl = 0;
  for (int k = 0; k < kStarts; ++k) {
    const std::size_t i = static_cast<std::size_t>(k) % sc.scans.size();
    const Eigen::Isometry3d& truth = sc.truths[i];
    const Eigen::Isometry3d guess =
        truth * pose_xyz_yaw(1.5 * ub(basin_rng), 1.5 * ub(basin_rng), 0.0, 15.0 * M_PI / 180.0 * ub(basin_rng));
    auto good = [&](const Run& r) {
      return translation_error_m(r.T, truth) < kTolM && rotation_error_deg(r.T, truth) < kTolDeg;
    };
    const Run ro = ours2.align(sc.scans[i], guess);
    b_ours.add(ro, truth);
    ok_ours += good(ro);
    if (!good(ro)) {
      const Eigen::Isometry3d off = truth.inverse() * guess;
      std::printf("    start %2d (scan %zu, offset %.2f %.2f m, %.1f deg) missed: error %.3f m / %.2f deg (%s)\n", k, i,
                  off.translation().x(), off.translation().y(), std::atan2(off(1, 0), off(0, 0)) * 180.0 / M_PI,
                  translation_error_m(ro.T, truth), rotation_error_deg(ro.T, truth), ro.termination);
    }
    const Run rs = single.align(sc.scans[i], guess);
    b_single.add(rs, truth);
    ok_single += good(rs);
    if (pcl_basin) {
      const Run rc = pcl_ndt.align(sc.scans[i], guess);
      b_pcl.add(rc, truth);
      ok_pcl += good(rc);
    }
  }
  std::printf("  basin %-32s %2d/%d converged (median wall %.1f ms, iterations %.0f, worst error %.3f m)\n",
              name2.c_str(), ok_ours, kStarts, median(b_ours.time_ms), median(b_ours.iterations),
              *std::max_element(b_ours.err_m.begin(), b_ours.err_m.end()));
  std::printf("  basin %-32s %2d/%d converged (median wall %.1f ms)\n", "fleetmap 1 m only, 2 thr", ok_single, kStarts,
              median(b_single.time_ms));
  if (pcl_basin) {
    std::printf("  basin %-32s %2d/%d converged (median wall %.1f ms, iterations %.0f)\n", "PCL NDT eps 1e-3", ok_pcl,
                kStarts, median(b_pcl.time_ms), median(b_pcl.iterations));
    std::printf("  basin speed-up (median wall, PCL / fleetmap): %.1fx\n",
                median(b_pcl.time_ms) / median(b_ours.time_ms));
  }
  return pcl_medians;
}

// `fleetmap align`'s own pipeline (CloudAligner: composed coarse level,
// sparse then full source; the CLI's defaults unless --align-* overrides),
// on the raw clouds as the command reads them: target build, source
// downsampling and the match timed separately, then the basin.
fleetmap::CloudAlignmentSettings g_align;

void bench_align_pipeline(const std::vector<Eigen::Vector3d>& target, const std::vector<Eigen::Vector3d>& source,
                          const Eigen::Isometry3d& guess, const Eigen::Isometry3d& reference, const PclMedians& pcl,
                          int repeats) {
  std::string factors;
  for (const int f : g_align.coarse_factors) factors += std::to_string(f) + "x,";
  std::printf(
      "  fleetmap align (CloudAligner: levels %s%g m, leaf %g m, %zu sparse points, %d neighbours, Newton steps "
      "converge below %gx the thresholds), %d alignments after one warm-up; errors against the PCL reference\n",
      factors.c_str(), g_align.resolution_m, g_align.leaf_m, g_align.sparse_points,
      static_cast<int>(g_align.matcher.neighbours), g_align.matcher.newton_epsilon_scale, repeats);
  for (const int threads : {2, 1}) {
    fleetmap::CloudAlignmentSettings settings = g_align;
    settings.matcher.num_threads = threads;
    Summary build, match, down, total;
    std::vector<double> sparse_iterations, sparse_points, full_points;
    for (int k = 0; k < repeats; ++k) {
      const double c0 = process_cpu_s();
      auto built = fleetmap::CloudAligner::create(target, settings);
      if (!built.ok()) {
        std::fprintf(stderr, "align target: %s\n", built.status().to_string().c_str());
        return;
      }
      Run r;
      r.time_s = (*built)->build_s();
      r.cpu_s = process_cpu_s() - c0;
      r.T = reference;
      build.add(r, reference);
    }
    auto created = fleetmap::CloudAligner::create(target, settings);
    if (!created.ok()) return;
    auto aligner = std::move(*created);
    if (!aligner->align(source, guess).ok()) return;  // warm-up: the matcher's threads start here
    for (int k = 0; k < repeats; ++k) {
      const double c0 = process_cpu_s();
      auto result = aligner->align(source, guess);
      const double cpu_s = process_cpu_s() - c0;
      if (!result.ok()) {
        std::fprintf(stderr, "align: %s\n", result.status().to_string().c_str());
        return;
      }
      Run m;
      m.T = result->T_target_source;
      m.time_s = result->match_s;
      m.cpu_s = cpu_s * result->match_s / std::max(result->total_s, 1e-12);  // CPU split by the wall shares
      m.iterations = result->ndt.iterations;
      m.converged = result->ndt.converged;
      match.add(m, reference);
      Run d = m;
      d.time_s = result->downsample_s;
      d.cpu_s = cpu_s - m.cpu_s;
      down.add(d, reference);
      Run t = m;
      t.time_s = result->total_s + median(build.time_ms) * 1e-3;
      t.cpu_s = cpu_s + median(build.cpu_ms) * 1e-3;
      total.add(t, reference);
      sparse_iterations.push_back(result->sparse_iterations);
      sparse_points.push_back(static_cast<double>(result->sparse_points));
      full_points.push_back(static_cast<double>(result->source_points_downsampled));
    }
    std::printf(
        "  fleetmap align, %d thr: %.0f source points (%.0f sparse), %.0f iterations (%.0f on the sparse source)\n",
        threads, median(full_points), median(sparse_points), median(match.iterations), median(sparse_iterations));
    match.print("  match (the issue's figure)");
    down.print("  source downsampling");
    build.print("  target build (all levels)");
    total.print("  build + downsample + match");
    std::printf(
        "  speed-up of the match (%d thr): wall %.1fx / cpu %.1fx vs PCL NDT 1e-3, wall %.1fx / cpu %.1fx vs PCL GICP"
        "; end to end: wall %.1fx vs PCL NDT, %.1fx vs GICP\n",
        threads, pcl.ndt_wall_ms / median(match.time_ms), pcl.ndt_cpu_ms / median(match.cpu_ms),
        pcl.gicp_wall_ms / median(match.time_ms), pcl.gicp_cpu_ms / median(match.cpu_ms),
        pcl.ndt_wall_ms / median(total.time_ms), pcl.gicp_wall_ms / median(total.time_ms));
  }

  // The basin of the same pipeline: the starts of run_scenario.
  fleetmap::CloudAlignmentSettings settings = g_align;
  settings.matcher.num_threads = 2;
  auto created = fleetmap::CloudAligner::create(target, settings);
  if (!created.ok()) return;
  auto aligner = std::move(*created);
  std::mt19937 basin_rng(45);
  std::uniform_real_distribution<double> ub(-1.0, 1.0);
  Summary basin;
  int ok = 0, within_2cm = 0;
  for (int k = 0; k < 20; ++k) {
    const Eigen::Isometry3d start =
        reference * pose_xyz_yaw(1.5 * ub(basin_rng), 1.5 * ub(basin_rng), 0.0, 15.0 * M_PI / 180.0 * ub(basin_rng));
    auto result = aligner->align(source, start);
    if (!result.ok()) continue;
    Run r;
    r.T = result->T_target_source;
    r.time_s = result->match_s;
    r.iterations = result->ndt.iterations;
    r.converged = result->ndt.converged;
    basin.add(r, reference);
    const double e_m = translation_error_m(r.T, reference), e_deg = rotation_error_deg(r.T, reference);
    ok += e_m < 0.10 && e_deg < 0.5;
    within_2cm += e_m < 0.02;
    if (!(e_m < 0.10 && e_deg < 0.5)) {
      const Eigen::Isometry3d off = reference.inverse() * start;
      std::printf("    start %2d (offset %.2f %.2f m, %.1f deg) missed: error %.3f m / %.2f deg (%s)\n", k,
                  off.translation().x(), off.translation().y(), std::atan2(off(1, 0), off(0, 0)) * 180.0 / M_PI, e_m,
                  e_deg, fleetmap::ndt_termination_name(result->ndt.termination));
    }
  }
  std::printf(
      "  basin fleetmap align, 2 thr: %d/20 converged (within 0.10 m / 0.5 deg), %d/20 within 2 cm; median match %.2f "
      "ms [%.2f-%.2f], iterations %.0f, worst error %.4f m / %.4f deg\n",
      ok, within_2cm, median(basin.time_ms), min_of(basin.time_ms), max_of(basin.time_ms), median(basin.iterations),
      max_of(basin.err_m), max_of(basin.err_deg));
}

// CPU per evaluation of the NDT cost (with and without derivatives) on one
// thread at the answer: the matcher's unit of work (--eval-micro).
void bench_evaluation(const std::vector<Eigen::Vector3d>& map, const std::vector<Eigen::Vector3f>& source,
                      const Eigen::Isometry3d& T) {
  NdtVoxelSettings voxel;
  voxel.resolution_m = g_align.resolution_m;
  auto target = NdtTarget::from_points(map, voxel, Eigen::Vector3d::Zero());
  NdtMatcherSettings settings = g_align.matcher;
  settings.num_threads = 1;
  auto matcher = NdtMatcher::create(settings);
  if (!target.ok() || !matcher.ok()) return;
  for (const bool derivatives : {true, false}) {
    const int kCalls = 200;
    double sink = 0.0;
    const double c0 = process_cpu_s();
    for (int k = 0; k < kCalls; ++k) sink += (*matcher)->evaluate(**target, source, T, derivatives).cost;
    const double per_call_s = (process_cpu_s() - c0) / kCalls;
    std::printf("  evaluation %s derivatives, %zu points, 1 thread: %.3f ms CPU (%.1f ns per point) [%g]\n",
                derivatives ? "with" : "without", source.size(), 1e3 * per_call_s,
                1e9 * per_call_s / static_cast<double>(source.size()), sink);
  }
}

// PCL's answer run to a tight epsilon: the reference pose for real pairs.
Eigen::Isometry3d pcl_reference(const std::vector<Eigen::Vector3d>& map, const std::vector<Eigen::Vector3f>& source,
                                const Eigen::Isometry3d& guess, double resolution_m, int* iterations) {
  pcl::NormalDistributionsTransform<pcl::PointXYZ, pcl::PointXYZ> tight;
  tight.setResolution(static_cast<float>(resolution_m));
  tight.setStepSize(0.1);
  tight.setTransformationEpsilon(1e-6);
  tight.setMaximumIterations(300);
  tight.setOulierRatio(0.55);
  tight.setInputTarget(to_pcl(map));
  tight.setInputSource(to_pcl(source));
  pcl::PointCloud<pcl::PointXYZ> unused;
  tight.align(unused, guess.matrix().cast<float>());
  Eigen::Isometry3d reference;
  reference.matrix() = tight.getFinalTransformation().cast<double>();
  reference.linear() = Eigen::Quaterniond(reference.linear()).normalized().toRotationMatrix();
  *iterations = tight.getFinalNumIteration();
  return reference;
}

void bench_room(const std::string& data_dir, int repeats) {
  const std::string dir = data_dir + "/pcl_ndt_tutorial/";
  Scenario sc;
  sc.map = load_pcd(dir + "room_scan1.pcd");
  const auto source_full = load_pcd(dir + "room_scan2.pcd");
  if (sc.map.empty() || source_full.empty()) {
    std::printf("\nroom pair: skipped (no data in %s)\n", dir.c_str());
    return;
  }
  std::vector<Eigen::Vector3f> source_f;
  for (const auto& p : source_full) source_f.push_back(p.cast<float>());
  sc.scans.push_back(*fleetmap::voxel_downsample(source_f, g_room_leaf_m));
  std::printf(
      "\n== real room pair (PCL NDT tutorial): scan2 (%zu pts, %zu after %g m voxel grid) onto scan1 (%zu pts), "
      "resolution %g m\n",
      source_full.size(), sc.scans[0].size(), g_room_leaf_m, sc.map.size(), g_config.voxel.resolution_m);
  const Eigen::Isometry3d guess = pose_xyz_yaw(1.79387, 0.720047, 0.0, 0.6931);  // the tutorial's
  int iterations = 0;
  const Eigen::Isometry3d reference =
      pcl_reference(sc.map, sc.scans[0], guess, g_config.voxel.resolution_m, &iterations);
  std::printf("  reference (PCL, epsilon 1e-6): t = (%.4f, %.4f, %.4f) yaw %.4f deg, %d iterations\n",
              reference.translation().x(), reference.translation().y(), reference.translation().z(),
              std::atan2(reference(1, 0), reference(0, 0)) * 180.0 / M_PI, iterations);
  sc.truths.push_back(reference);
  sc.guesses.assign(static_cast<std::size_t>(repeats), guess);
  sc.error_note =
      "from the tutorial's guess; errors against the PCL reference (the two cost functions differ slightly, so a few "
      "mm is model, not error)";
  if (g_eval_micro) bench_evaluation(sc.map, sc.scans[0], reference);
  const PclMedians pcl = g_no_pcl ? PclMedians{} : run_scenario(sc, /*pcl_basin=*/!g_align_only);
  bench_align_pipeline(sc.map, source_full, guess, reference, pcl, g_align_repeats);
}

// Real consecutive 64-beam scans: scan k+1 (downsampled) onto scan k, from
// the identity (they are ~0.7 m apart: the guess a robot without odometry has).
void bench_kitti(const std::string& data_dir, int repeats) {
  const std::string dir = data_dir + "/kitti_format_scans/";
  auto read_bin = [](const std::string& path) {
    std::vector<Eigen::Vector3f> out;
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return out;
    float xyzr[4];
    while (std::fread(xyzr, sizeof(float), 4, f) == 4) {
      const Eigen::Vector3f p(xyzr[0], xyzr[1], xyzr[2]);
      if (p.allFinite()) out.push_back(p);
    }
    std::fclose(f);
    return out;
  };
  std::vector<std::vector<Eigen::Vector3f>> frames;
  for (const char* name : {"000000.bin", "000001.bin", "000002.bin"}) frames.push_back(read_bin(dir + name));
  if (frames[0].empty() || frames[1].empty() || frames[2].empty()) {
    std::printf("\nKITTI-format scans: skipped (no data in %s)\n", dir.c_str());
    return;
  }
  // Two pairs share one map only if the map is one frame: use scan 0 as the
  // map for pair (1 -> 0); pair (2 -> 1) gets its own scenario.
  for (std::size_t k = 0; k + 1 < frames.size(); ++k) {
    Scenario sc;
    for (const auto& p : frames[k]) sc.map.push_back(p.cast<double>());
    sc.scans.push_back(*fleetmap::voxel_downsample(frames[k + 1], 0.5));
    std::printf("\n== real KITTI-format pair: scan %zu (%zu pts, %zu after 0.5 m voxel grid) onto scan %zu (%zu pts)\n",
                k + 1, frames[k + 1].size(), sc.scans[0].size(), k, frames[k].size());
    int iterations = 0;
    const Eigen::Isometry3d reference =
        pcl_reference(sc.map, sc.scans[0], Eigen::Isometry3d::Identity(), g_config.voxel.resolution_m, &iterations);
    std::printf("  reference (PCL, epsilon 1e-6, from identity): t = (%.4f, %.4f, %.4f) yaw %.4f deg, %d iterations\n",
                reference.translation().x(), reference.translation().y(), reference.translation().z(),
                std::atan2(reference(1, 0), reference(0, 0)) * 180.0 / M_PI, iterations);
    sc.truths.push_back(reference);
    sc.guesses.assign(static_cast<std::size_t>(repeats), Eigen::Isometry3d::Identity());
    sc.error_note = "from the identity; errors against the PCL reference";
    run_scenario(sc, /*pcl_basin=*/true);
  }
}

void bench_street(int num_scans, bool with_pcl_basin) {
  const StreetScene scene = StreetScene::make(42);
  const auto t_map = Clock::now();
  const auto map = scene.sample_map(0.1, 43);
  std::printf("\n== simulated street: %zu boxes, %zu poles; map %zu points sampled at 0.1 m (%.1f s)\n",
              scene.boxes.size(), scene.poles.size(), map.size(), seconds_since(t_map));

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
    scans.push_back(*fleetmap::voxel_downsample(sweep, fleetmap::LocalizerSettings{}.scan.leaf_size_m));
  }
  std::size_t down_points = 0;
  for (const auto& s : scans) down_points += s.size();
  std::printf(
      "  %d scans of 16 x 1800 rays (%zu incl. misses), %zu points/scan after the localizer's %.1f m voxel grid\n",
      num_scans, raw_points / static_cast<std::size_t>(num_scans), down_points / static_cast<std::size_t>(num_scans),
      fleetmap::LocalizerSettings{}.scan.leaf_size_m);

  // Tracking-sized initial errors: up to 0.5 m and 3 deg, as after an IMU
  // prediction, in the sensor frame.
  Scenario sc;
  sc.name = "street";
  for (int i = 0; i < num_scans; ++i) {
    sc.guesses.push_back(truths[static_cast<std::size_t>(i)] *
                         pose_xyz_yaw(0.5 * u(rng), 0.5 * u(rng), 0.1 * u(rng), 3.0 * M_PI / 180.0 * u(rng)));
  }
  sc.map = map;
  sc.scans = std::move(scans);
  sc.truths = std::move(truths);
  sc.error_note = "start within 0.5 m / 3 deg; errors against the simulation's ground truth";
  run_scenario(sc, with_pcl_basin);
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  bool pcl_basin = true;
  std::string data_dir = FLEETMAP_SHARED_DATA_DIR;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      quick = true;
    } else if (std::strcmp(argv[i], "--neighbours") == 0 && i + 1 < argc) {
      const int n = std::atoi(argv[++i]);
      g_config.matcher.neighbours = static_cast<fleetmap::NdtNeighbours>(n);
    } else if (std::strcmp(argv[i], "--coarse-points") == 0 && i + 1 < argc) {
      g_config.matcher.coarse_max_points = static_cast<std::size_t>(std::atol(argv[++i]));
    } else if (std::strcmp(argv[i], "--coarse-neighbours") == 0 && i + 1 < argc) {
      g_config.matcher.coarse_neighbours = static_cast<fleetmap::NdtNeighbours>(std::atoi(argv[++i]));
    } else if (std::strcmp(argv[i], "--coarse-eps") == 0 && i + 1 < argc) {
      g_config.matcher.coarse_epsilon_scale = std::atof(argv[++i]);
    } else if (std::strcmp(argv[i], "--coarse-skip") == 0 && i + 1 < argc) {
      g_config.matcher.coarse_skip_fraction = std::atof(argv[++i]);
    } else if (std::strcmp(argv[i], "--coarse-iterations") == 0 && i + 1 < argc) {
      g_config.matcher.coarse_max_iterations = std::atoi(argv[++i]);
    } else if (std::strcmp(argv[i], "--coarse-fixed-steps") == 0) {
      g_config.matcher.coarse_scale_steps = false;
    } else if (std::strcmp(argv[i], "--room-leaf") == 0 && i + 1 < argc) {
      g_room_leaf_m = std::atof(argv[++i]);
      if (!(g_room_leaf_m > 0.0)) {
        std::fprintf(stderr, "--room-leaf must be > 0\n");
        return 2;
      }
    } else if (std::strcmp(argv[i], "--room-only") == 0) {
      g_room_only = true;
    } else if (std::strcmp(argv[i], "--align-only") == 0) {
      g_room_only = true;
      g_align_only = true;
    } else if (std::strcmp(argv[i], "--eval-micro") == 0) {
      g_eval_micro = true;
    } else if (std::strcmp(argv[i], "--no-pcl") == 0) {
      g_no_pcl = true;
    } else if (std::strcmp(argv[i], "--align-repeats") == 0 && i + 1 < argc) {
      g_align_repeats = std::max(1, std::atoi(argv[++i]));
    } else if (std::strcmp(argv[i], "--align-leaf") == 0 && i + 1 < argc) {
      g_align.leaf_m = std::atof(argv[++i]);
    } else if (std::strcmp(argv[i], "--align-newton-scale") == 0 && i + 1 < argc) {
      g_align.matcher.newton_epsilon_scale = std::atof(argv[++i]);
    } else if (std::strcmp(argv[i], "--align-sparse-points") == 0 && i + 1 < argc) {
      g_align.sparse_points = static_cast<std::size_t>(std::max(0L, std::atol(argv[++i])));
    } else if (std::strcmp(argv[i], "--align-factors") == 0 && i + 1 < argc) {
      g_align.coarse_factors.clear();
      for (char* tok = std::strtok(argv[++i], ","); tok; tok = std::strtok(nullptr, ",")) {
        if (std::atoi(tok) > 1) g_align.coarse_factors.push_back(std::atoi(tok));
      }
    } else if (std::strcmp(argv[i], "--street-only") == 0) {
      g_street_only = true;
    } else if (std::strcmp(argv[i], "--basin-only") == 0) {
      g_basin_only = true;
    } else if (std::strcmp(argv[i], "--no-pcl-basin") == 0) {
      pcl_basin = false;
    } else if (std::strcmp(argv[i], "--factors") == 0 && i + 1 < argc) {
      g_config.voxel.coarse_factors.clear();
      for (char* tok = std::strtok(argv[++i], ","); tok; tok = std::strtok(nullptr, ",")) {
        if (std::atoi(tok) > 1) g_config.voxel.coarse_factors.push_back(std::atoi(tok));
      }
    } else if (std::strcmp(argv[i], "--data") == 0 && i + 1 < argc) {
      data_dir = argv[++i];
    } else {
      std::fprintf(
          stderr,
          "usage: %s [--quick] [--basin-only] [--street-only] [--no-pcl-basin] [--factors F1,F2,...|1] "
          "[--neighbours 1|7|27] [--coarse-points N] [--coarse-neighbours 1|7|27] [--coarse-eps X] "
          "[--coarse-skip F] [--coarse-iterations N] [--coarse-fixed-steps] [--room-leaf M] [--data DIR] [--room-only] "
          "[--align-only [--no-pcl]] [--eval-micro] [--align-repeats N] [--align-leaf M] [--align-sparse-points N] "
          "[--align-factors F,..] "
          "[--align-newton-scale X]\n",
          argv[0]);
      return 2;
    }
  }
  if (auto st = g_config.voxel.validate(); !st.ok()) {
    std::fprintf(stderr, "voxel settings: %s\n", st.to_string().c_str());
    return 2;
  }
  if (auto st = g_config.matcher.validate(); !st.ok()) {
    std::fprintf(stderr, "matcher settings: %s\n", st.to_string().c_str());
    return 2;
  }
  std::printf("fleetmap NDT vs PCL %s NormalDistributionsTransform (same scans, map, resolution, guesses)\n",
              PCL_VERSION_PRETTY);
  std::printf("configuration: the localizer's (LocalizerSettings{}): %s, coarse levels %zu pts/%dnb/eps x%g\n",
              config_name().c_str(), g_config.matcher.coarse_max_points,
              static_cast<int>(g_config.matcher.coarse_neighbours), g_config.matcher.coarse_epsilon_scale);
  if (auto st = g_align.validate(); !st.ok()) {
    std::fprintf(stderr, "align settings: %s\n", st.to_string().c_str());
    return 2;
  }
  if (!g_street_only) {
    bench_room(data_dir, quick ? 3 : 7);
    if (g_room_only) return 0;
    bench_kitti(data_dir, quick ? 3 : 5);
  }
  bench_street(quick ? 6 : 12, pcl_basin);
  return 0;
}
