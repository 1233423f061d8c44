#include "tools/sim/dataset_simulation.hpp"

#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "mapserver/map_frame.hpp"
#include "tools/dataset/csv_table.hpp"
#include "tools/dataset/dataset_writer.hpp"
#include "tools/dataset/pcd_io.hpp"
#include "tools/dataset/sensor_csv.hpp"
#include "tools/dataset/stamp_ns.hpp"
#include "tools/sim/random.hpp"

namespace fleetmap::sim {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

double process_cpu_s() {
  timespec ts{};
  ::clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

Eigen::Isometry3d translation_only(const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = t;
  return T;
}

dataset::Extrinsic to_extrinsic(const Eigen::Isometry3d& T) {
  dataset::Extrinsic e;
  e.translation_m = T.translation();
  e.rotation = Eigen::Quaterniond(T.linear()).normalized();
  return e;
}

// Streams survey chunks into a PCD cloud, dropping the survey's own fields.
// Point by point through PcdWriter's own buffer, so no per-chunk allocation.
MapPointSink pcd_sink(PcdWriter& writer) {
  return [&writer](const std::vector<MapPoint>& chunk) {
    for (const MapPoint& p : chunk) {
      const SourcePoint point{p.x_m, p.y_m, p.z_m, p.intensity};
      FLEETMAP_RETURN_IF_ERROR(writer.write(&point, 1));
    }
    return Status::Ok();
  };
}

// Simulators for the sweeps in flight. A worker thread that waits inside one
// sweep's nested parallel loop may pick up another sweep, so simulators are
// checked out of a pool rather than kept per thread.
class SimulatorPool {
 public:
  explicit SimulatorPool(LidarConfig config) : config_(std::move(config)) {}
  std::unique_ptr<LidarSimulator> acquire() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (free_.empty()) return std::make_unique<LidarSimulator>(config_);
    auto sim = std::move(free_.back());
    free_.pop_back();
    return sim;
  }
  void release(std::unique_ptr<LidarSimulator> sim) {
    std::lock_guard<std::mutex> lock(mutex_);
    free_.push_back(std::move(sim));
  }

 private:
  LidarConfig config_;
  std::mutex mutex_;
  std::vector<std::unique_ptr<LidarSimulator>> free_;
};

std::uint64_t directory_bytes(const std::string& dir) {
  std::uint64_t total = 0;
  std::error_code ec;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir, ec)) {
    if (entry.is_regular_file(ec)) total += entry.file_size(ec);
  }
  return total;
}

dataset::LidarRingModel ring_model_of(const LidarConfig& lidar) {
  dataset::LidarRingModel m;
  m.model = lidar.model;
  m.elevations_deg = lidar.beam_elevations_deg;
  m.azimuth_resolution_deg = lidar.azimuth_step_deg();
  m.min_range_m = lidar.min_range_m;
  m.max_range_m = lidar.max_range_m;
  m.sweep_period_s = lidar.sweep_period_s();
  return m;
}

}  // namespace

Result<RouteStretch> driven_route_stretch(const World& world, const TrajectoryConfig& trajectory_config,
                                          double start_clearance_m, double exit_m) {
  if (!(start_clearance_m >= 0.0 && exit_m >= 0.0)) return InvalidArgument("sim: negative stretch margins");
  FLEETMAP_ASSIGN_OR_RETURN(const Trajectory trajectory, Trajectory::build(world, trajectory_config));
  const double length = world.route_length_m;
  RouteStretch stretch;
  stretch.from_m = start_clearance_m;
  // Past a lap the robot has seen the whole loop; the end of the loop keeps
  // make_scenario's usual half clearance before the start.
  stretch.to_m = std::min(trajectory.distance_m() - exit_m, length - 0.5 * start_clearance_m);
  if (stretch.empty()) {
    char message[200];
    std::snprintf(message, sizeof message,
                  "sim: the run drives %.0f m, too little for regions after %.0f m from the start and %.0f m before "
                  "its end (drive longer)",
                  trajectory.distance_m(), start_clearance_m, exit_m);
    return InvalidArgument(message);
  }
  return stretch;
}

