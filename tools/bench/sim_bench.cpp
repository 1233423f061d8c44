// Simulator throughput: lidar rays per second on the default district, with
// the grid ray caster against brute force (the baseline, every primitive per
// ray) measured in the same run, and the time for a full prior-map survey.
//
//   fleetmap_bench_sim [--sweeps N] [--threads T] [--no-survey]
//
// Prints medians over sweeps. The default run (800 s at 10 Hz = 8000 sweeps of
// 28,800 rays) needs ~1.3 M rays/s overall to stay under 3 minutes.
#include <sys/resource.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "tools/sim/lidar_model.hpp"
#include "tools/sim/random.hpp"
#include "tools/sim/raycaster.hpp"
#include "tools/sim/scenario.hpp"
#include "tools/sim/survey.hpp"
#include "tools/sim/world.hpp"

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// CPU seconds of the whole process (all threads): the machine may be shared,
// so rays per CPU-second is the figure that transfers; wall time is printed too.
double cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec) + 1e-6 * static_cast<double>(u.ru_utime.tv_usec) +
         static_cast<double>(u.ru_stime.tv_sec) + 1e-6 * static_cast<double>(u.ru_stime.tv_usec);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  using namespace fleetmap::sim;
  int sweeps = 200;
  int threads = 2;
  bool survey = true;
  for (int k = 1; k < argc; ++k) {
    if (!std::strcmp(argv[k], "--sweeps") && k + 1 < argc) {
      sweeps = std::max(1, std::atoi(argv[++k]));
    } else if (!std::strcmp(argv[k], "--threads") && k + 1 < argc) {
      threads = std::max(1, std::atoi(argv[++k]));
    } else if (!std::strcmp(argv[k], "--no-survey")) {
      survey = false;
    } else {
      std::fprintf(stderr, "usage: %s [--sweeps N] [--threads T] [--no-survey]\n", argv[0]);
      return 2;
    }
  }

  auto t0 = Clock::now();
  auto world = generate_world(WorldConfig{});
  if (!world.ok()) {
    std::fprintf(stderr, "world: %s\n", world.status().to_string().c_str());
    return 1;
  }
  const double t_world = seconds_since(t0);
  t0 = Clock::now();
  auto caster = RayCaster::build(*world);
  if (!caster.ok()) {
    std::fprintf(stderr, "ray caster: %s\n", caster.status().to_string().c_str());
    return 1;
  }
  const double t_build = seconds_since(t0);
  ScenarioConfig sc;
  sc.seed = 1;
  auto scenario = make_scenario(*world, sc);
  if (!scenario.ok()) return 1;
  std::printf(
      "world: %zu primitives, route %.1f m, generated in %.3f s; grid %zu cells, %.1f primitives/cell, built in %.3f "
      "s\n",
      world->primitives.size(), world->route_length_m, t_world, caster->cell_count(),
      caster->mean_primitives_per_cell(), t_build);
  std::printf("moving actors: %zu\n", scenario->actors.size());

  tbb::task_arena arena(threads);
  const LidarConfig lidar = vlp16_config();
  LidarSimulator sim(lidar);
  fleetmap::LidarScan scan;
  const double speed = 1.4;
  std::vector<double> rates, rates_actors;
  std::size_t points = 0;
  double cpu_plain = 0.0, cpu_actors = 0.0;
  arena.execute([&] {
    for (int s = 0; s < sweeps; ++s) {
      const double stamp = 0.1 * s;
      const double arc0 = world->route_length_m * s / sweeps;  // sweeps spread over the whole loop
      const LidarPoseFunction pose = [&](double t) {
        const double arc = arc0 + speed * (t - stamp);
        const Eigen::Vector2d p = route_position_at(*world, arc);
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = Eigen::AngleAxisd(route_heading_at(*world, arc), Eigen::Vector3d::UnitZ()).toRotationMatrix();
        T.translation() = Eigen::Vector3d(p.x(), p.y(), world->terrain_height(p.x(), p.y()) + 1.2);
        return T;
      };
      auto t = Clock::now();
      double c0 = cpu_seconds();
      sim.simulate(*caster, nullptr, nullptr, pose, stamp, derive_seed(1, s), scan);
      rates.push_back(lidar.rays_per_sweep() / seconds_since(t));
      cpu_plain += cpu_seconds() - c0;
      points += scan.points.size();
      t = Clock::now();
      c0 = cpu_seconds();
      sim.simulate(*caster, &scenario->current_world, &scenario->actors, pose, stamp, derive_seed(1, s), scan);
      rates_actors.push_back(lidar.rays_per_sweep() / seconds_since(t));
      cpu_actors += cpu_seconds() - c0;
    }
  });
  const double grid_rate = median(rates);
  std::printf(
      "lidar (VLP-16, %d threads): median %.2f M rays/s (%.2f M rays/s/thread), with moving actors %.2f M rays/s; "
      "%.0f returns per sweep\n",
      threads, grid_rate * 1e-6, grid_rate * 1e-6 / threads, median(rates_actors) * 1e-6, double(points) / sweeps);
  const double total_rays = double(sweeps) * lidar.rays_per_sweep();
  std::printf("  per CPU-second: %.2f M rays (static scene), %.2f M rays (with moving actors)\n",
              total_rays / cpu_plain * 1e-6, total_rays / cpu_actors * 1e-6);
  std::printf("  => 8000 sweeps of the default run: %.1f s wall at this rate, %.1f CPU-s (%.1f s on 2 idle cores)\n",
              8000.0 * lidar.rays_per_sweep() / grid_rate, 8000.0 * lidar.rays_per_sweep() / (total_rays / cpu_actors),
              0.5 * 8000.0 * lidar.rays_per_sweep() / (total_rays / cpu_actors));

  // Baseline: brute force over every primitive, single thread, a few rays.
  Rng rng(5);
  const int baseline_rays = 300;
  std::vector<Eigen::Vector3d> origins, dirs;
  for (int k = 0; k < baseline_rays; ++k) {
    const Eigen::Vector2d p = world->route[rng.uniform_int(world->route.size())].position_m;
    origins.emplace_back(p.x(), p.y(), 1.2);
    const double az = rng.uniform(0, 6.283185307179586), el = rng.uniform(-0.26, 0.26);
    dirs.emplace_back(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
  }
  auto t = Clock::now();
  double c0 = cpu_seconds();
  std::size_t agree = 0;
  for (int k = 0; k < baseline_rays; ++k) {
    const RayContext ray = ray_context(5, static_cast<std::uint64_t>(k), 0.0);
    const RayHit a = caster->cast_brute_force(origins[k], dirs[k], 100.0, ray);
    const RayHit b = caster->cast(origins[k], dirs[k], 100.0, ray);
    agree += a.hit == b.hit && (!a.hit || std::abs(a.range_m - b.range_m) < 1e-9);
  }
  const double brute_rate = baseline_rays / (cpu_seconds() - c0);
  t = Clock::now();
  c0 = cpu_seconds();
  volatile double sink = 0;
  for (int rep = 0; rep < 100; ++rep)
    for (int k = 0; k < baseline_rays; ++k)
      sink =
          sink + caster->cast(origins[k], dirs[k], 100.0, ray_context(5, static_cast<std::uint64_t>(k), 0.0)).range_m;
  const double grid_single = 100.0 * baseline_rays / (cpu_seconds() - c0);
  (void)t;
  std::printf(
      "single thread, per CPU-second: grid %.2f M rays/s, brute force (baseline) %.0f rays/s: grid is %.0fx faster; "
      "%zu/%d rays agree\n",
      grid_single * 1e-6, brute_rate, grid_single / brute_rate, agree, baseline_rays);

  if (survey) {
    SurveyConfig cfg;
    std::size_t chunks = 0;
    const double s0 = cpu_seconds();
    auto stats = arena.execute([&] {
      return run_survey(*caster, *world, cfg, [&](const std::vector<MapPoint>&) {
        ++chunks;
        return fleetmap::Status::Ok();
      });
    });
    if (!stats.ok()) {
      std::fprintf(stderr, "survey: %s\n", stats.status().to_string().c_str());
      return 1;
    }
    const double survey_cpu = cpu_seconds() - s0;
    std::printf(
        "survey (%s, %zu sweeps every %.1f m, voxel %.2f m): %zu rays, %zu returns -> %zu map points in %.1f s "
        "wall, %.1f CPU-s (%.2f M rays per CPU-second)\n",
        cfg.lidar.model.c_str(), stats->sweeps, cfg.sweep_spacing_m, cfg.voxel_m, stats->rays, stats->hits,
        stats->voxels, stats->elapsed_s, survey_cpu, stats->rays / survey_cpu * 1e-6);
  }
  return 0;
}
