// fleetmap tiles ls|history|rollback|validity: operator views and edits of tile versions
// and of the validity fused from mismatch reports (mapserver/validity_updater.hpp).
#include <cstdio>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "api/json_io.hpp"
#include "mapserver/tile_grid.hpp"
#include "mapserver/validity_updater.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"

namespace fleetmap::tools {

namespace {

struct TilesOptions {
  std::string db;
  std::string map = "default";
  bool json = false;
  std::string box;    // ls
  std::string tile;   // history, rollback
  std::int64_t to_version = 0;
  std::string author;
  std::string message;
  bool update = false;   // validity: re-fuse every tile's reports first
  bool flagged = false;  // validity: only flagged tiles
  std::int64_t review_version = 0;  // publish, reject
};

nlohmann::json to_json(const TileVersionInfo& v) {
  nlohmann::json j = {{"key", {v.key.ix, v.key.iy}},
                      {"version", v.version},
                      {"parent_version", v.parent_version ? nlohmann::json(*v.parent_version) : nlohmann::json()},
                      {"state", to_string(v.state)},
                      {"source", to_string(v.source)},
                      {"author", v.author},
                      {"created_unix_ms", v.created_unix_ms},
                      {"message", v.message},
                      {"points", v.point_count},
                      {"hash", v.content_hash},
                      {"blob_bytes", v.blob_bytes},
                      {"revision", v.revision ? nlohmann::json(*v.revision) : nlohmann::json()},
                      {"rollback_of", v.rollback_of ? nlohmann::json(*v.rollback_of) : nlohmann::json()}};
  return j;
}

std::string key_text(TileKey k) { return std::to_string(k.ix) + "," + std::to_string(k.iy); }
std::string opt_text(const std::optional<std::int64_t>& v) { return v ? std::to_string(*v) : "-"; }

struct OpenedMap {
  std::unique_ptr<TileStore> store;
  MapInfo map;
};

Result<OpenedMap> open_map(const TilesOptions& o) {
  OpenedMap m;
  FLEETMAP_ASSIGN_OR_RETURN(m.store, open_store_uri(o.db, /*create=*/false));
  FLEETMAP_ASSIGN_OR_RETURN(m.map, m.store->map_info(o.map));
  return m;
}

Status run_ls(const TilesOptions& o) {
  FLEETMAP_ASSIGN_OR_RETURN(OpenedMap m, open_map(o));
  std::optional<TileKeyRange> range;
  if (!o.box.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(Box2d box, parse_box(o.box));
    FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(m.map.tile_size_m));
    FLEETMAP_ASSIGN_OR_RETURN(range, grid.key_range(box));
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto heads, m.store->list_heads(m.map.id, range));
  if (o.json) {
    nlohmann::json tiles = nlohmann::json::array();
    for (const auto& h : heads) tiles.push_back(to_json(h));
    std::cout << api::dump_json({{"map", m.map.name}, {"tile_size_m", m.map.tile_size_m}, {"tiles", tiles}}, 2) << "\n";
    return Status::Ok();
  }
  std::printf("%-14s %8s %10s %-16s %8s\n", "key", "version", "points", "hash", "revision");
  std::uint64_t points = 0;
  for (const auto& h : heads) {
    std::printf("%-14s %8lld %10llu %-16s %8s\n", key_text(h.key).c_str(), static_cast<long long>(h.version),
                static_cast<unsigned long long>(h.point_count), h.content_hash.substr(0, 16).c_str(),
                opt_text(h.revision).c_str());
    points += h.point_count;
  }
  std::printf("%zu tiles, %llu points (map '%s', %.1f m tiles)\n", heads.size(),
              static_cast<unsigned long long>(points), m.map.name.c_str(), m.map.tile_size_m);
  return Status::Ok();
}

Status run_history(const TilesOptions& o) {
  FLEETMAP_ASSIGN_OR_RETURN(TileKey key, parse_tile_key(o.tile));
  FLEETMAP_ASSIGN_OR_RETURN(OpenedMap m, open_map(o));
  FLEETMAP_ASSIGN_OR_RETURN(auto versions, m.store->history(m.map.id, key));
  if (versions.empty()) return NotFound("tile " + key_text(key) + " has no versions in map '" + m.map.name + "'");
  if (o.json) {
    nlohmann::json list = nlohmann::json::array();
    for (const auto& v : versions) list.push_back(to_json(v));
    std::cout << api::dump_json({{"map", m.map.name}, {"key", {key.ix, key.iy}}, {"versions", list}}, 2) << "\n";
    return Status::Ok();
  }
  std::printf("%7s %6s %-9s %-7s %10s %-16s %8s %-12s %s\n", "version", "parent", "state", "source", "points", "hash",
              "revision", "author", "message");
  for (const auto& v : versions) {
    std::string message = v.message;
    if (v.rollback_of) message = "(rollback to v" + std::to_string(*v.rollback_of) + ") " + message;
    std::printf("%7lld %6s %-9s %-7s %10llu %-16s %8s %-12s %s\n", static_cast<long long>(v.version),
                opt_text(v.parent_version).c_str(), to_string(v.state), to_string(v.source),
                static_cast<unsigned long long>(v.point_count), v.content_hash.substr(0, 16).c_str(),
                opt_text(v.revision).c_str(), v.author.c_str(), message.c_str());
  }
  return Status::Ok();
}

Status run_rollback(const TilesOptions& o) {
  FLEETMAP_ASSIGN_OR_RETURN(TileKey key, parse_tile_key(o.tile));
  if (o.author.empty()) return InvalidArgument("rollback needs --author");
  FLEETMAP_ASSIGN_OR_RETURN(OpenedMap m, open_map(o));
  FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo head, m.store->head(m.map.id, key));
  const std::string message =
      o.message.empty() ? "rollback to v" + std::to_string(o.to_version) + " by " + o.author : o.message;
  FLEETMAP_ASSIGN_OR_RETURN(TileVersionInfo v,
                            m.store->rollback(m.map.id, key, o.to_version, head.version, o.author, message));
  if (o.json) {
    std::cout << api::dump_json(to_json(v), 2) << "\n";
    return Status::Ok();
  }
  // The restored version starts with no reports: reset its validity.
  FLEETMAP_RETURN_IF_ERROR(recompute_tile_validity(*m.store, m.map.id, key, ValidityFusionSettings{}).status());
  std::printf("tile %s: v%lld published at revision %s with the content of v%lld (was v%lld)\n",
              key_text(key).c_str(), static_cast<long long>(v.version), opt_text(v.revision).c_str(),
              static_cast<long long>(o.to_version), static_cast<long long>(head.version));
  return Status::Ok();
}

