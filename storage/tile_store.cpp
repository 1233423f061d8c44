#include "storage/tile_store.hpp"

namespace fleetmap {

// These spellings are stored in databases and sent over HTTP: never rename.

const char* to_string(VersionSource source) {
  switch (source) {
    case VersionSource::kSurvey: return "survey";
    case VersionSource::kRepair: return "repair";
    case VersionSource::kManual: return "manual";
  }
  return "unknown";
}

const char* to_string(VersionState state) {
  switch (state) {
    case VersionState::kProposed: return "proposed";
    case VersionState::kPublished: return "published";
    case VersionState::kRejected: return "rejected";
  }
  return "unknown";
}

const char* to_string(Role role) {
  switch (role) {
    case Role::kReader: return "reader";
    case Role::kRobot: return "robot";
    case Role::kOperator: return "operator";
    case Role::kAdmin: return "admin";
  }
  return "unknown";
}

std::optional<VersionSource> parse_version_source(const std::string& text) {
  for (VersionSource s : {VersionSource::kSurvey, VersionSource::kRepair, VersionSource::kManual}) {
    if (text == to_string(s)) return s;
  }
  return std::nullopt;
}

std::optional<VersionState> parse_version_state(const std::string& text) {
  for (VersionState s : {VersionState::kProposed, VersionState::kPublished, VersionState::kRejected}) {
    if (text == to_string(s)) return s;
  }
  return std::nullopt;
}

std::optional<Role> parse_role(const std::string& text) {
  for (Role r : {Role::kReader, Role::kRobot, Role::kOperator, Role::kAdmin}) {
    if (text == to_string(r)) return r;
  }
  return std::nullopt;
}

}  // namespace fleetmap
