// The read-back at the end of a `fleetmap loadtest` run: the server's state
// against what it acknowledged (the invariants in cmd_loadtest.cpp's header).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "storage/status.hpp"
#include "tools/loadtest_run.hpp"

namespace fleetmap::tools::loadtest {

Result<json> get_json(Http& http, const std::string& path, const std::string& token);

Result<MapShape> read_shape(Http& http, const Target& t, const std::string& token);

// Each check appends what it found wrong; an empty list is a pass.
void check_commits(Http& http, const Target& t, const LoadOptions& o, RunState& state, const std::string& run_id,
                   std::vector<std::string>& violations);

void check_feed(Http& http, const Target& t, const LoadOptions& o, const MapShape& shape, RunState& state,
                std::vector<std::string>& violations, std::int64_t& end_revision);

void check_reports(Http& http, const Target& t, const LoadOptions& o, RunState& state, const std::string& run_id,
                   std::vector<std::string>& violations, std::uint64_t& acked_total);

}  // namespace fleetmap::tools::loadtest