Status run_validity(const TilesOptions& o) {
  FLEETMAP_ASSIGN_OR_RETURN(OpenedMap m, open_map(o));
  if (o.update) {
    FLEETMAP_ASSIGN_OR_RETURN(ValidityUpdateSummary summary,
                              update_all_validity(*m.store, m.map.id, ValidityFusionSettings{}));
    if (!o.json) {
      std::printf("re-fused %zu tiles: %zu flagged (%zu newly, %zu unflagged)\n", summary.tiles.size(),
                  summary.flagged, summary.newly_flagged, summary.unflagged);
    }
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto list, m.store->list_validity(m.map.id, o.flagged));
  if (o.json) {
    nlohmann::json tiles = nlohmann::json::array();
    for (const TileValidity& v : list) {
      nlohmann::json evidence = nlohmann::json::parse(v.evidence_json, nullptr, false);
      tiles.push_back({{"key", {v.key.ix, v.key.iy}},
                       {"score", v.score},
                       {"flagged", v.flagged},
                       {"updated_unix_ms", v.updated_unix_ms},
                       {"evidence", evidence.is_discarded() ? nlohmann::json(v.evidence_json) : evidence}});
    }
    std::cout << api::dump_json({{"map", m.map.name}, {"flagged_only", o.flagged}, {"tiles", tiles}}, 2) << "\n";
    return Status::Ok();
  }
  std::printf("%-14s %7s %7s %8s %7s %s\n", "key", "score", "flagged", "reports", "robots", "version");
  std::size_t flagged = 0;
  for (const TileValidity& v : list) {
    const nlohmann::json e = nlohmann::json::parse(v.evidence_json, nullptr, false);
    const bool ours = e.is_object() && e.contains("reports") && e["reports"].is_object();
    std::printf("%-14s %7.3f %7s %8s %7s %s\n", key_text(v.key).c_str(), v.score, v.flagged ? "yes" : "no",
                ours ? std::to_string(e["reports"].value("counted", 0)).c_str() : "-",
                ours ? std::to_string(e.value("robots", 0)).c_str() : "-",
                ours ? std::to_string(e.value("tile_version", 0)).c_str() : "-");
    flagged += v.flagged ? 1 : 0;
  }
  std::printf("%zu tiles scored, %zu flagged (map '%s')\n", list.size(), flagged, m.map.name.c_str());
  return Status::Ok();
}

