// fleetmap repair: rebuilds flagged tiles from a recording and commits them
// as gated, versioned changes (issue 6, "Repair").
//
//   fleetmap repair --dataset DIR (--db MAP.db | --server URL [--token T]) --trajectory TRAJ.csv
//                   [--tiles IX,IY;IX,IY | --flagged] [--no-publish] [--no-confirm] [--dry-run]
//                   [--author NAME] [--evaluate-against DIR/truth/current_scene.pcd] [--json]
//
// --db works on the store itself; --server on a map server over HTTP
// (api/remote_repair_map.hpp), so the repair engine can run on another
// machine: flags, heads and the valid map around the broken tiles come from
// the server, the versions go to it under the token's name (operator role),
// and the rest of the fleet picks a published repair up through /changes.
// Either way the run ends with what was committed and what was not: a
// server that stops answering stops the run, and the tiles committed before
// stay committed (repair/repair_commit.hpp).
//
// For every stretch of the drive that saw the tiles (repair/repair_scan_selection.hpp)
// it runs LOAM anchored on the valid map, fuses the sweeps with free-space
// carving (repair/tile_rebuild.hpp), validates the result on held-out sweeps
// and at the seams (repair/repair_validation.hpp), commits each tile as a
// proposed version and publishes it when the gate passes (repair/repair_gate.hpp,
// repair/repair_commit.hpp). Before that, the head the rebuild would replace
// is judged by the same comparison (repair/head_confirmation.hpp): a head
// that explains the recording at least as well is confirmed instead (its
// flag was false; mapserver/validity_confirmation.hpp) and nothing is
// committed for it. --evaluate-against measures each rebuilt tile
// against a reference cloud of the world as it is (the simulator's truth).
//
// `fleetmap repair --pose-source trajectory --trajectory DIR/ground_truth.tum`
// rebuilds from the true poses: the check that fusion and frames are right
// before blaming the poses.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "api/remote_repair_map.hpp"
#include "localizer/trajectory_evaluation.hpp"
#include "localizer/trajectory_io.hpp"
#include "mapserver/store_tile_source.hpp"
#include "repair/cloud_accuracy.hpp"
#include "repair/head_confirmation.hpp"
#include "repair/repair_commit.hpp"
#include "repair/repair_gate.hpp"
#include "repair/repair_scan_selection.hpp"
#include "repair/repair_validation.hpp"
#include "repair/tile_rebuild.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset_sweep_source.hpp"
#include "tools/loam_replay.hpp"
#include "tools/progress_reporter.hpp"
#include "tools/repair_inputs.hpp"
#include "tools/repair_settings.hpp"

