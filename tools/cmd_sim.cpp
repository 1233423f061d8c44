// fleetmap sim: generate a simulated urban delivery-robot recording as a
// dataset directory (docs/dataset-format.md). A thin CLI over
// sim::run_simulation (tools/sim/dataset_simulation.hpp).
#include <cstdio>
#include <memory>
#include <optional>
#include <string>

#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/progress_reporter.hpp"
#include "tools/sim/dataset_simulation.hpp"

namespace fleetmap::tools {

namespace {

struct SimOptions {
  sim::SimulationSettings settings;
  double duration_s = 0.0;
  int laps = 0;
  bool no_actors = false;
  bool no_truth_scene = false;
  bool no_prior_map = false;
  bool no_compression = false;
  bool quiet = false;
  std::string regions_along;  // "S0,S1" route metres
  std::string style = "urban";
  double survey_range_m = 60.0;
  double survey_drift_m = 0.03;
  std::string survey_jitter = "0.01,0.05";  // "M,DEG"
};

Status run_sim(SimOptions& o) {
  sim::SimulationSettings& s = o.settings;
  FLEETMAP_ASSIGN_OR_RETURN(const sim::WorldStyle style, sim::parse_world_style(o.style));
  s.world = sim::world_config_for_style(style);
  if (!(o.survey_range_m >= 5.0 && o.survey_range_m <= 120.0))
    return InvalidArgument("--survey-range must be in [5, 120] m (the survey lidar reaches 120 m)");
  s.survey.max_range_m = o.survey_range_m;
  if (!(o.survey_drift_m >= 0.0 && o.survey_drift_m <= 1.0))
    return InvalidArgument("--survey-drift must be in [0, 1] m");
  s.survey.pose_drift_m = o.survey_drift_m;
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<double> jitter,
                            parse_number_list(o.survey_jitter, 2, 2, "--survey-jitter"));
  if (!(jitter[0] >= 0.0 && jitter[0] <= 1.0 && jitter[1] >= 0.0 && jitter[1] <= 5.0))
    return InvalidArgument("--survey-jitter needs M,DEG with 0 <= M <= 1 and 0 <= DEG <= 5");
  s.survey.pose_jitter_m = jitter[0];
  s.survey.pose_jitter_deg = jitter[1];
  if (o.duration_s < 0.0) return InvalidArgument("--duration must be >= 0");
  if (o.laps < 0) return InvalidArgument("--laps must be >= 0");
  if (s.corrupt_regions < 0 || s.changed_regions < 0 || s.vegetation_changes < 0)
    return InvalidArgument("--corrupt, --change and --vegetation-change must be >= 0");
  if (!o.regions_along.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const std::vector<double> ends,
                              parse_number_list(o.regions_along, 2, 2, "--regions-along"));
    if (!(ends[0] >= 0.0 && ends[1] > ends[0]))
      return InvalidArgument("--regions-along needs 0 <= S0 < S1 (route metres from the start)");
    s.scenario.stretch = {ends[0], ends[1]};
  }
  s.trajectory.duration_s = o.duration_s;
  s.trajectory.laps = o.laps;
  s.moving_actors = !o.no_actors;
  s.write_truth_scene = !o.no_truth_scene;
  s.write_prior_map = !o.no_prior_map;
  s.scan_encoding.compress = !o.no_compression;
  // Stage lines as they come, and on a terminal a progress line (rate, time
  // left) for the stage running; a stage line ends the progress line first.
  const bool quiet = o.quiet;
  std::optional<ProgressReporter> progress;
  std::string progress_stage;
  const auto say = [&](const std::string& line) {
    if (quiet) return;
    progress.reset();
    progress_stage.clear();
    std::fprintf(stderr, "sim: %s\n", line.c_str());
  };
  const auto stage_progress = [&](const char* stage, double done, double total) {
    if (quiet) return;
    if (progress_stage != stage) {
      progress.reset();
      progress.emplace(std::string("sim: ") + stage, "sweeps", total);
      progress_stage = stage;
    }
    progress->update(done);
  };
  Result<sim::SimulationReport> simulated = sim::run_simulation(s, say, stage_progress);
  progress.reset();
  FLEETMAP_ASSIGN_OR_RETURN(const sim::SimulationReport r, std::move(simulated));
  std::printf("dataset          %s\n", s.out_dir.c_str());
  std::printf("world            %s style; survey range %.0f m, pose drift %.3f m, jitter %.3f m / %.3f deg\n",
              sim::world_style_name(style), s.survey.max_range_m, s.survey.pose_drift_m, s.survey.pose_jitter_m,
              s.survey.pose_jitter_deg);
  std::printf("seeds            run %llu, world %llu\n", static_cast<unsigned long long>(s.seed),
              static_cast<unsigned long long>(s.world_seed));
  std::printf("run              %.1f s, %.0f m driven, %d lap(s) of %.0f m (%.0f s per lap, cruise %.2f m/s)\n",
              r.duration_s, r.distance_m, r.laps, r.lap_length_m, r.lap_time_s, r.cruise_speed_mps);
  std::printf("lidar            %zu scans, %llu points (%.0f per scan), scans.bin %.1f MB (%.2f B/point)\n", r.scans,
              static_cast<unsigned long long>(r.scan_points),
              r.scans ? static_cast<double>(r.scan_points) / static_cast<double>(r.scans) : 0.0,
              static_cast<double>(r.scan_bytes) / 1e6,
              r.scan_points ? static_cast<double>(r.scan_bytes) / static_cast<double>(r.scan_points) : 0.0);
  std::printf("imu / wheel      %zu / %zu samples\n", r.imu_samples, r.wheel_samples);
  std::printf("gnss             %zu fixes, %zu outages, %zu fixes with multipath\n", r.gnss_fixes, r.gnss_outages,
              r.gnss_multipath_fixes);
  std::printf("ground truth     %zu poses\n", r.ground_truth_poses);
  std::printf("prior map        %llu points\n", static_cast<unsigned long long>(r.prior_map_points));
  std::printf(
      "truth            %zu corrupted, %zu changed, %zu vegetation regions, %zu moving actors, current scene %llu "
      "points\n",
      r.corruptions, r.changes, r.vegetation_changes, r.actors, static_cast<unsigned long long>(r.truth_scene_points));
  std::printf("size             %.1f MB\n", static_cast<double>(r.dataset_bytes) / 1e6);
  std::printf("timing          ");
  for (const auto& t : r.timings) std::printf(" %s %.1f s (cpu %.1f s),", t.stage.c_str(), t.seconds, t.cpu_seconds);
  std::printf(" total %.1f s wall, %.1f s cpu\n", r.total_s, r.total_cpu_s);
  return Status::Ok();
}

}  // namespace

