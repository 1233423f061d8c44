// JSON shapes of the store's types as the HTTP API sends and accepts them.
// The server writes them, the robot-side client and the report uploader read
// them back, so both directions live here and stay in step. Field names are
// snake_case with units in the name (tile_size_m, created_unix_ms).
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::api {

nlohmann::json to_json(const TileKey& key);
nlohmann::json to_json(const MapInfo& info);
nlohmann::json to_json(const TileVersionInfo& info);
nlohmann::json to_json(const TileValidity& validity);
nlohmann::json to_json(const MismatchReport& report);
nlohmann::json to_json(const ApiToken& token);  // never includes the secret hash

Result<MapInfo> map_info_from_json(const nlohmann::json& j);
Result<TileVersionInfo> version_info_from_json(const nlohmann::json& j);
Result<TileValidity> validity_from_json(const nlohmann::json& j);
// A report as a robot sends it: store-assigned fields (id, received, author) are ignored.
Result<MismatchReport> report_from_json(const nlohmann::json& j);

// Parses text into JSON; kInvalidArgument (with the parser's position) when malformed.
Result<nlohmann::json> parse_json(const std::string& text);
// Serialises, replacing invalid UTF-8 rather than throwing.
std::string dump_json(const nlohmann::json& j);

}  // namespace fleetmap::api
