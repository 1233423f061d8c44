// fleetmap eval-tiles: localization error inside given tiles against the
// rest of the route (the "second pass" check after a repair); with --db and
// --reference, the tiles' stored heads against the world as it is (mean
// distance to the reference surface, completeness) and their seam step to
// valid neighbours:
//
//   fleetmap eval-tiles --db MAP.db --tiles IX,IY;... --reference DIR/truth/current_scene.pcd
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "localizer/trajectory_evaluation.hpp"
#include "localizer/trajectory_io.hpp"
#include "mapserver/store_tile_source.hpp"
#include "repair/cloud_accuracy.hpp"
#include "repair/repair_validation.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/repair_inputs.hpp"

namespace fleetmap::tools {
namespace {

// Localization error inside the given tiles vs everywhere else.
struct EvalTilesOptions {
  std::string dataset;
  std::string trajectory;
  std::string tiles;
  std::string exclude;   // tiles counted in neither group (e.g. other broken ones)
  std::string baseline;  // the same run localized on the map before the damage
  double skip_initial_s = 10.0;
  double tile_size_m = 20.0;
  bool json = false;
  // Map accuracy of the tiles' heads against a reference cloud.
  std::string db;
  std::string map = "default";
  std::string reference;
};

// Each tile's head (what the fleet is served) against the reference cloud
// (repair/cloud_accuracy.hpp), plus the seam step to its valid neighbours.
Result<nlohmann::json> eval_tile_clouds(const EvalTilesOptions& o, const std::vector<TileKey>& keys) {
  FLEETMAP_ASSIGN_OR_RETURN(auto opened, open_store_uri(o.db, /*create=*/false));
  std::shared_ptr<TileStore> store = std::move(opened);
  FLEETMAP_ASSIGN_OR_RETURN(auto source, StoreTileSource::open(store, o.map));
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(source->map().tile_size_m));
  FLEETMAP_ASSIGN_OR_RETURN(auto reference, read_cloud(o.reference));
  const std::set<TileKey> listed(keys.begin(), keys.end());
  std::set<TileKey> excluded = listed;
  FLEETMAP_ASSIGN_OR_RETURN(auto flagged, store->list_validity(source->map().id, /*flagged_only=*/true));
  for (const TileValidity& v : flagged) excluded.insert(v.key);
  RepairValidationSettings seam_settings;
  nlohmann::json out = nlohmann::json::array();
  for (const TileKey& k : keys) {
    nlohmann::json tj = {{"key", {k.ix, k.iy}}};
    auto tile = source->fetch(k);
    if (!tile.ok()) {
      tj["error"] = tile.status().to_string();
      out.push_back(tj);
      continue;
    }
    tj["version"] = (*tile)->info.version;
    TileCloud cloud = (*tile)->cloud;
    cloud.key = k;
    tj["points"] = cloud.points.size();
    auto acc = measure_cloud_accuracy(cloud, grid, reference);
    if (acc.ok()) {
      tj["truth"] = {{"mean_m", acc->mean_m},
                     {"median_m", acc->median_m},
                     {"p90_m", acc->p90_m},
                     {"mean_point_m", acc->mean_point_m},
                     {"mean_offset_m", {acc->mean_offset_m.x(), acc->mean_offset_m.y(), acc->mean_offset_m.z()}},
                     {"completeness", acc->completeness}};
    } else {
      tj["truth"] = {{"error", acc.status().to_string()}};
    }
    double step = 0.0;
    std::size_t seam_points = 0;
    for (const TileKey n :
         {TileKey{k.ix + 1, k.iy}, TileKey{k.ix - 1, k.iy}, TileKey{k.ix, k.iy + 1}, TileKey{k.ix, k.iy - 1}}) {
      if (excluded.count(n)) continue;
      auto nt = source->fetch(n);
      if (!nt.ok()) continue;
      TileCloud neighbour = (*nt)->cloud;
      neighbour.key = n;
      const SeamFigures f = measure_seam(cloud, neighbour, grid, seam_settings);
      if (f.points == 0) continue;
      step = std::max(step, f.median_abs_m);
      seam_points += f.points;
    }
    tj["seam_step_m"] = step;
    tj["seam_points"] = seam_points;
    out.push_back(tj);
  }
  return out;
}

Status run_eval_tiles(const EvalTilesOptions& o) {
  if (o.trajectory.empty() && o.db.empty()) return InvalidArgument("give --trajectory, or --db with --reference");
  if (o.db.empty() != o.reference.empty()) return InvalidArgument("--db and --reference go together");
  if (o.trajectory.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileKey> keys, parse_tile_list(o.tiles));
    FLEETMAP_ASSIGN_OR_RETURN(nlohmann::json tiles, eval_tile_clouds(o, keys));
    if (o.json) {
      std::cout << nlohmann::json{{"tiles", tiles}}.dump(2) << "\n";
      return Status::Ok();
    }
    for (const auto& t : tiles) {
      std::printf("tile %d,%d", t["key"][0].get<int>(), t["key"][1].get<int>());
      if (t.contains("error")) {
        std::printf("  %s\n", t["error"].get<std::string>().c_str());
        continue;
      }
      std::printf(" v%lld %7zu pts", static_cast<long long>(t["version"].get<std::int64_t>()),
                  t["points"].get<std::size_t>());
      const auto& a = t["truth"];
      if (a.contains("mean_m")) {
        std::printf("  truth mean %.3f m (to points %.3f) median %.3f offset %+.3f %+.3f %+.3f compl %.2f",
                    a["mean_m"].get<double>(), a["mean_point_m"].get<double>(), a["median_m"].get<double>(),
                    a["mean_offset_m"][0].get<double>(), a["mean_offset_m"][1].get<double>(),
                    a["mean_offset_m"][2].get<double>(), a["completeness"].get<double>());
      } else {
        std::printf("  truth: %s", a["error"].get<std::string>().c_str());
      }
      std::printf("  seam %.3f m (%zu pts)\n", t["seam_step_m"].get<double>(), t["seam_points"].get<std::size_t>());
    }
    return Status::Ok();
  }
  if (o.dataset.empty()) return InvalidArgument("--trajectory needs --dataset (its ground truth)");
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(o.dataset));
  if (reader.ground_truth().empty()) return FailedPrecondition(o.dataset + " has no ground truth");
  FLEETMAP_ASSIGN_OR_RETURN(Trajectory trajectory, read_trajectory(o.trajectory));
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileKey> inside_keys, parse_tile_list(o.tiles));
  std::set<TileKey> inside(inside_keys.begin(), inside_keys.end()), excluded;
  if (!o.exclude.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(auto ex, parse_tile_list(o.exclude));
    excluded.insert(ex.begin(), ex.end());
  }
  // Tiles only label where the robot truly was.
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(o.tile_size_m));
  struct Acc {
    std::size_t n = 0;
    double sx = 0, sy = 0, sxx = 0, syy = 0, max_h = 0;
  };
  // The error of a trajectory against the run's ground truth, inside the
  // tiles and everywhere else.
  const auto accumulate = [&](const Trajectory& traj, Acc& in, Acc& out) {
    const double t0 = traj.poses.empty() ? 0.0 : traj.poses.front().stamp_s;
    for (const PoseEstimate& e : traj.poses) {
      if (e.stamp_s < t0 + o.skip_initial_s) continue;
      PoseStamped truth;
      if (!interpolate_truth(reader.ground_truth(), e.stamp_s, 0.1, truth)) continue;
      const auto key = grid.key_of(truth.position_m.x(), truth.position_m.y());
      if (!key || excluded.count(*key)) continue;
      Acc& a = inside.count(*key) ? in : out;
      const double ex = e.position_m.x() - truth.position_m.x();
      const double ey = e.position_m.y() - truth.position_m.y();
      ++a.n;
      a.sx += ex;
      a.sy += ey;
      a.sxx += ex * ex;
      a.syy += ey * ey;
      a.max_h = std::max(a.max_h, std::hypot(ex, ey));
    }
  };
  auto figures = [](const Acc& a) {
    if (a.n == 0) return nlohmann::json{{"poses", 0}};
    const double n = static_cast<double>(a.n);
    const double vx = std::max(0.0, a.sxx / n - (a.sx / n) * (a.sx / n));
    const double vy = std::max(0.0, a.syy / n - (a.sy / n) * (a.sy / n));
    return nlohmann::json{{"poses", a.n},
                          {"sigma_h_m", std::sqrt(vx + vy)},
                          {"rmse_h_m", std::sqrt((a.sxx + a.syy) / n)},
                          {"bias_m", {a.sx / n, a.sy / n}},
                          {"max_h_m", a.max_h}};
  };
  Acc in, out;
  accumulate(trajectory, in, out);
  nlohmann::json j = {{"trajectory", o.trajectory}, {"inside", figures(in)}, {"intact", figures(out)}};
  if (in.n > 0 && out.n > 0) {
    j["sigma_ratio"] = j["inside"]["sigma_h_m"].get<double>() / j["intact"]["sigma_h_m"].get<double>();
  }
  if (!o.baseline.empty()) {
    // The same run over the map before the damage: on a map whose survey
    // drifted, the error a robot shows is mostly the map's own, and it
    // differs from place to place; this is what the tiles would give intact.
    FLEETMAP_ASSIGN_OR_RETURN(Trajectory baseline, read_trajectory(o.baseline));
    Acc bin, bout;
    accumulate(baseline, bin, bout);
    j["baseline"] = {{"trajectory", o.baseline}, {"inside", figures(bin)}, {"intact", figures(bout)}};
    if (in.n > 0 && bin.n > 0 && j["baseline"]["inside"]["sigma_h_m"].get<double>() > 0.0) {
      j["baseline_inside_ratio"] =
          j["inside"]["sigma_h_m"].get<double>() / j["baseline"]["inside"]["sigma_h_m"].get<double>();
    }
  }
  if (o.json) {
    std::cout << j.dump(2) << "\n";
    return Status::Ok();
  }
  for (const char* name : {"inside", "intact"}) {
    const auto& f = j[name];
    if (f["poses"].get<std::size_t>() == 0) {
      std::printf("%-7s no poses\n", name);
      continue;
    }
    std::printf("%-7s %6zu poses  sigma_h %.3f m  rmse_h %.3f m  max %.3f m\n", name, f["poses"].get<std::size_t>(),
                f["sigma_h_m"].get<double>(), f["rmse_h_m"].get<double>(), f["max_h_m"].get<double>());
  }
  if (j.contains("sigma_ratio")) std::printf("sigma inside / intact = %.3f\n", j["sigma_ratio"].get<double>());
  if (j.contains("baseline_inside_ratio")) {
    std::printf("sigma inside / inside on the baseline (%s) = %.3f\n", o.baseline.c_str(),
                j["baseline_inside_ratio"].get<double>());
  }
  return Status::Ok();
}

}  // namespace

