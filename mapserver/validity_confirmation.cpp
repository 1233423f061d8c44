#include "mapserver/validity_confirmation.hpp"

#include <chrono>
#include <nlohmann/json.hpp>

namespace fleetmap {
namespace {

bool is_string(const nlohmann::json& j, const char* field, const char* value) {
  const auto it = j.find(field);
  return it != j.end() && it->is_string() && it->get_ref<const std::string&>() == value;
}

bool is_confirmation_of(const nlohmann::json& j, std::int64_t head_version) {
  const auto version = j.find("tile_version");
  const auto at = j.find("at_unix_ms");
  return version != j.end() && version->is_number_integer() && version->get<std::int64_t>() == head_version &&
         at != j.end() && at->is_number_integer();
}

}  // namespace

Result<TileValidity> confirm_tile_head(TileStore& store, MapId map, TileKey key, std::int64_t head_version,
                                       const std::string& author, const std::string& evidence_json,
                                       std::int64_t now_unix_ms) {
  if (author.empty()) return InvalidArgument("confirmation: an author is required");
  if (evidence_json.size() > kMaxConfirmationEvidenceBytes) {
    return InvalidArgument("confirmation: evidence larger than " + std::to_string(kMaxConfirmationEvidenceBytes) +
                           " bytes");
  }
  const nlohmann::json evidence = nlohmann::json::parse(evidence_json, nullptr, /*allow_exceptions=*/false);
  if (evidence.is_discarded() || !evidence.is_object()) {
    return InvalidArgument("confirmation: evidence must be a JSON object");
  }
  FLEETMAP_ASSIGN_OR_RETURN(const TileVersionInfo head, store.head(map, key));
  if (head.version != head_version) {
    return Aborted("confirmation: the head of the tile is v" + std::to_string(head.version) + ", not the compared v" +
                   std::to_string(head_version));
  }
  if (now_unix_ms <= 0) {
    now_unix_ms =
        std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
            .count();
  }
  TileValidity v;
  v.key = key;
  v.score = 1.0;
  v.flagged = false;
  v.updated_unix_ms = now_unix_ms;
  v.evidence_json = nlohmann::json{{"source", kRepairConfirmationSource}, {"outcome", kRepairConfirmationOutcome},
                                   {"tile_version", head_version},        {"author", author},
                                   {"at_unix_ms", now_unix_ms},           {"evidence", evidence}}
                        .dump();
  FLEETMAP_RETURN_IF_ERROR(store.put_validity(map, v));
  return v;
}

std::optional<std::string> repair_confirmation_of(const TileValidity& stored, std::int64_t head_version) {
  const nlohmann::json j = nlohmann::json::parse(stored.evidence_json, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return std::nullopt;
  if (is_string(j, "source", kRepairConfirmationSource) && is_string(j, "outcome", kRepairConfirmationOutcome)) {
    if (!is_confirmation_of(j, head_version)) return std::nullopt;
    nlohmann::json c = {{"at_unix_ms", j["at_unix_ms"]}, {"tile_version", j["tile_version"]}};
    for (const char* field : {"author", "evidence"}) {
      if (const auto it = j.find(field); it != j.end()) c[field] = *it;
    }
    return c.dump();
  }
  const auto carried = j.find("repair_confirmation");
  if (carried != j.end() && carried->is_object() && is_confirmation_of(*carried, head_version)) return carried->dump();
  return std::nullopt;
}

}  // namespace fleetmap
