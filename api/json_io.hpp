// JSON shapes of the store's types as the HTTP API sends and accepts them.
// The server writes them, the robot-side client and the report uploader read
// them back, so both directions live here and stay in step. Field names are
// snake_case with units in the name (tile_size_m, created_unix_ms).
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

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

// What a parsed document may hold. Checked by a SAX pass before any DOM is
// built, so a hostile text costs its own bytes and no more: nlohmann's DOM
// takes tens of bytes per value (a body of 64 MB of '[' would take GBs), and
// copying or walking a deep DOM recurses.
struct JsonLimits {
  std::size_t max_depth = 64;               // nested arrays / objects
  std::size_t max_values = 2'000'000;       // scalars, arrays, objects and keys
  std::size_t max_string_bytes = 4u << 20;  // one string or key
};

// Parses text into JSON; kInvalidArgument when malformed (with the parser's
// position), beyond `limits`, or holding a number no double can hold (1e400).
Result<nlohmann::json> parse_json(std::string_view text, const JsonLimits& limits = {});
// Serialises, replacing invalid UTF-8 rather than throwing (stored text may
// hold any bytes a client sent); `indent` as nlohmann's dump.
std::string dump_json(const nlohmann::json& j, int indent = -1);

}  // namespace fleetmap::api