void add_sim_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<SimOptions>();
  CLI::App* cmd = app.add_subcommand("sim", "Simulate an urban delivery-robot run and write it as a dataset");
  sim::SimulationSettings& s = opts->settings;
  cmd->add_option("--out", s.out_dir, "Output dataset directory")->required();
  cmd->add_option("--seed", s.seed, "Run seed: sensor noise (default 1)");
  cmd->add_option("--world-seed", s.world_seed, "World seed: district, scenario regions, survey (default 1)");
  cmd->add_option("--style", opts->style,
                  "What stands on the blocks: urban (default), suburban, campus or industrial (docs/simulator.md)");
  cmd->add_option("--survey-range", opts->survey_range_m,
                  "Prior map cropped at this range (m) from the survey path (default 60)");
  cmd->add_option("--survey-drift", opts->survey_drift_m,
                  "Smooth pose drift of the survey that made the prior map, RMS metres (default 0.03; 0 = none)");
  cmd->add_option("--survey-jitter", opts->survey_jitter,
                  "M,DEG: per-sweep pose jitter of the survey, metres and degrees (default 0.01,0.05; 0,0 = none)");
  cmd->add_option("--duration", opts->duration_s, "Run length in seconds (default: the laps, about 800 s each)");
  cmd->add_option("--laps", opts->laps, "Laps of the loop (default 1, or as many as --duration needs)");
  cmd->add_option("--corrupt", s.corrupt_regions, "Map regions to corrupt (points removed or noise added)");
  cmd->add_option("--change", s.changed_regions, "World regions changed after the survey");
  cmd->add_option("--vegetation-change", s.vegetation_changes,
                  "World regions whose foliage changed after the survey (a hedge grew, trees lost their leaves); "
                  "truth/regions.json lists them under vegetation_changes");
  CLI::Option* along = cmd->add_option(
      "--regions-along", opts->regions_along,
      "S0,S1: place the --corrupt/--change regions within route metres S0..S1 (default: anywhere on the loop)");
  cmd->add_flag("--regions-in-run", s.regions_on_driven_stretch,
                "Place the regions on the stretch this run drives (from 60 m after the start to 30 m before the end "
                "of --duration), so a short run meets them all; runs sharing a world must share --duration")
      ->excludes(along);
  cmd->add_flag("--no-actors", opts->no_actors, "No moving cars or pedestrians in the scans");
  cmd->add_flag("--no-truth-scene", opts->no_truth_scene, "Skip truth/current_scene.pcd (saves a second survey)");
  cmd->add_flag("--no-prior-map", opts->no_prior_map,
                "Skip prior_map.pcd (saves the survey; for another run over a world already imported)");
  cmd->add_flag("--no-compression", opts->no_compression, "Store scans without zstd");
  cmd->add_option("--threads", s.max_threads, "Worker threads (default: all cores)");
  cmd->add_flag("--overwrite", s.overwrite, "Replace a dataset already in --out");
  cmd->add_flag("--quiet", opts->quiet, "No progress on stderr");
  cmd->callback([opts, &ctx] {
    const Status st = run_sim(*opts);
    if (!st.ok()) ctx.exit_code = report_failure("sim", st);
  });
}

}  // namespace fleetmap::tools
