// fleetmap eval: scores trajectories against a dataset's ground truth and
// prints the paper's Table I (mean / std of yaw, x, y errors) with the
// numbers beyond it; --out REPORT writes summary.json, report.md and the
// per-sample errors as CSV (errors_<name>.csv) for plotting.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "localizer/gnss_measurement.hpp"
#include "localizer/trajectory_evaluation.hpp"
#include "localizer/trajectory_io.hpp"
#include "tools/commands.hpp"
#include "tools/dataset/dataset_reader.hpp"

namespace fleetmap::tools {
namespace {

struct EvalOptions {
  std::string dataset;
  std::vector<std::string> trajectories;
  std::string out;
  bool json = false;
  bool base_frame = false;
  EvaluationSettings settings;
};

nlohmann::json to_json(const AxisStats& s) {
  return {{"mean", s.mean}, {"std", s.std}, {"rmse", s.rmse}, {"max_abs", s.max_abs}, {"p95_abs", s.p95_abs}};
}

nlohmann::json to_json(const TrajectoryMetrics& m, const std::string& file) {
  nlohmann::json status;
  for (int i = 0; i < 5; ++i) status[status_name(static_cast<LocalizerStatus>(i))] = m.status_counts[i];
  return {{"name", m.name},
          {"file", file},
          {"samples", m.samples},
          {"unmatched", m.unmatched},
          {"duration_s", m.duration_s},
          {"yaw_deg", to_json(m.yaw_deg)},
          {"x_m", to_json(m.x_m)},
          {"y_m", to_json(m.y_m)},
          {"z_m", to_json(m.z_m)},
          {"horizontal_m", to_json(m.horizontal_m)},
          {"ate_rmse_m", m.horizontal_m.rmse},
          {"max_error_m", m.horizontal_m.max_abs},
          {"p95_error_m", m.horizontal_m.p95_abs},
          {"within_0_1_m", m.within_0_1_m},
          {"within_0_3_m", m.within_0_3_m},
          {"diverged_fraction", m.diverged_fraction},
          {"divergences", m.alarm.divergences},
          {"alarms",
           {{"count", m.alarm.alarms},
            {"true", m.alarm.true_alarms},
            {"false", m.alarm.false_alarms},
            {"detected_divergences", m.alarm.detected_divergences},
            {"missed_divergences", m.alarm.missed_divergences},
            {"precision", m.alarm.precision},
            {"recall", m.alarm.recall}}},
          {"rpe", {{"delta_s", 0.0}, {"translation_rmse_m", m.rpe_translation_rmse_m},
                   {"rotation_rmse_deg", m.rpe_rotation_rmse_deg}, {"pairs", m.rpe_pairs}}},
          {"latency_ms", {{"median", m.latency_median_ms}, {"p95", m.latency_p95_ms}, {"max", m.latency_max_ms}}},
          {"path_length_m", m.path_length_m},
          {"drift", {{"percent", m.drift_percent}, {"rotation_deg_per_100m", m.drift_rotation_deg_per_100m},
                     {"segments", m.drift_segments}, {"endpoint_percent", m.endpoint_drift_percent}}},
          {"status_counts", status}};
}

std::string table(const std::vector<TrajectoryMetrics>& all) {
  std::string s;
  char line[512];
  std::snprintf(line, sizeof(line), "%-10s %8s %7s %8s %7s %8s %7s | %7s %7s %7s %6s %6s %4s %11s %8s %8s\n", "method",
                "mu_rot", "s_rot", "mu_x", "s_x", "mu_y", "s_y", "ATE", "max", "p95", "<0.1m", "<0.3m", "div",
                "alarm t/f/m", "RPE1s", "lat_ms");
  s += line;
  // Drift columns (KITTI segments, end point), appended to each line.
  s.pop_back();
  std::snprintf(line, sizeof(line), " %7s %7s\n", "drift%", "end%");
  s += line;
  for (const auto& m : all) {
    std::snprintf(line, sizeof(line),
                  "%-10s %8.3f %7.3f %8.3f %7.3f %8.3f %7.3f | %7.3f %7.3f %7.3f %6.3f %6.3f %4d %3d/%3d/%3d %8.3f %8.2f\n",
                  m.name.c_str(), m.yaw_deg.mean, m.yaw_deg.std, m.x_m.mean, m.x_m.std, m.y_m.mean, m.y_m.std,
                  m.horizontal_m.rmse, m.horizontal_m.max_abs, m.horizontal_m.p95_abs, m.within_0_1_m,
                  m.within_0_3_m, m.alarm.divergences, m.alarm.true_alarms, m.alarm.false_alarms,
                  m.alarm.missed_divergences, m.rpe_translation_rmse_m, m.latency_median_ms);
    s += line;
    s.pop_back();
    if (m.drift_segments > 0) {
      std::snprintf(line, sizeof(line), " %7.3f %7.3f\n", m.drift_percent, m.endpoint_drift_percent);
    } else {
      std::snprintf(line, sizeof(line), " %7s %7.3f\n", "-", m.endpoint_drift_percent);
    }
    s += line;
  }
  return s;
}

Status run_eval(EvalOptions o) {
  o.settings.base_frame = o.base_frame;
  FLEETMAP_RETURN_IF_ERROR(o.settings.validate());
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(o.dataset));
  const std::vector<PoseStamped>& truth = reader.ground_truth();
  if (truth.size() < 2) return FailedPrecondition(o.dataset + " has no ground truth to evaluate against");

