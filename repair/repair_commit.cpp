#include "repair/repair_commit.hpp"

#include <nlohmann/json.hpp>

namespace fleetmap {

Result<RepairCommitOutcome> commit_repair(TileStore& store, MapId map, const RepairCommitRequest& request) {
  if (request.author.empty()) return InvalidArgument("repair commit: an author is required");
  if (request.max_retries < 0) return InvalidArgument("repair commit: max_retries must be >= 0");
  TileCloud cloud = request.cloud;
  cloud.key = request.key;
  FLEETMAP_ASSIGN_OR_RETURN(std::string blob, encode_tile(cloud, request.codec));
  nlohmann::json evidence = nlohmann::json::parse(request.evidence_json.empty() ? "{}" : request.evidence_json,
                                                  nullptr, /*allow_exceptions=*/false);
  if (evidence.is_discarded() || !evidence.is_object()) {
    return InvalidArgument("repair commit: evidence_json must be a JSON object");
  }

  RepairCommitOutcome out;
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
    auto committed = store.commit(map, c);
    if (committed.ok()) {
      out.proposed = *committed;
      out.conflict_retries = attempt;
      out.replaced_version = based_on;
      break;
    }
    if (committed.status().code() != StatusCode::kAborted || attempt >= request.max_retries) {
      return committed.status();
    }
    // The head moved on: retry on the new head.
    auto head = store.head(map, request.key);
    if (head.ok()) {
      based_on = head->version;
    } else if (head.status().code() == StatusCode::kNotFound) {
      based_on = std::nullopt;
    } else {
      return head.status();
    }
  }
  if (request.publish) {
    auto published = store.publish_version(map, request.key, out.proposed.version, request.author);
    if (published.ok()) {
      out.published = *published;
    } else {
      out.publish_error = published.status().to_string();
    }
  }
  return out;
}

}  // namespace fleetmap