void add_eval_tiles_command(CLI::App& app, CommandContext& ctx) {
  auto e = std::make_shared<EvalTilesOptions>();
  CLI::App* ev = app.add_subcommand(
      "eval-tiles",
      "Localization error inside given tiles vs the rest of the route (--trajectory), or the tiles' map accuracy "
      "against a reference cloud and their seam step (--db --reference)");
  ev->add_option("--dataset", e->dataset, "Dataset directory (its ground truth; for --trajectory)");
  ev->add_option("--trajectory", e->trajectory, "Trajectory file (fleetmap CSV or TUM)");
  ev->add_option("--db", e->db, "Map database whose tile heads are measured against --reference");
  ev->add_option("--map", e->map, "Map name (with --db)")->capture_default_str();
  ev->add_option("--reference", e->reference,
                 "Reference cloud in the map frame (e.g. DATASET/truth/current_scene.pcd)");
  ev->add_option("--tiles", e->tiles, "Tiles to score separately: IX,IY[;IX,IY...]")->required();
  ev->add_option("--exclude", e->exclude, "Tiles counted in neither group");
  ev->add_option("--baseline", e->baseline,
                 "The same run localized on the map before the damage (with --trajectory): the error inside the "
                 "tiles on it is reported too, and the ratio of the two");
  ev->add_option("--skip-initial", e->skip_initial_s, "Seconds at the start not scored")->capture_default_str();
  ev->add_option("--tile-size", e->tile_size_m, "The map's tile size in metres")->capture_default_str();
  ev->add_flag("--json", e->json, "Print JSON");
  ev->callback([e, &ctx] {
    const Status s = run_eval_tiles(*e);
    if (!s.ok()) ctx.exit_code = report_failure("eval-tiles", s);
  });
}

}  // namespace fleetmap::tools