  std::vector<TrajectoryMetrics> metrics;
  std::vector<std::vector<ErrorSample>> samples;
  nlohmann::json summary = nlohmann::json::array();
  for (const std::string& path : o.trajectories) {
    FLEETMAP_ASSIGN_OR_RETURN(Trajectory traj, read_trajectory(path));
    std::string name = traj.method.empty() ? std::filesystem::path(path).stem().string() : traj.method;
    std::vector<ErrorSample> s;
    auto m = evaluate_trajectory(name, traj.poses, truth, o.settings, &s);
    if (!m.ok()) return m.status().with_context(path);
    auto j = to_json(*m, path);
    j["rpe"]["delta_s"] = o.settings.rpe_delta_s;
    summary.push_back(j);
    metrics.push_back(*m);
    samples.push_back(std::move(s));
  }

  // The receiver's own error, as the paper discusses it (bias, spread).
  nlohmann::json gnss_json;
  std::optional<GnssErrorReport> gnss_report;
  if (!reader.gnss().empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(reader.metadata().origin));
    std::vector<PoseEstimate> fixes;
    for (const GnssFix& f : reader.gnss()) {
      auto m = to_map_frame(f, frame);
      if (!m.ok()) continue;
      PoseEstimate e;
      e.stamp_s = m->stamp_s;
      e.position_m = m->antenna_map_m;
      e.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(m->yaw_rad.value_or(0.0), Eigen::Vector3d::UnitZ()));
      fixes.push_back(e);
    }
    EvaluationSettings gs = o.settings;
    gs.skip_initial_s = 0.0;
    auto r = evaluate_gnss(fixes, truth, gs);
    if (r.ok()) {
      gnss_report = *r;
      gnss_json = {{"fixes", r->fixes},
                   {"x_m", to_json(r->x_m)},
                   {"y_m", to_json(r->y_m)},
                   {"horizontal_m", to_json(r->horizontal_m)},
                   {"heading_deg", to_json(r->heading_deg)},
                   {"histogram_bin_m", r->bin_width_m},
                   {"histogram", r->histogram}};
    }
  }

  nlohmann::json report = {{"dataset", o.dataset},
                           {"frame", o.base_frame ? "base" : "map"},
                           {"divergence_m", o.settings.divergence_m},
                           {"trajectories", summary},
                           {"gnss_receiver", gnss_json}};
  const std::string text = table(metrics);
  if (o.json) {
    std::printf("%s\n", report.dump(2).c_str());
  } else {
    std::printf("errors in the %s frame (estimate - truth); rot in degrees, x/y/ATE/max/p95/RPE in metres\n%s",
                o.base_frame ? "base" : "map", text.c_str());
    if (gnss_report) {
      std::printf("gnss receiver: %zu fixes, x %.3f +- %.3f m, y %.3f +- %.3f m, heading %.3f +- %.3f deg\n",
                  gnss_report->fixes, gnss_report->x_m.mean, gnss_report->x_m.std, gnss_report->y_m.mean,
                  gnss_report->y_m.std, gnss_report->heading_deg.mean, gnss_report->heading_deg.std);
    }
  }
  if (!o.out.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.out, ec);
    if (ec) return InvalidArgument("cannot create report directory " + o.out + ": " + ec.message());
    std::ofstream(o.out + "/summary.json") << report.dump(2) << "\n";
    std::ofstream md(o.out + "/report.md");
    md << "# fleetmap localization report\n\nDataset: `" << o.dataset << "`; errors in the "
       << (o.base_frame ? "base" : "map") << " frame, estimate − truth.\n\n```\n" << text << "```\n";
    if (gnss_report) {
      md << "\nGNSS receiver: " << gnss_report->fixes << " fixes; mean error x " << gnss_report->x_m.mean << " m, y "
         << gnss_report->y_m.mean << " m; horizontal RMSE " << gnss_report->horizontal_m.rmse << " m.\n";
      std::ofstream h(o.out + "/gnss_histogram.csv");
      h << "bin_start_m,count\n";
      for (std::size_t i = 0; i < gnss_report->histogram.size(); ++i) {
        h << i * gnss_report->bin_width_m << "," << gnss_report->histogram[i] << "\n";
      }
    }
    for (std::size_t k = 0; k < metrics.size(); ++k) {
      std::string safe = metrics[k].name;
      for (char& c : safe) {
        if (c == '+') c = 'p';
        if (c == '/' || c == ' ') c = '_';
      }
      std::ofstream e(o.out + "/errors_" + safe + ".csv");
      e << "t,ex,ey,ez,eyaw_deg,horizontal,status,alarm,x,y,gt_x,gt_y\n";
      char line[320];
      for (const ErrorSample& s : samples[k]) {
        std::snprintf(line, sizeof(line), "%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%s,%d,%.3f,%.3f,%.3f,%.3f\n", s.stamp_s,
                      s.ex_m, s.ey_m, s.ez_m, s.eyaw_deg, s.horizontal_m, status_name(s.status), s.alarm ? 1 : 0,
                      s.x_m, s.y_m, s.truth_x_m, s.truth_y_m);
        e << line;
      }
    }
  }
  return Status::Ok();
}

}  // namespace

