// Settings files (TOML, docs/configuration.md): `--config FILE` on
// `fleetmap localize`, `repair`, `serve` and `robot`, and the text of
// `fleetmap config dump`. The keys are those of settings_schema.hpp.
//
// Precedence: the defaults (with what the recording states) < the file <
// the command-line flags given. A key left out keeps its default.
//
// Strict on purpose: a typo in a tuning file must not be a setting silently
// ignored. Every unknown key or table, wrong type, non-finite or
// out-of-range value is an error naming the key, the line, the value and
// the allowed range; a file over kMaxSettingsFileBytes is refused unread.
#pragma once

#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "storage/status.hpp"
#include "tools/config/settings_schema.hpp"

namespace fleetmap::tools {

inline constexpr std::size_t kMaxSettingsFileBytes = std::size_t{1} << 20;

class SettingsFile {
 public:
  // kNotFound for a missing file, kResourceExhausted for one over
  // kMaxSettingsFileBytes, kInvalidArgument for a TOML syntax error (with
  // its line and column) and for any key that is unknown, of the wrong type
  // or out of range: every key is checked here, before a command does any
  // work.
  static Result<SettingsFile> read(const std::string& path);
  // `source_name` prefixes the error messages (a path, "<text>").
  static Result<SettingsFile> parse(std::string_view text, const std::string& source_name);

  // The file's [localize] method, when it names one (checked in apply_to).
  std::optional<std::string> localize_method() const;
  // Whether the file holds the table or key at `dotted_path` ("robot.sensors").
  bool holds(const std::string& dotted_path) const;

  // Sets every key the file holds; the others keep their values. The other
  // commands' tables are checked as well (one file may serve all three),
  // then the struct's own validate() for rules across keys.
  Status apply_to(LocalizerSettings& settings) const;
  Status apply_to(LoamLocalizerSettings& settings) const;  // [loam]: localize --method loam
  Status apply_to(RepairSettings& settings) const;
  Status apply_to(ServeOptions& options) const;
  // Also checks that the rig's quaternions are unit.
  Status apply_to(robot::RobotOptions& options) const;

  const std::string& source_name() const;

 private:
  struct Parsed;
  explicit SettingsFile(std::shared_ptr<const Parsed> parsed) : parsed_(std::move(parsed)) {}
  std::shared_ptr<const Parsed> parsed_;
};

// The settings as a settings file: every key, each with a comment of its
// unit, meaning and range. Loading the text and dumping again gives the
// same text.
std::string dump_settings(const LocalizerSettings& settings);
// With [localize] method = "loam" before the [loam] tables.
std::string dump_settings(const LoamLocalizerSettings& settings);
std::string dump_settings(const RepairSettings& settings);
std::string dump_settings(const ServeOptions& options);
// The robot's file: its localizer's [localize] tables, then [robot]; the
// [robot.sensors] tables only with `rig_table`.
std::string dump_settings(const LocalizerSettings& localizer, const robot::RobotOptions& options, bool rig_table);

}  // namespace fleetmap::tools
