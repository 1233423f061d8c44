#include "mapserver/validity_updater.hpp"

#include <algorithm>
#include <array>
#include <mutex>
#include <nlohmann/json.hpp>
#include <unordered_set>

#include "mapserver/validity_confirmation.hpp"

namespace fleetmap {
namespace {

constexpr std::size_t kReportPage = 2000;

// Striped locks: recomputations of one tile never interleave in a process
// (two report uploads for the same tile would otherwise race read-fuse-write).
std::mutex& tile_lock(MapId map, TileKey key) {
  static std::array<std::mutex, 64> locks;
  const std::size_t h = TileKeyHash{}(key) ^ (static_cast<std::size_t>(map) * 0x9e3779b97f4a7c15ull);
  return locks[h % locks.size()];
}

nlohmann::json optional_json(const std::optional<std::int64_t>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

std::string evidence_json(const TileFusionResult& f, const TileHeadRef& head, const ValidityFusionSettings& s,
                          const nlohmann::json& operator_override, const nlohmann::json& repair_confirmation) {
  nlohmann::json j = {{"rule", kValidityRuleVersion},
                      {"tile_version", head.version},
                      {"reports",
                       {{"total", f.reports_total},
                        {"counted", f.reports_counted},
                        {"other_version", f.reports_other_version},
                        {"low_quality", f.reports_low_quality},
                        {"superseded", f.reports_superseded}}},
                      {"robots", f.robots},
                      {"points", f.points},
                      {"weight", f.weight},
                      {"prior_weight", s.prior_weight},
                      {"mean_breakage", f.mean_breakage},
                      {"newest_observed_unix_ms", f.newest_observed_unix_ms},
                      {"last_report_id", f.last_report_id},
                      {"flagged_at_observed_unix_ms", optional_json(f.flagged_at_observed_unix_ms)},
                      {"flagged_by_report_id", optional_json(f.flagged_by_report_id)},
                      {"thresholds",
                       {{"flag_below", s.flag_below},
                        {"condemn_breakage", s.condemn_breakage},
                        {"supersede_s", s.supersede_s},
                        {"unflag_above", s.unflag_above},
                        {"half_life_s", s.half_life_s},
                        {"min_reports", s.min_reports},
                        {"min_points", s.min_points}}}};
  if (!operator_override.is_null()) j["operator_override"] = operator_override;
  if (!repair_confirmation.is_null()) j["repair_confirmation"] = repair_confirmation;
  return j.dump();
}

// (tile_version, last_report_id) from a stored evidence_json written by this
// rule; nullopt for anything else (older rule, hand-written validity).
std::optional<std::pair<std::int64_t, std::int64_t>> stored_progress(const std::string& evidence) {
  if (evidence.empty()) return std::nullopt;
  const nlohmann::json j = nlohmann::json::parse(evidence, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return std::nullopt;
  const auto rule = j.find("rule");
  if (rule == j.end() || !rule->is_string() || rule->get_ref<const std::string&>() != kValidityRuleVersion) {
    return std::nullopt;
  }
  const auto version = j.find("tile_version");
  const auto last = j.find("last_report_id");
  if (version == j.end() || last == j.end() || !version->is_number_integer() || !last->is_number_integer()) {
    return std::nullopt;
  }
  return std::make_pair(version->get<std::int64_t>(), last->get<std::int64_t>());
}

// An operator's verdict (PUT .../validity, api/routes_validity_override.cpp)
// supersedes the reports received before it; this rule's own evidence carries
// that cut-off forward as "operator_override" so later recomputations keep it.
// Returns {"at_unix_ms", "author", "reason"} or null.
nlohmann::json operator_override_of(const TileValidity& stored) {
  const nlohmann::json j = nlohmann::json::parse(stored.evidence_json, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return nullptr;
  const auto source = j.find("source");
  if (source != j.end() && source->is_string() && source->get_ref<const std::string&>() == "operator") {
    nlohmann::json o = {{"at_unix_ms", stored.updated_unix_ms}};
    for (const char* field : {"author", "reason"}) {
      if (const auto it = j.find(field); it != j.end()) o[field] = *it;
    }
    return o;
  }
  const auto carried = j.find("operator_override");
  if (carried != j.end() && carried->is_object()) {
    const auto at = carried->find("at_unix_ms");
    if (at != carried->end() && at->is_number_integer()) return *carried;
  }
  return nullptr;
}

}  // namespace

std::vector<TileKey> report_tile_keys(const std::vector<MismatchReport>& reports) {
  std::vector<TileKey> keys;
  keys.reserve(reports.size());
  for (const MismatchReport& r : reports) keys.push_back(r.key);
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return keys;
}

Result<std::vector<MismatchReport>> all_reports_of_tile(TileStore& store, MapId map, TileKey key) {
  std::vector<MismatchReport> all;
  std::int64_t after = 0;
  for (;;) {
    FLEETMAP_ASSIGN_OR_RETURN(std::vector<MismatchReport> page, store.list_reports(map, after, key, kReportPage));
    if (page.empty()) break;
    after = page.back().id;
    const bool last_page = page.size() < kReportPage;
    all.insert(all.end(), std::make_move_iterator(page.begin()), std::make_move_iterator(page.end()));
    if (last_page) break;
  }
  return all;
}

Result<TileValidityChange> recompute_tile_validity(TileStore& store, MapId map, TileKey key,
                                                   const ValidityFusionSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  std::lock_guard<std::mutex> lock(tile_lock(map, key));
  // Read before anything the fusion reads: a report or head stored after
  // this raises the generation, so the clear below leaves the tile listed.
  FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t backlog_generation, store.fusion_backlog_generation(map, key));

  TileHeadRef head;
  auto head_info = store.head(map, key);
  if (head_info.ok()) {
    head.version = head_info->version;
    head.created_unix_ms = head_info->created_unix_ms;
  } else if (head_info.status().code() != StatusCode::kNotFound) {
    return head_info.status();
  }
  // The operator's cut-off decides which reports count, so it is read first;
  // so does a repair's confirmation of this head (mapserver/validity_confirmation.hpp).
  nlohmann::json override_note = nullptr;
  nlohmann::json confirmation = nullptr;
  {
    auto stored = store.validity(map, key);
    if (!stored.ok() && stored.status().code() != StatusCode::kNotFound) return stored.status();
    if (stored.ok()) {
      override_note = operator_override_of(*stored);
      if (const auto c = repair_confirmation_of(*stored, head.version)) confirmation = nlohmann::json::parse(*c);
    }
    // The later of the two verdicts decides: each supersedes the reports received before it.
    for (const nlohmann::json* verdict : {&override_note, &confirmation}) {
      if (verdict->is_null()) continue;
      head.reports_since_received_unix_ms =
          std::max(head.reports_since_received_unix_ms, (*verdict)["at_unix_ms"].get<std::int64_t>());
    }
  }

  // Page by page: the fusion keeps only the head's counted reports, in
  // compact form, so a tile's long history is never held in memory at once.
  TileReportFusion fusion(head, settings);
  std::int64_t after = 0;
  for (;;) {
    FLEETMAP_ASSIGN_OR_RETURN(const std::vector<MismatchReport> page, store.list_reports(map, after, key, kReportPage));
    for (const MismatchReport& r : page) fusion.add(r);
    if (page.size() < kReportPage) break;
    after = page.back().id;
  }

  // Read again after the reports: another process may have stored a fusion
  // of more of them meanwhile.
  auto previous = store.validity(map, key);
  if (!previous.ok() && previous.status().code() != StatusCode::kNotFound) return previous.status();

  TileValidityChange change;
  change.fusion = std::move(fusion).finish();
  if (previous.ok()) {
    change.was_flagged = previous->flagged;
    // Another process stored a fusion of more reports for this version: keep it.
    const auto progress = stored_progress(previous->evidence_json);
    // The tile stays on the backlog: that fusion began after a report this
    // one did not see, so its own clear, or the next pass, settles it.
    if (progress && progress->first == head.version && progress->second > change.fusion.last_report_id) {
      change.validity = *previous;
      change.written = false;
      return change;
    }
  }
  change.validity.key = key;
  change.validity.score = change.fusion.score;
  change.validity.flagged = change.fusion.flagged;
  change.validity.evidence_json = evidence_json(change.fusion, head, settings, override_note, confirmation);
  change.validity.updated_unix_ms = 0;  // the store stamps it
  FLEETMAP_RETURN_IF_ERROR(store.put_validity(map, change.validity));
  change.written = true;
  if (backlog_generation > 0) FLEETMAP_RETURN_IF_ERROR(store.clear_fusion_backlog(map, key, backlog_generation));
  return change;
}

Result<BacklogFusionSummary> fuse_validity_backlog(TileStore& store, MapId map, const ValidityFusionSettings& settings,
                                                   std::size_t max_tiles) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  constexpr std::size_t kBacklogPage = 256;
  BacklogFusionSummary summary;
  std::optional<TileKey> after;
  while (summary.fused + summary.failed < max_tiles) {
    const std::size_t want = std::min(kBacklogPage, max_tiles - summary.fused - summary.failed);
    FLEETMAP_ASSIGN_OR_RETURN(const std::vector<TileKey> page, store.list_fusion_backlog(map, after, want));
    for (const TileKey& key : page) {
      auto change = recompute_tile_validity(store, map, key, settings);
      if (change.ok()) {
        ++summary.fused;
      } else {
        // Left listed for the next pass; one bad tile does not stop the others.
        if (summary.failed++ == 0)
          summary.first_error = change.status().with_context("validity of tile (" + std::to_string(key.ix) + "," +
                                                             std::to_string(key.iy) + ")");
      }
    }
    if (page.size() < want) break;
    after = page.back();
  }
  return summary;
}

Result<ValidityUpdateSummary> update_tile_validity(TileStore& store, MapId map, std::vector<TileKey> keys,
                                                   const ValidityFusionSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  std::unordered_set<TileKey, TileKeyHash> seen;
  ValidityUpdateSummary summary;
  for (const TileKey& key : keys) {
    if (!seen.insert(key).second) continue;
    auto change = recompute_tile_validity(store, map, key, settings);
    if (!change.ok()) {
      return change.status().with_context("validity of tile (" + std::to_string(key.ix) + "," + std::to_string(key.iy) +
                                          ")");
    }
    const bool now = change->validity.flagged;
    summary.flagged += now ? 1 : 0;
    summary.newly_flagged += (now && !change->was_flagged) ? 1 : 0;
    summary.unflagged += (!now && change->was_flagged) ? 1 : 0;
    summary.tiles.push_back(std::move(*change));
  }
  return summary;
}

Result<ValidityUpdateSummary> update_all_validity(TileStore& store, MapId map, const ValidityFusionSettings& settings) {
  std::vector<MismatchReport> page;
  std::vector<TileKey> keys;
  std::int64_t after = 0;
  for (;;) {
    FLEETMAP_ASSIGN_OR_RETURN(page, store.list_reports(map, after, std::nullopt, kReportPage));
    if (page.empty()) break;
    after = page.back().id;
    for (const MismatchReport& r : page) keys.push_back(r.key);
    if (page.size() < kReportPage) break;
  }
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileValidity> scored, store.list_validity(map, /*flagged_only=*/false));
  for (const TileValidity& v : scored) keys.push_back(v.key);
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return update_tile_validity(store, map, std::move(keys), settings);
}

}  // namespace fleetmap