void add_eval_command(CLI::App& app, CommandContext& ctx) {
  auto o = std::make_shared<EvalOptions>();
  CLI::App* cmd = app.add_subcommand("eval", "Score trajectories against a dataset's ground truth (Table I and more)");
  cmd->add_option("--dataset", o->dataset, "Dataset directory (its ground truth and GNSS)")->required();
  cmd->add_option("trajectories", o->trajectories, "Trajectory files (fleetmap CSV or TUM)")->required();
  cmd->add_option("--out", o->out, "Report directory: summary.json, report.md, errors_<name>.csv");
  cmd->add_flag("--json", o->json, "Print the report as JSON");
  cmd->add_flag("--base-frame", o->base_frame, "Errors along/across the true heading instead of east/north");
  cmd->add_option("--divergence-m", o->settings.divergence_m, "Horizontal error that counts as a divergence");
  cmd->add_option("--recovered-m", o->settings.recovered_m, "Error below which a divergence has ended");
  cmd->add_option("--alarm-window", o->settings.alarm_window_s, "Seconds around a divergence an alarm may fire");
  cmd->add_option("--skip-initial", o->settings.skip_initial_s, "Seconds at the start not scored");
  cmd->callback([o, &ctx] {
    const Status s = run_eval(*o);
    if (!s.ok()) ctx.exit_code = report_failure("eval", s);
  });
}

}  // namespace fleetmap::tools