// Operator review of a proposed version (e.g. a repair the gate held back):
// publish makes it the head (refused if the head moved past its parent),
// reject closes it with a reason.
Status run_review(const TilesOptions& o, bool publish) {
  FLEETMAP_ASSIGN_OR_RETURN(TileKey key, parse_tile_key(o.tile));
  if (o.author.empty()) return InvalidArgument("publish / reject needs --author");
  FLEETMAP_ASSIGN_OR_RETURN(OpenedMap m, open_map(o));
  TileVersionInfo v;
  if (publish) {
    FLEETMAP_ASSIGN_OR_RETURN(v, m.store->publish_version(m.map.id, key, o.review_version, o.author));
  } else {
    const std::string reason = o.message.empty() ? "rejected by " + o.author : o.message;
    FLEETMAP_ASSIGN_OR_RETURN(v, m.store->reject_version(m.map.id, key, o.review_version, o.author, reason));
  }
  if (o.json) {
    std::cout << api::dump_json(to_json(v), 2) << "\n";
    return Status::Ok();
  }
  std::printf("tile %s: v%lld %s%s\n", key_text(key).c_str(), static_cast<long long>(v.version), to_string(v.state),
              v.revision ? (" at revision " + std::to_string(*v.revision)).c_str() : "");
  return Status::Ok();
}

void add_common(CLI::App* cmd, TilesOptions& o) {
  cmd->add_option("--db", o.db, "Map database")->required();
  cmd->add_option("--map", o.map, "Map name")->capture_default_str();
  cmd->add_flag("--json", o.json, "Print JSON");
}

}  // namespace

void add_tiles_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<TilesOptions>();
  CLI::App* tiles = app.add_subcommand("tiles", "Inspect tile versions and roll tiles back");
  tiles->require_subcommand(1);

  CLI::App* ls = tiles->add_subcommand("ls", "List the published head of every tile (optionally in a box)");
  add_common(ls, *opts);
  ls->add_option("--box", opts->box, "Map-frame box MINX,MINY,MAXX,MAXY in metres");
  ls->callback([opts, &ctx] {
    const Status s = run_ls(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("tiles ls", s);
  });

  CLI::App* history = tiles->add_subcommand("history", "Every version of one tile, oldest first");
  add_common(history, *opts);
  history->add_option("tile", opts->tile, "Tile key IX,IY")->required();
  history->callback([opts, &ctx] {
    const Status s = run_history(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("tiles history", s);
  });

  CLI::App* rollback = tiles->add_subcommand(
      "rollback", "Publish a new version of a tile whose content is an older version's (refused if the head moves)");
  add_common(rollback, *opts);
  rollback->add_option("tile", opts->tile, "Tile key IX,IY")->required();
  rollback->add_option("--to", opts->to_version, "Version whose content to restore")->required();
  rollback->add_option("--author", opts->author, "Who rolls back (recorded in the history)")->required();
  rollback->add_option("--message", opts->message, "Version message");
  rollback->callback([opts, &ctx] {
    const Status s = run_rollback(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("tiles rollback", s);
  });

  CLI::App* validity = tiles->add_subcommand(
      "validity", "Validity scores and repair flags fused from mismatch reports (docs/validity.md)");
  add_common(validity, *opts);
  validity->add_flag("--update", opts->update,
                     "Re-fuse every tile's reports first (for reports written straight into the store)");
  validity->add_flag("--flagged", opts->flagged, "Only tiles flagged for repair");
  validity->callback([opts, &ctx] {
    const Status s = run_validity(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("tiles validity", s);
  });

  for (const bool publish : {true, false}) {
    CLI::App* review = tiles->add_subcommand(
        publish ? "publish" : "reject",
        publish ? "Publish a proposed version (operator approval; refused if the head moved past its parent)"
                : "Reject a proposed version with a reason (--message)");
    add_common(review, *opts);
    review->add_option("tile", opts->tile, "Tile key IX,IY")->required();
    review->add_option("version", opts->review_version, "The proposed version")->required();
    review->add_option("--author", opts->author, "Who decides (recorded in the history)")->required();
    if (!publish) review->add_option("--message", opts->message, "Why it was rejected");
    review->callback([opts, &ctx, publish] {
      const Status s = run_review(*opts, publish);
      if (!s.ok()) ctx.exit_code = report_failure(publish ? "tiles publish" : "tiles reject", s);
    });
  }
}

}  // namespace fleetmap::tools
