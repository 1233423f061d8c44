#include "repair/repair_commit.hpp"

#include <nlohmann/json.hpp>

#include "mapserver/validity_confirmation.hpp"

namespace fleetmap {

Result<std::optional<TileVersionInfo>> StoreRepairLedger::head(TileKey key) {
  auto h = store_.head(map_, key);
  if (h.ok()) return std::optional<TileVersionInfo>(std::move(*h));
  if (h.status().code() == StatusCode::kNotFound) return std::optional<TileVersionInfo>();
  return h.status();
}

Result<TileVersionInfo> StoreRepairLedger::commit(const CommitRequest& request) { return store_.commit(map_, request); }

Result<TileVersionInfo> StoreRepairLedger::publish(TileKey key, std::int64_t version, const std::string& author) {
  return store_.publish_version(map_, key, version, author);
}

StoreRepairMap::StoreRepairMap(std::shared_ptr<TileStore> store, std::unique_ptr<StoreTileSource> source,
                               std::string uri)
    : store_(std::move(store)), source_(std::move(source)), ledger_(*store_, source_->map().id), uri_(std::move(uri)) {}

Result<std::unique_ptr<StoreRepairMap>> StoreRepairMap::open(std::shared_ptr<TileStore> store,
                                                             const std::string& map_name, std::string store_uri) {
  if (!store) return InvalidArgument("repair map: no store");
  FLEETMAP_ASSIGN_OR_RETURN(auto source, StoreTileSource::open(store, map_name));
  return std::unique_ptr<StoreRepairMap>(new StoreRepairMap(std::move(store), std::move(source), std::move(store_uri)));
}

Result<std::vector<TileValidity>> StoreRepairMap::flagged() {
  return store_->list_validity(info().id, /*flagged_only=*/true);
}

Result<TileValidity> StoreRepairMap::confirm_head(TileKey key, std::int64_t head_version, const std::string& author,
                                                  const std::string& evidence_json) {
  return confirm_tile_head(*store_, info().id, key, head_version, author, evidence_json);
}

std::string StoreRepairMap::describe() const {
  return "map '" + info().name + "' in store " + (uri_.empty() ? std::string("(unnamed)") : uri_);
}

namespace {

Result<nlohmann::json> parse_evidence(const std::string& text) {
  nlohmann::json evidence = nlohmann::json::parse(text.empty() ? "{}" : text, nullptr, /*allow_exceptions=*/false);
  if (evidence.is_discarded() || !evidence.is_object()) {
    return InvalidArgument("repair commit: evidence_json must be a JSON object");
  }
  return evidence;
}

}  // namespace

Result<RepairCommitOutcome> commit_repair(RepairLedger& ledger, const RepairCommitRequest& request) {
  if (request.author.empty()) return InvalidArgument("repair commit: an author is required");
  if (request.max_retries < 0) return InvalidArgument("repair commit: max_retries must be >= 0");
  TileCloud cloud = request.cloud;
  cloud.key = request.key;
  FLEETMAP_ASSIGN_OR_RETURN(std::string blob, encode_tile(cloud, request.codec));
  FLEETMAP_ASSIGN_OR_RETURN(nlohmann::json evidence, parse_evidence(request.evidence_json));

  RepairCommitOutcome out;
  bool publish = request.publish;
  std::optional<std::int64_t> based_on = request.based_on_version;
  for (int attempt = 0;; ++attempt) {
    CommitRequest c;
    c.key = request.key;
    c.based_on_version = based_on;
    c.blob = blob;
    c.point_count = cloud.points.size();
    c.author = request.author;
    c.source = VersionSource::kRepair;
    c.state = VersionState::kProposed;
    c.message = request.message;
    if (attempt > 0) evidence["conflict_retries"] = attempt;
    evidence["replaces_version"] = based_on ? nlohmann::json(*based_on) : nlohmann::json(nullptr);
    c.evidence_json = evidence.dump();
    auto committed = ledger.commit(c);
    if (committed.ok()) {
      out.proposed = *committed;
      out.conflict_retries = attempt;
      out.replaced_version = based_on;
      break;
    }
    if (committed.status().code() != StatusCode::kAborted || attempt >= request.max_retries) {
      return committed.status();
    }
    // The head moved on: read it, judge the rebuild against the map as it
    // now is, and retry on it.
    FLEETMAP_ASSIGN_OR_RETURN(const std::optional<TileVersionInfo> head, ledger.head(request.key));
    based_on = head ? std::optional<std::int64_t>(head->version) : std::nullopt;
    if (request.revalidate) {
      FLEETMAP_ASSIGN_OR_RETURN(RepairRevalidation again, request.revalidate(head));
      FLEETMAP_ASSIGN_OR_RETURN(evidence, parse_evidence(again.evidence_json));
      evidence["revalidated_on_version"] = based_on ? nlohmann::json(*based_on) : nlohmann::json(nullptr);
      publish = again.publish;
      out.revalidated = true;
    }
  }
  if (publish) {
    auto published = ledger.publish(request.key, out.proposed.version, request.author);
    if (published.ok()) {
      out.published = *published;
    } else {
      out.publish_error = published.status().to_string();
    }
  }
  return out;
}

Result<RepairCommitOutcome> commit_repair(TileStore& store, MapId map, const RepairCommitRequest& request) {
  StoreRepairLedger ledger(store, map);
  return commit_repair(ledger, request);
}

}  // namespace fleetmap
