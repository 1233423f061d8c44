// Fuzz target: a JSON request body as the server reads it (api/json_io.hpp):
// the bounded parse with the server's default limits, then every reader a
// route applies to the document. Nothing may crash, throw or hang; a
// document that parses must also serialise.
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string_view>

#include "api/api_server.hpp"
#include "api/json_io.hpp"

namespace {

void read_everything(const nlohmann::json& j) {
  (void)fleetmap::api::report_from_json(j);
  (void)fleetmap::api::version_info_from_json(j);
  (void)fleetmap::api::map_info_from_json(j);
  (void)fleetmap::api::validity_from_json(j);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const fleetmap::api::ApiServerSettings server;
  fleetmap::api::JsonLimits limits;
  limits.max_depth = server.max_json_depth;
  limits.max_values = server.max_json_values;
  const std::string_view text(reinterpret_cast<const char*>(data), data != nullptr ? size : 0);
  auto parsed = fleetmap::api::parse_json(text, limits);
  if (!parsed.ok()) return 0;
  const nlohmann::json& body = *parsed;
  // As POST /reports: one report, an array, or {"reports": [...]}.
  read_everything(body);
  const nlohmann::json* list = &body;
  if (body.is_object() && body.contains("reports")) list = &body["reports"];
  if (list->is_array()) {
    for (const auto& item : *list) read_everything(item);
  }
  (void)fleetmap::api::dump_json(body);
  return 0;
}