Result<SimulationReport> run_simulation(const SimulationSettings& s, const ProgressFunction& progress,
                                        const StageProgressFunction& stage_progress) {
  auto say = [&](const std::string& line) {
    if (progress) progress(line);
  };
  const auto t_total = Clock::now();
  const double cpu_total = process_cpu_s();
  double cpu_mark = cpu_total;
  SimulationReport report;
  auto stage = [&](const char* name, Clock::time_point start) {
    const double cpu_now = process_cpu_s();
    report.timings.push_back({name, seconds_since(start), cpu_now - cpu_mark});
    cpu_mark = cpu_now;
    char line[160];
    std::snprintf(line, sizeof line, "%s: %.1f s wall, %.1f s cpu", name, report.timings.back().seconds,
                  report.timings.back().cpu_seconds);
    say(line);
  };
  if (s.out_dir.empty()) return InvalidArgument("sim: no output directory");
  FLEETMAP_RETURN_IF_ERROR(validate(s.imu));
  FLEETMAP_RETURN_IF_ERROR(validate(s.gnss));
  FLEETMAP_RETURN_IF_ERROR(validate(s.wheel));
  FLEETMAP_RETURN_IF_ERROR(validate(s.lidar));
  FLEETMAP_ASSIGN_OR_RETURN(const MapFrame frame, MapFrame::create(s.origin));
  const int threads =
      s.max_threads > 0 ? s.max_threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  tbb::task_arena arena(threads);

  // World and scenario: functions of the world seed and the switches only.
  auto t0 = Clock::now();
  WorldConfig world_config = s.world;
  world_config.seed = s.world_seed;
  FLEETMAP_ASSIGN_OR_RETURN(const World surveyed_world, generate_world(world_config));
  ScenarioConfig scenario_config = s.scenario;
  scenario_config.seed = derive_seed(s.world_seed, 0x5343454e /* "SCEN" */);
  scenario_config.corrupt_count = s.corrupt_regions;
  scenario_config.change_count = s.changed_regions;
  scenario_config.vegetation_change_count = s.vegetation_changes;
  const int region_count = s.corrupt_regions + s.changed_regions + s.vegetation_changes;
  scenario_config.moving_actors = s.moving_actors;
  if (s.regions_on_driven_stretch && scenario_config.stretch.empty() && region_count > 0) {
    FLEETMAP_ASSIGN_OR_RETURN(
        scenario_config.stretch,
        driven_route_stretch(surveyed_world, s.trajectory, scenario_config.start_clearance_m, s.driven_stretch_exit_m));
  }
  FLEETMAP_ASSIGN_OR_RETURN(const Scenario scenario, make_scenario(surveyed_world, scenario_config));
  Result<RayCaster> survey_scene = arena.execute([&] { return RayCaster::build(surveyed_world); });
  if (!survey_scene.ok()) return survey_scene.status();
  Result<RayCaster> current_scene = arena.execute([&] { return RayCaster::build(scenario.current_world); });
  if (!current_scene.ok()) return current_scene.status();
  report.corruptions = scenario.corruptions.size();
  report.changes = scenario.changes.size();
  report.vegetation_changes = scenario.vegetation_changes.size();
  report.actors = scenario.actors.size();
  stage("world", t0);

  // Trajectory.
  t0 = Clock::now();
  FLEETMAP_ASSIGN_OR_RETURN(const Trajectory trajectory, Trajectory::build(scenario.current_world, s.trajectory));
  report.duration_s = trajectory.duration_s();
  report.distance_m = trajectory.distance_m();
  report.lap_length_m = trajectory.lap_length_m();
  report.lap_time_s = trajectory.lap_time_s();
  report.cruise_speed_mps = trajectory.cruise_speed_mps();
  // Laps actually driven (the trajectory may plan more and be cut by the duration).
  report.laps = std::max(1, static_cast<int>(std::ceil(trajectory.distance_m() / trajectory.lap_length_m() - 1e-3)));

  // The dataset and its metadata.
  const Eigen::Isometry3d T_base_lidar = translation_only(s.lidar_in_base_m);
  const Eigen::Isometry3d T_base_imu = translation_only(s.imu_in_base_m);
  dataset::DatasetMetadata meta;
  meta.description = "fleetmap simulated urban delivery loop: world seed " + std::to_string(s.world_seed) +
                     ", run seed " + std::to_string(s.seed) + ", " + std::to_string(report.laps) + " lap(s) of a " +
                     std::to_string(static_cast<int>(std::lround(trajectory.lap_length_m()))) + " m loop, " +
                     std::to_string(s.corrupt_regions) + " corrupted map region(s), " +
                     std::to_string(s.changed_regions) + " changed world region(s), moving actors " +
                     (s.moving_actors ? "on" : "off");
  if (s.vegetation_changes > 0)
    meta.description += ", " + std::to_string(s.vegetation_changes) + " vegetation change(s)";
  if (s.world.style != WorldStyle::kUrban)
    meta.description += std::string(", ") + world_style_name(s.world.style) + " style";
  if (!scenario_config.stretch.empty() && region_count > 0) {
    // Only then: the default description (and so the default bytes) stay as they were.
    char stretch[96];
    std::snprintf(stretch, sizeof stretch, ", regions within route metres %.0f - %.0f", scenario_config.stretch.from_m,
                  scenario_config.stretch.to_m);
    meta.description += stretch;
  }
  meta.origin = s.origin;
  meta.start_unix_s = 1546300800.0;  // fixed (2019-01-01, the JDD challenge): same bytes every run
  meta.duration_s = trajectory.duration_s();
  meta.rates = {s.lidar.rotation_rate_hz, s.imu.rate_hz, s.gnss.rate_hz, s.wheel.rate_hz, s.ground_truth_rate_hz};
  meta.lidar_to_base = to_extrinsic(T_base_lidar);
  meta.imu_to_base = to_extrinsic(T_base_imu);
  meta.lidar = ring_model_of(s.lidar);
  for (const auto& [k, v] : imu_noise_parameters(s.imu)) meta.noise["imu"][k] = v;
  for (const auto& [k, v] : gnss_noise_parameters(s.gnss)) meta.noise["gnss"][k] = v;
  for (const auto& [k, v] : wheel_noise_parameters(s.wheel)) meta.noise["wheel"][k] = v;
  meta.noise["lidar"]["range_noise_std_m"] = s.lidar.range_noise_std_m;
  meta.noise["lidar"]["dropout_probability"] = s.lidar.dropout_probability;
  meta.noise["lidar"]["intensity_noise_fraction"] = s.lidar.intensity_noise_fraction;
  // The prior map's survey: its own sensor, range crop and pose error.
  meta.noise["survey"]["range_noise_std_m"] = s.survey.lidar.range_noise_std_m;
  meta.noise["survey"]["max_range_m"] = std::min(s.survey.max_range_m, s.survey.lidar.max_range_m);
  meta.noise["survey"]["pose_drift_m"] = s.survey.pose_drift_m;
  meta.noise["survey"]["pose_jitter_m"] = s.survey.pose_jitter_m;
  meta.noise["survey"]["pose_jitter_deg"] = s.survey.pose_jitter_deg;
  meta.scenario.simulated = true;
  meta.scenario.seed = s.seed;
  meta.scenario.world_seed = s.world_seed;
  meta.scenario.laps = report.laps;
  meta.scenario.corrupt_regions = static_cast<int>(scenario.corruptions.size());
  meta.scenario.changed_regions = static_cast<int>(scenario.changes.size());
  meta.scenario.actors = s.moving_actors;
  meta.scenario.route_length_m = trajectory.lap_length_m();
  dataset::DatasetWriterOptions writer_options;
  writer_options.overwrite = s.overwrite;
  writer_options.scan_encoding = s.scan_encoding;
  FLEETMAP_ASSIGN_OR_RETURN(dataset::DatasetWriter writer,
                            dataset::DatasetWriter::create(s.out_dir, meta, writer_options));
  stage("trajectory", t0);

  // Proprioceptive sensors, GNSS and ground truth (cheap, serial, seeded).
  t0 = Clock::now();
  const ImuSimulation imu = simulate_imu(trajectory, T_base_imu, s.imu, s.seed);
  for (const ImuSample& m : imu.samples) FLEETMAP_RETURN_IF_ERROR(writer.add(m));
  const GnssSimulation gnss = simulate_gnss(trajectory, scenario.current_world, frame, s.gnss, s.seed);
  for (const GnssFix& m : gnss.fixes) FLEETMAP_RETURN_IF_ERROR(writer.add(m));
  const std::vector<WheelSpeed> wheel = simulate_wheel(trajectory, s.wheel, s.seed);
  for (const WheelSpeed& m : wheel) FLEETMAP_RETURN_IF_ERROR(writer.add(m));
  const std::vector<PoseStamped> truth = trajectory.sample(s.ground_truth_rate_hz);
  for (const PoseStamped& p : truth) FLEETMAP_RETURN_IF_ERROR(writer.add_ground_truth(p));
  report.imu_samples = imu.samples.size();
  report.gnss_fixes = gnss.fixes.size();
  report.gnss_outages = gnss.outages_s.size();
  report.wheel_samples = wheel.size();
  report.ground_truth_poses = truth.size();
  {
    using dataset::CsvColumn;
    FLEETMAP_ASSIGN_OR_RETURN(
        dataset::CsvWriter bias_csv,
        dataset::CsvWriter::create(writer.path(dataset::files::kTruthImuBias), dataset::truth_imu_bias_columns()));
    for (const ImuBiasSample& b : imu.biases) {
      const double row[7] = {b.stamp_s,
                             b.gyro_bias_radps.x(),
                             b.gyro_bias_radps.y(),
                             b.gyro_bias_radps.z(),
                             b.accel_bias_mps2.x(),
                             b.accel_bias_mps2.y(),
                             b.accel_bias_mps2.z()};
      FLEETMAP_RETURN_IF_ERROR(bias_csv.append(row));
    }
    FLEETMAP_RETURN_IF_ERROR(bias_csv.finish());
    FLEETMAP_ASSIGN_OR_RETURN(
        dataset::CsvWriter err_csv,
        dataset::CsvWriter::create(writer.path(dataset::files::kTruthGnssError), dataset::truth_gnss_error_columns()));
    for (const GnssErrorSample& e : gnss.errors) {
      const double row[7] = {e.stamp_s,
                             e.error_enu_m.x(),
                             e.error_enu_m.y(),
                             e.error_enu_m.z(),
                             e.heading_error_rad,
                             e.multipath ? 1.0 : 0.0,
                             e.near_tall_building ? 1.0 : 0.0};
      FLEETMAP_RETURN_IF_ERROR(err_csv.append(row));
      if (e.multipath) ++report.gnss_multipath_fixes;
    }
    FLEETMAP_RETURN_IF_ERROR(err_csv.finish());
  }
  stage("imu_gnss_wheel_truth", t0);

  // Lidar sweeps: simulated in parallel (each with its own seed), encoded in
  // parallel, written in order.
  t0 = Clock::now();
  const double period = s.lidar.sweep_period_s();
  const std::int64_t period_ns = dataset::period_ns(s.lidar.rotation_rate_hz);  // sweeps on an integer-ns clock
  const auto sweep_count = static_cast<std::size_t>(std::floor((trajectory.duration_s() - period) / period + 1e-9)) + 1;
  const std::uint64_t lidar_seed = derive_seed(s.seed, 0x4c494452 /* "LIDR" */);
  SimulatorPool pool(s.lidar);
  Status sweep_status;
  std::mutex status_mutex;
  const dataset::ScanQuantization quantization = writer.scan_quantization();
  const dataset::ScanEncodeOptions encode_options = writer.scan_options();
  struct SweepJob {
    std::size_t index = 0;
    Result<std::string> record = Status(StatusCode::kInternal, "not run");
  };
  std::size_t next_sweep = 0;
  auto fail = [&](const Status& st) {
    std::lock_guard<std::mutex> lock(status_mutex);
    if (sweep_status.ok()) sweep_status = st;
  };
  arena.execute([&] {
    tbb::parallel_pipeline(
        static_cast<std::size_t>(2 * threads),
        tbb::make_filter<void, std::size_t>(tbb::filter_mode::serial_in_order,
                                            [&](tbb::flow_control& fc) -> std::size_t {
                                              if (next_sweep >= sweep_count || !sweep_status.ok()) {
                                                fc.stop();
                                                return 0;
                                              }
                                              return next_sweep++;
                                            }) &
            tbb::make_filter<std::size_t, std::shared_ptr<SweepJob>>(
                tbb::filter_mode::parallel,
                [&](std::size_t i) {
                  auto job = std::make_shared<SweepJob>();
                  job->index = i;
                  std::unique_ptr<LidarSimulator> sim = pool.acquire();
                  LidarScan scan;
                  const double stamp = dataset::seconds_from_ns(static_cast<std::int64_t>(i) * period_ns);
                  sim->simulate(
                      *current_scene, &scenario.current_world, scenario.actors.empty() ? nullptr : &scenario.actors,
                      [&](double t) { return trajectory.T_map_base(t) * T_base_lidar; }, stamp,
                      derive_seed(lidar_seed, i), scan);
                  pool.release(std::move(sim));
                  job->record =
                      dataset::encode_scan_record(scan, static_cast<std::uint32_t>(i), quantization, encode_options);
                  return job;
                }) &
            tbb::make_filter<std::shared_ptr<SweepJob>, void>(
                tbb::filter_mode::serial_in_order, [&](const std::shared_ptr<SweepJob>& job) {
                  if (!sweep_status.ok()) return;
                  if (!job->record.ok()) return fail(job->record.status());
                  Status st = writer.add_encoded_scan(*job->record);
                  if (!st.ok()) return fail(st);
                  if (stage_progress) stage_progress("lidar", static_cast<double>(job->index + 1), sweep_count);
                  if (job->index % 500 == 0)
                    say("lidar: sweep " + std::to_string(job->index) + " / " + std::to_string(sweep_count));
                }));
  });
  FLEETMAP_RETURN_IF_ERROR(sweep_status);
  report.scans = sweep_count;
  report.scan_points = writer.scan_points();
  report.scan_bytes = writer.scan_bytes();
  stage("lidar", t0);

  // Prior map: the survey of the world as it was, with the map corruptions.
  t0 = Clock::now();
  SurveyConfig survey_config = s.survey;
  survey_config.seed = derive_seed(s.world_seed, 0x53555256 /* "SURV" */);
  if (s.write_prior_map) {
    FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<PcdWriter> map_writer,
                              PcdWriter::create(writer.path(dataset::files::kPriorMap), dataset::cloud_pcd_settings()));
    const MapCorruptor corruptor(scenario.corruptions, scenario_config);
    Result<SurveyStats> stats = arena.execute([&] {
      return run_survey(*survey_scene, surveyed_world, survey_config, corruptor.wrap(pcd_sink(*map_writer)),
                        [&](std::size_t done, std::size_t total) {
                          if (stage_progress)
                            stage_progress("survey", static_cast<double>(done), static_cast<double>(total));
                        });
    });
    if (!stats.ok()) return stats.status();
    FLEETMAP_RETURN_IF_ERROR(pcd_sink(*map_writer)(corruptor.spurious_points()));
    report.prior_map_points = map_writer->points_written();
    FLEETMAP_RETURN_IF_ERROR(map_writer->finish());
    // Where the survey saw from: what the map's absence of points can be trusted for.
    FLEETMAP_ASSIGN_OR_RETURN(const std::vector<SurveyViewpoint> viewpoints,
                              survey_viewpoints(surveyed_world, survey_config));
    FLEETMAP_RETURN_IF_ERROR(SurveyViewpoints::write_csv(writer.path(dataset::files::kPriorMapViewpoints), viewpoints));
  }
  stage("survey", t0);

  // Truth: the regions and the dense cloud of the scene as it is now.
  t0 = Clock::now();
  FLEETMAP_RETURN_IF_ERROR(writer.write_truth_regions(scenario_truth_to_json(scenario).dump(2) + "\n"));
  if (s.write_truth_scene) {
    FLEETMAP_ASSIGN_OR_RETURN(
        std::unique_ptr<PcdWriter> scene_writer,
        PcdWriter::create(writer.path(dataset::files::kTruthScene), dataset::cloud_pcd_settings()));
    // The scene as it is: the same survey (sensor, range, draws) from the true poses.
    SurveyConfig exact_config = survey_config;
    exact_config.pose_drift_m = exact_config.pose_jitter_m = exact_config.pose_jitter_deg = 0.0;
    Result<SurveyStats> stats = arena.execute([&] {
      return run_survey(*current_scene, scenario.current_world, exact_config, pcd_sink(*scene_writer),
                        [&](std::size_t done, std::size_t total) {
                          if (stage_progress)
                            stage_progress("truth scene", static_cast<double>(done), static_cast<double>(total));
                        });
    });
    if (!stats.ok()) return stats.status();
    report.truth_scene_points = scene_writer->points_written();
    FLEETMAP_RETURN_IF_ERROR(scene_writer->finish());
  }
  FLEETMAP_RETURN_IF_ERROR(writer.finish());
  stage("truth", t0);

  report.dataset_bytes = directory_bytes(s.out_dir);
  report.total_s = seconds_since(t_total);
  report.total_cpu_s = process_cpu_s() - cpu_total;
  return report;
}

}  // namespace fleetmap::sim