namespace fleetmap::tools {
namespace {

struct RepairOptions {
  std::string dataset;
  std::string db;
  std::string server;  // http://HOST:PORT instead of --db
  std::string token;   // bearer secret for --server; default $FLEETMAP_TOKEN
  std::string map = "default";
  std::string trajectory;
  std::string tiles;  // "ix,iy;ix,iy"
  bool flagged = false;
  bool no_publish = false;
  bool dry_run = false;
  std::string author = "repair";
  std::string evaluate_against;
  bool json = false;
  bool no_confirm = false;
  int max_retries = 1;
  std::string pose_source;  // empty: the settings file's, else auto
  std::string config;       // settings file (TOML)
};

std::string key_string(TileKey k) { return std::to_string(k.ix) + "," + std::to_string(k.iy); }

nlohmann::json validation_json(const HeldOutFigures& h, const TileValidation& v, const GateDecision& g) {
  nlohmann::json seams = nlohmann::json::array();
  for (const SeamFigures& s : v.seams) {
    seams.push_back({{"neighbour", {s.neighbour.ix, s.neighbour.iy}},
                     {"points", s.points},
                     {"median_abs_m", s.median_abs_m},
                     {"mean_abs_m", s.mean_abs_m},
                     {"mean_signed_m", s.mean_signed_m}});
  }
  return {{"points", v.points},
          {"heldout",
           {{"sweeps", h.sweeps},
            {"converged", h.converged},
            {"median_residual_m", h.median_residual_m},
            {"max_residual_m", h.max_residual_m},
            {"median_residual_rad", h.median_residual_rad},
            {"tile_points", v.rebuilt_fit.points},
            {"tile_inlier_fraction", v.rebuilt_fit.inlier_fraction()},
            {"surroundings_inlier_fraction", v.neighbour_fit.inlier_fraction()}}},
          {"completeness",
           {{"points", v.completeness.points},
            {"unsupported", v.completeness.unsupported},
            {"unsupported_fraction", v.completeness.fraction()},
            {"views", v.completeness.views},
            {"worst_view_unsupported_fraction", v.completeness.worst_view_fraction}}},
          {"seam_step_m", v.seam_step_m},
          {"seam_points", v.seam_points},
          {"seams", seams},
          {"gate", {{"publish", g.publish}, {"reasons", g.reasons}}}};
}

// The head compared with the rebuild (repair/head_confirmation.hpp).
nlohmann::json head_json(const HeadFigures& h, const HeadConfirmation& c, std::int64_t version) {
  nlohmann::json j = validation_json(h.heldout, h.validation, GateDecision{c.confirm, c.reasons});
  j.erase("gate");
  j["version"] = version;
  j["free_space"] = {
      {"rays", h.rays}, {"violating_rays", h.violating_rays}, {"violating_fraction", h.violating_fraction()}};
  j["coverage"] = {
      {"columns", h.columns}, {"observed_columns", h.observed_columns}, {"observed_fraction", h.observed_fraction()}};
  j["confirm"] = c.confirm;
  j["reasons"] = c.reasons;
  return j;
}

// The map a repair works on: the store itself (--db) or a map server (--server).
struct OpenedRepairMap {
  std::unique_ptr<RepairMap> map;
  api::RemoteRepairMap* remote = nullptr;  // == map when it came from --server
};

Result<OpenedRepairMap> open_repair_map(const RepairOptions& o) {
  if (o.db.empty() == o.server.empty()) return InvalidArgument("give --db MAP.db or --server URL (one of them)");
  OpenedRepairMap out;
  if (!o.server.empty()) {
    api::RemoteRepairMapSettings settings;
    settings.server_url = o.server;
    settings.map_name = o.map;
    settings.token = tools::token_or_environment(o.token);
    FLEETMAP_ASSIGN_OR_RETURN(auto remote, api::RemoteRepairMap::connect(std::move(settings)));
    out.remote = remote.get();
    out.map = std::move(remote);
    return out;
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto opened, open_store_uri(o.db, /*create=*/false));
  std::shared_ptr<TileStore> store = std::move(opened);
  FLEETMAP_ASSIGN_OR_RETURN(out.map, StoreRepairMap::open(std::move(store), o.map, o.db));
  return out;
}

std::string key_list(const std::vector<TileKey>& keys) {
  std::string out;
  for (const TileKey& k : keys) out += (out.empty() ? "" : ";") + key_string(k);
  return out.empty() ? "none" : out;
}

Status run_repair(const RepairOptions& o) {
  // The defaults < what the recording's lidar states < the settings file <
  // the flags given: the file is checked now, before any work, and applied
  // once the recording is open.
  std::optional<SettingsFile> file;
  if (!o.config.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(file, SettingsFile::read(o.config));
    RepairSettings checked;
    FLEETMAP_RETURN_IF_ERROR(file->apply_to(checked));
  }
  std::optional<RepairPoseSource> pose_source;
  if (!o.pose_source.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(pose_source, parse_repair_pose_source(o.pose_source));
  }
  if (o.tiles.empty() == !o.flagged) return InvalidArgument("give --tiles IX,IY;... or --flagged (one of them)");
  FLEETMAP_ASSIGN_OR_RETURN(OpenedRepairMap opened, open_repair_map(o));
  RepairMap& target = *opened.map;
  // Rights first: a token that may not commit fails now, not after the rebuild.
  if (!o.dry_run) FLEETMAP_RETURN_IF_ERROR(target.check_can_commit());
  // On a server the versions are the token's: that is the author it records.
  const std::string author = opened.remote ? opened.remote->token_name() : o.author;
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(o.dataset));
  const dataset::DatasetMetadata& meta = reader.metadata();
  TileSource& source = target.tiles();
  const MapInfo map = target.info();
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(map.tile_size_m));
  FLEETMAP_ASSIGN_OR_RETURN(Trajectory trajectory, read_trajectory(o.trajectory));
  if (trajectory.poses.empty()) return InvalidArgument(o.trajectory + " has no poses");

  // What to repair, and what is not valid map (never an anchor or a neighbour).
  std::vector<TileKey> requested;
  std::set<TileKey> excluded;
  FLEETMAP_ASSIGN_OR_RETURN(auto flagged, target.flagged());
  for (const TileValidity& v : flagged) excluded.insert(v.key);
  if (o.flagged) {
    for (const TileValidity& v : flagged) requested.push_back(v.key);
    if (requested.empty()) return FailedPrecondition(target.describe() + " has no flagged tile");
  } else {
    FLEETMAP_ASSIGN_OR_RETURN(requested, parse_tile_list(o.tiles));
  }
  excluded.insert(requested.begin(), requested.end());

  std::optional<std::vector<Eigen::Vector3d>> reference;
  if (!o.evaluate_against.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(reference, read_cloud(o.evaluate_against));
  }

  FLEETMAP_ASSIGN_OR_RETURN(const RepairSweepSource sweeps, dataset_sweep_source(reader));

  FLEETMAP_ASSIGN_OR_RETURN(auto stretches, select_repair_scans(sweeps.stamps_s, trajectory.poses, grid, requested));
  if (stretches.empty()) return FailedPrecondition("no sweep of the trajectory saw the requested tiles");

  // LOAM fed exactly as `fleetmap localize --method loam` feeds it.
  FLEETMAP_ASSIGN_OR_RETURN(const RepairSettings repair_settings, repair_settings_for(&meta, file ? &*file : nullptr));
  TileRebuildSettings rebuild_settings = repair_settings.rebuild;
  if (pose_source) rebuild_settings.pose_source = *pose_source;
  const RepairValidationSettings& validation_settings = repair_settings.validation;
  const RepairGateSettings& gate_settings = repair_settings.gate;
  nlohmann::json report = {{"map", map.name}, {"target", target.describe()}, {"stretches", nlohmann::json::array()}};
  std::set<TileKey> done;
  std::size_t published = 0, proposed = 0, confirmed = 0;
  HeadConfirmationSettings confirmation_settings;
  confirmation_settings.enabled = !o.no_confirm;
  nlohmann::json confirmed_list = nlohmann::json::array();
  nlohmann::json committed_list = nlohmann::json::array();
  std::vector<TileKey> committed, not_committed, confirmed_keys;
  std::set<TileKey> settled;  // committed, failed, or rebuilt empty (nothing to commit)
  Status first_failure;       // the first commit (or read of the map) that failed
  bool stopped = false;       // a failure that later commits would repeat (server gone, no right)
  // Stops the run on a failure of the map itself: what was committed stays
  // committed and is reported below, the rest is listed as not attempted.
  const auto stop = [&](const Status& why) {
    if (first_failure.ok()) first_failure = why;
    stopped = true;
  };
  ProgressReporter progress("repair", "stretches", static_cast<double>(stretches.size()));
  for (const RepairStretch& stretch : stretches) {
    progress.update(static_cast<double>(&stretch - stretches.data()));
    if (stopped) break;
    std::vector<TileKey> tiles;
    for (const TileKey& k : stretch.tiles_seen) {
      if (!done.count(k)) tiles.push_back(k);
    }
    if (tiles.empty()) continue;  // a later pass over tiles already rebuilt
    // The heads being replaced, read before the rebuild (optimistic concurrency).
    std::map<TileKey, std::optional<std::int64_t>> heads;
    for (const TileKey& k : tiles) {
      auto h = target.head(k);
      if (!h.ok()) {
        stop(h.status());
        break;
      }
      heads[k] = *h ? std::optional<std::int64_t>((*h)->version) : std::nullopt;
    }
    if (stopped) break;
    auto rebuilt = rebuild_tiles(sweeps, trajectory.poses, source, grid, stretch, tiles, excluded, rebuild_settings);
    nlohmann::json sj = {{"first_scan", stretch.first_scan},
                         {"last_scan", stretch.last_scan},
                         {"t_begin_s", sweeps.stamps_s[stretch.first_scan]},
                         {"t_end_s", sweeps.stamps_s[stretch.last_scan]},
                         {"tiles", nlohmann::json::array()}};
    if (!rebuilt.ok()) {
      sj["error"] = rebuilt.status().to_string();
      report["stretches"].push_back(sj);
      // A map that stopped answering is not this stretch's problem: stop.
      if (const Status reads = target.verify_reads_current(); !reads.ok()) {
        stop(reads);
        break;
      }
      if (!o.json) std::fprintf(stderr, "fleetmap repair: stretch skipped: %s\n", rebuilt.status().to_string().c_str());
      continue;
    }
    const TileRebuildStats& st = rebuilt->stats;
    sj["rebuild"] = {
        {"pose_source", st.pose_source},
        {"pose_source_note", st.pose_source_note},
        {"sweeps", st.sweeps},
        {"loam_sweeps", st.loam_sweeps},
        {"loam_skipped", st.loam_skipped},
        {"loam_rejected", st.loam_rejected},
        {"loam_restarts", st.loam_restarts},
        {"first_skip_reason", st.first_skip_reason},
        {"anchored_both_sides", st.anchored_both_sides},
        {"anchors", st.anchors},
        {"anchor_attempts", st.anchor_attempts},
        {"anchors_before_view", st.anchors_before_view},
        {"anchors_after_view", st.anchors_after_view},
        {"fused_sweeps", st.fused_sweeps},
        {"kept_unobserved_points", st.kept_unobserved_points},
        {"gap_filled_points", st.gap_filled_points},
        {"heldout_sweeps", rebuilt->heldout.size()},
        {"graph_iterations", st.graph.iterations},
        {"graph_cost", {st.graph.initial_cost, st.graph.final_cost}},
        {"max_correction_m", st.max_correction_m},
        {"max_localizer_offset_m", st.max_localizer_offset_m},
        {"ms", {{"loam", st.loam_ms}, {"anchors", st.anchor_ms}, {"graph", st.graph_ms}, {"fusion", st.fusion_ms}}}};
    // The rebuild's anchors and the validation read the map as it is now
    // (the server's current heads), or the run stops here.
    if (const Status reads = target.verify_reads_current(); !reads.ok()) {
      stop(reads);
      break;
    }
    auto validated = validate_repair(rebuilt->clouds, rebuilt->heldout, source, grid, excluded, validation_settings);
    if (!validated.ok()) {
      const Status reads = target.verify_reads_current();
      stop(reads.ok() ? validated.status() : reads);
      break;
    }
    if (const Status reads = target.verify_reads_current(); !reads.ok()) {
      stop(reads);
      break;
    }
    const RepairValidation& validation = *validated;
    for (const TileKey& k : tiles) {
      done.insert(k);
      const TileCloud& cloud = rebuilt->clouds.at(k);
      const TileValidation& tv = validation.tiles.at(k);
      const GateDecision gate = judge_repair(validation.heldout, tv, gate_settings);
      nlohmann::json tj = validation_json(validation.heldout, tv, gate);
      tj["key"] = {k.ix, k.iy};
      if (reference && !cloud.points.empty()) {
        auto acc = measure_cloud_accuracy(cloud, grid, *reference);
        if (acc.ok()) {
          tj["truth"] = {{"mean_m", acc->mean_m},
                         {"median_m", acc->median_m},
                         {"p90_m", acc->p90_m},
                         {"mean_point_m", acc->mean_point_m},
                         {"planar_fraction", acc->planar_fraction},
                         {"mean_offset_m", {acc->mean_offset_m.x(), acc->mean_offset_m.y(), acc->mean_offset_m.z()}},
                         {"completeness", acc->completeness},
                         {"reference_points", acc->reference_points}};
        } else {
          tj["truth"] = {{"error", acc.status().to_string()}};
        }
      }
      if (cloud.points.empty()) settled.insert(k);
      // Was the flag false? The head judged by the rebuild's own comparison;
      // a confirmed head is kept and re-validated instead of replaced.
      std::optional<HeadConfirmation> head_check;
      if (confirmation_settings.enabled && !heads[k])
        tj["head"] = {{"note", "the tile has no head: nothing to confirm"}};
      if (confirmation_settings.enabled && heads[k] && !cloud.points.empty() && !stopped) {
        auto head_tile = source.fetch(k);
        if (head_tile.ok() && (*head_tile)->info.version == *heads[k] && !(*head_tile)->cloud.points.empty()) {
          auto figures = measure_head(rebuilt->clouds, k, (*head_tile)->cloud, rebuilt->heldout, source, grid, excluded,
                                      validation_settings, confirmation_settings);
          if (const Status reads = target.verify_reads_current(); !reads.ok()) {
            stop(reads);
          } else if (figures.ok()) {
            head_check = judge_head(*figures, tv, gate_settings, confirmation_settings);
            tj["head"] = head_json(*figures, *head_check, *heads[k]);
            if (reference) {
              if (auto acc = measure_cloud_accuracy((*head_tile)->cloud, grid, *reference); acc.ok()) {
                tj["head"]["truth"] = {
                    {"mean_m", acc->mean_m}, {"median_m", acc->median_m}, {"completeness", acc->completeness}};
              }
            }
          } else {
            tj["head"] = {{"error", figures.status().to_string()}};
          }
        } else if (!head_tile.ok() && head_tile.status().code() != StatusCode::kNotFound) {
          const Status reads = target.verify_reads_current();
          if (!reads.ok()) stop(reads);
          tj["head"] = {{"error", head_tile.status().to_string()}};
        }
      }
      if (head_check && head_check->confirm && !o.dry_run && !stopped) {
        nlohmann::json evidence = {
            {"repair", {{"dataset", o.dataset}, {"trajectory", o.trajectory}, {"author", author}}},
            {"head", tj["head"]},
            {"rebuild", validation_json(validation.heldout, tv, gate)}};
        evidence["rebuild"]["stretch"] = {{"first_scan", stretch.first_scan}, {"last_scan", stretch.last_scan}};
        if (tj.contains("truth")) evidence["rebuild"]["truth"] = tj["truth"];
        auto c = target.confirm_head(k, *heads[k], author, evidence.dump());
        if (c.ok()) {
          settled.insert(k);
          ++confirmed;
          tj["confirmation"] = {{"state", "confirmed"}, {"version", *heads[k]}};
          confirmed_list.push_back({{"key", {k.ix, k.iy}}, {"version", *heads[k]}});
          confirmed_keys.push_back(k);
        } else {
          // The head moved, or the map cannot record it: the rebuild goes the gate's way.
          tj["confirmation"] = {{"error", c.status().to_string()}};
          const StatusCode code = c.status().code();
          if (code != StatusCode::kAborted && code != StatusCode::kUnimplemented) stop(c.status());
        }
      }
      const bool head_confirmed = tj.contains("confirmation") && tj["confirmation"].contains("state");
      if (!o.dry_run && !cloud.points.empty() && !stopped && !head_confirmed) {
        settled.insert(k);
        // The evidence attached to the version: the tile's validation figures,
        // how it was rebuilt, and from what.
        const auto evidence_of = [&](nlohmann::json figures) {
          if (tj.contains("truth")) figures["truth"] = tj["truth"];
          figures["key"] = tj["key"];
          figures["rebuild"] = sj["rebuild"];
          figures["trajectory"] = o.trajectory;
          figures["dataset"] = o.dataset;
          return figures;
        };
        RepairCommitRequest req;
        req.key = k;
        req.cloud = cloud;
        req.based_on_version = heads[k];
        req.author = author;
        req.message = std::string("repair from ") + o.dataset + (gate.publish ? " (gate passed)" : " (gate failed)");
        req.evidence_json = evidence_of(tj).dump();
        req.publish = gate.publish && !o.no_publish;
        req.max_retries = o.max_retries;
        req.codec.quantization_m = map.quantization_m;
        // The head moved under the commit: the seams and the held-out fit are
        // measured again on the map as it now is before the retry.
        req.revalidate = [&](const std::optional<TileVersionInfo>& new_head) -> Result<RepairRevalidation> {
          FLEETMAP_ASSIGN_OR_RETURN(RepairValidation again, validate_repair(rebuilt->clouds, rebuilt->heldout, source,
                                                                            grid, excluded, validation_settings));
          FLEETMAP_RETURN_IF_ERROR(target.verify_reads_current());
          const TileValidation& tv2 = again.tiles.at(k);
          const GateDecision g2 = judge_repair(again.heldout, tv2, gate_settings);
          nlohmann::json figures = validation_json(again.heldout, tv2, g2);
          if (new_head) {
            figures["conflict_head"] = {
                {"version", new_head->version}, {"author", new_head->author}, {"source", to_string(new_head->source)}};
          }
          tj["revalidated_gate"] = figures["gate"];
          return RepairRevalidation{evidence_of(figures).dump(), g2.publish && !o.no_publish};
        };
        auto c = commit_repair(target, req);
        if (c.ok()) {
          tj["commit"] = {
              {"version", c->proposed.version},
              {"replaced_version", c->replaced_version ? nlohmann::json(*c->replaced_version) : nlohmann::json()},
              {"conflict_retries", c->conflict_retries},
              {"revalidated", c->revalidated},
              {"author", c->proposed.author},
              {"state", c->published ? "published" : "proposed"},
              {"revision",
               c->published && c->published->revision ? nlohmann::json(*c->published->revision) : nlohmann::json()},
              {"publish_error", c->publish_error}};
          (c->published ? published : proposed) += 1;
          committed.push_back(k);
          committed_list.push_back({{"key", {k.ix, k.iy}},
                                    {"version", c->proposed.version},
                                    {"state", c->published ? "published" : "proposed"}});
        } else {
          tj["commit"] = {{"error", c.status().to_string()}};
          not_committed.push_back(k);
          // A conflict that outlived the retries, or a tile the server found
          // invalid or too large, concern that tile; anything else (no answer, no right,
          // a server error) would fail every later commit the same way.
          const StatusCode code = c.status().code();
          if (code == StatusCode::kAborted || code == StatusCode::kInvalidArgument ||
              code == StatusCode::kResourceExhausted) {
            if (first_failure.ok()) first_failure = c.status();
          } else {
            stop(c.status());
          }
        }
      }
      sj["tiles"].push_back(tj);
      if (!o.json) {
        std::printf("tile %-8s %6zu pts  held-out %zu/%zu res %.3f m  fit %.3f vs %.3f  seam %.3f m (%zu pts)",
                    key_string(k).c_str(), cloud.points.size(), validation.heldout.converged, validation.heldout.sweeps,
                    validation.heldout.median_residual_m, tv.rebuilt_fit.inlier_fraction(),
                    tv.neighbour_fit.inlier_fraction(), tv.seam_step_m, tv.seam_points);
        if (tj.contains("truth") && tj["truth"].contains("mean_m")) {
          const auto& t = tj["truth"];
          std::printf("  truth mean %.3f m (to points %.3f) offset %+.3f %+.3f %+.3f compl %.2f",
                      t["mean_m"].get<double>(), t["mean_point_m"].get<double>(), t["mean_offset_m"][0].get<double>(),
                      t["mean_offset_m"][1].get<double>(), t["mean_offset_m"][2].get<double>(),
                      t["completeness"].get<double>());
        }
        std::printf("  -> %s", gate.publish ? "gate passed" : "gate failed");
        if (head_check && head_check->confirm) {
          std::printf(", head v%lld explains the recording as well: %s", static_cast<long long>(*heads[k]),
                      head_confirmed ? "confirmed, kept" : (o.dry_run ? "would be confirmed" : "NOT confirmed"));
        }
        if (tj.contains("commit") && tj["commit"].contains("version")) {
          std::printf(", v%lld %s", static_cast<long long>(tj["commit"]["version"].get<std::int64_t>()),
                      tj["commit"]["state"].get<std::string>().c_str());
          if (tj["commit"]["conflict_retries"].get<int>() > 0) {
            std::printf(" (retried on v%lld after a conflict, re-validated)",
                        static_cast<long long>(tj["commit"]["replaced_version"].get<std::int64_t>()));
          }
        } else if (tj.contains("commit")) {
          std::printf(", NOT committed: %s", tj["commit"]["error"].get<std::string>().c_str());
        }
        std::printf("\n");
        for (const std::string& r : gate.reasons) std::printf("    reason: %s\n", r.c_str());
        if (head_check && !head_check->confirm && !head_check->reasons.empty()) {
          std::printf("    head not confirmed: %s\n", head_check->reasons.front().c_str());
        }
      }
    }
    report["stretches"].push_back(sj);
    if (!o.json) {
      std::printf(
          "stretch scans %zu..%zu (%.1f..%.1f s): %zu LOAM sweeps, %zu anchors (%zu before, %zu after), "
          "%zu fused, %zu held out; graph moved poses up to %.2f m (%.2f m from the localizer)\n",
          stretch.first_scan, stretch.last_scan, sweeps.stamps_s[stretch.first_scan],
          sweeps.stamps_s[stretch.last_scan], st.loam_sweeps, st.anchors, st.anchors_before_view, st.anchors_after_view,
          st.fused_sweeps, rebuilt->heldout.size(), st.max_correction_m, st.max_localizer_offset_m);
      std::printf("  LOAM: %zu refused, %zu steps rejected against the localizer, %zu restarts; graph anchored %s\n",
                  st.loam_skipped, st.loam_rejected, st.loam_restarts,
                  st.anchored_both_sides ? "on NDT at both ends" : "to the localizer only (NDT anchors one-sided)");
      if (!st.first_skip_reason.empty()) std::printf("  first refusal: %s\n", st.first_skip_reason.c_str());
      std::printf("  poses: %s (%s)\n", st.pose_source.c_str(), st.pose_source_note.c_str());
    }
  }
  // Requested tiles the run did not get to commit after it stopped.
  std::vector<TileKey> not_attempted;
  if (stopped) {
    for (const TileKey& k : requested) {
      if (!settled.count(k)) not_attempted.push_back(k);
    }
  }
  report["published"] = published;
  report["proposed"] = proposed;
  report["confirmed"] = confirmed_list;
  report["committed"] = committed_list;
  report["not_committed"] = key_list(not_committed);
  report["not_attempted"] = key_list(not_attempted);
  // Which tiles are in the map now and which are not, in one line.
  std::string outcome = "committed: " + key_list(committed);
  if (!confirmed_keys.empty()) outcome += "; heads confirmed: " + key_list(confirmed_keys);
  if (!not_committed.empty()) outcome += "; NOT committed: " + key_list(not_committed);
  if (stopped) outcome += "; not attempted: " + key_list(not_attempted);
  if (!first_failure.ok()) report["error"] = first_failure.to_string();
  if (o.json) {
    std::cout << report.dump(2) << "\n";
  } else {
    std::printf("%zu tiles published, %zu heads confirmed, %zu left proposed for an operator%s\n", published, confirmed,
                proposed, o.dry_run ? " (dry run: nothing committed)" : "");
    if (!first_failure.ok()) std::printf("%s\n", outcome.c_str());
  }
  if (!first_failure.ok()) {
    return Status(first_failure.code(),
                  std::string(stopped ? "the run stopped: " : "") + first_failure.message() + " [" + outcome + "]");
  }
  return Status::Ok();
}

}  // namespace

void add_repair_command(CLI::App& app, CommandContext& ctx) {
  auto o = std::make_shared<RepairOptions>();
  CLI::App* cmd = app.add_subcommand("repair", "Rebuild flagged tiles from a recording and commit them (gated)");
  cmd->add_option("--dataset", o->dataset, "Dataset directory with the sweeps")->required();
  CLI::Option* db = cmd->add_option("--db", o->db, "Map database (the store itself), or give --server");
  CLI::Option* server =
      cmd->add_option("--server", o->server,
                      "Map server URL (http://HOST:PORT): read flags, heads and tiles from it and commit through "
                      "it (needs an operator token)")
          ->excludes(db);
  cmd->add_option("--token", o->token, "Bearer token for --server, operator role (default: $FLEETMAP_TOKEN)")
      ->needs(server);
  cmd->add_option("--map", o->map, "Map name")->capture_default_str();
  cmd->add_option("--trajectory", o->trajectory, "The localizer's trajectory of the same run (fleetmap CSV)")
      ->required();
  cmd->add_option("--tiles", o->tiles, "Tiles to rebuild: IX,IY[;IX,IY...]");
  cmd->add_flag("--flagged", o->flagged, "Rebuild every tile the validity model flagged");
  cmd->add_flag("--no-publish", o->no_publish, "Commit as proposed only, even when the gate passes");
  cmd->add_flag("--dry-run", o->dry_run, "Rebuild and validate, commit nothing");
  cmd->add_flag("--no-confirm", o->no_confirm,
                "Never confirm a head that explains the recording as well as the rebuild (commit the rebuild as the "
                "gate decides)");
  cmd->add_option("--author", o->author,
                  "Author recorded in the versions with --db (with --server the server records the token's name)")
      ->capture_default_str();
  cmd->add_option("--retries", o->max_retries, "Retries on the new head when a commit conflicts")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--evaluate-against", o->evaluate_against,
                  "Reference cloud of the world as it is (e.g. DATASET/truth/current_scene.pcd): accuracy per tile");
  cmd->add_option("--pose-source", o->pose_source,
                  "Sweep poses: auto (LOAM, or the localizer's motion when LOAM loses track), loam, localizer, "
                  "trajectory (the trajectory as given, no graph: e.g. DATASET/ground_truth.tum to check fusion); "
                  "default: the --config file's, else auto");
  cmd->add_option("--config", o->config,
                  "Settings file (TOML, docs/configuration.md; `fleetmap config dump --for repair` prints one); "
                  "flags win");
  cmd->add_flag("--json", o->json, "Print the report as JSON");
  cmd->callback([o, &ctx] {
    const Status s = run_repair(*o);
    if (!s.ok()) ctx.exit_code = report_failure("repair", s);
  });
}

}  // namespace fleetmap::tools
