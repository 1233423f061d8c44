#include "tools/config/settings_file.hpp"

#include <sys/stat.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cassert>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>
#include <vector>

namespace fleetmap::tools {
namespace {

// The shortest text that reads back to the same double.
std::string shortest(double v) {
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, ec == std::errc() ? end : buf);
}

// ...in TOML's float syntax: an integral value keeps a ".0".
std::string format_number(double v) {
  std::string s = shortest(v);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

}  // namespace

std::string NumberRange::describe() const {
  const bool no_min = min <= -std::numeric_limits<double>::max();
  const bool no_max = max >= std::numeric_limits<double>::max();
  if (no_min && no_max) return "any finite number";
  if (no_max) return std::string(min_open ? "> " : ">= ") + shortest(min);
  if (no_min) return std::string(max_open ? "< " : "<= ") + shortest(max);
  return std::string(min_open ? "(" : "[") + shortest(min) + ", " + shortest(max) + (max_open ? ")" : "]");
}

struct SettingsFile::Parsed {
  toml::table root;
  std::string source_name;
};

namespace {

constexpr std::size_t kMaxReportedErrors = 20;

// "localize.scan.leaf_size_m" for messages; with `separator` '\x1f' the
// schema's own key, which a quoted key holding dots ("localize.scan" = 1)
// cannot imitate.
std::string join_path(const std::vector<std::string>& path, const std::string& key, char separator = '.') {
  std::string out;
  for (const std::string& p : path) out += p + separator;
  return out + key;
}

constexpr char kSchemaSeparator = '\x1f';

std::string quoted(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (u < 0x20 || u == 0x7f) {
      char esc[8];
      std::snprintf(esc, sizeof(esc), "\\u%04x", u);
      out += esc;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string integer_range(std::int64_t min, std::int64_t max) {
  return "[" + std::to_string(min) + ", " + std::to_string(max) + "]";
}

// What a node holds, for "expected a number, got a string".
const char* type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a float";
    case toml::node_type::boolean: return "a boolean";
    default: return "a date or time";
  }
}

// Reads the keys of the schema from the file into the struct, collecting
// every error with its line; then lists the file's keys the schema lacks.
class Loader final : public SettingsVisitor {
 public:
  Loader(const toml::table& root, const std::string& source) : root_(root), source_(source), current_(&root) {}

  void table(const char* name, const char*, const std::function<void()>& body) override {
    const std::string full = join_path(path_, name);
    known_tables_.insert(join_path(path_, name, kSchemaSeparator));
    const toml::table* saved = current_;
    const toml::node* node = current_ != nullptr ? current_->get(name) : nullptr;
    if (node != nullptr && !node->is_table()) {
      error(*node, "'" + full + "' must be a table, got " + type_name(*node));
      current_ = nullptr;
    } else {
      current_ = node != nullptr ? node->as_table() : nullptr;
    }
    path_.emplace_back(name);
    body();
    path_.pop_back();
    current_ = saved;
  }

  void number(const char* key, double& value, const NumberRange& range, const char*) override {
    const toml::node* node = find(key);
    if (node == nullptr) return;
    double v = 0.0;
    if (const auto* f = node->as_floating_point()) {
      v = f->get();
    } else if (const auto* i = node->as_integer()) {
      v = static_cast<double>(i->get());
    } else {
      return wrong_type(*node, key, "a number");
    }
    if (!std::isfinite(v)) {
      return error(*node, join_path(path_, key) + " = " + format_number(v) +
                              " is not a finite number (allowed: " + range.describe() + ")");
    }
    if (!range.contains(v)) {
      return error(*node, join_path(path_, key) + " = " + format_number(v) +
                              " is out of range (allowed: " + range.describe() + ")");
    }
    value = v;
  }

  void integer(const char* key, std::int64_t& value, std::int64_t min, std::int64_t max, const char*) override {
    const toml::node* node = find(key);
    if (node == nullptr) return;
    const auto* i = node->as_integer();
    if (i == nullptr) return wrong_type(*node, key, "an integer");
    const std::int64_t v = i->get();
    if (v < min || v > max) {
      return error(*node, join_path(path_, key) + " = " + std::to_string(v) +
                              " is out of range (allowed: " + integer_range(min, max) + ")");
    }
    value = v;
  }

  void flag(const char* key, bool& value, const char*) override {
    const toml::node* node = find(key);
    if (node == nullptr) return;
    const auto* b = node->as_boolean();
    if (b == nullptr) return wrong_type(*node, key, "true or false");
    value = b->get();
  }

  void text(const char* key, std::string& value, const std::vector<std::string>& choices, const char*) override {
    const toml::node* node = find(key);
    if (node == nullptr) return;
    const auto* s = node->as_string();
    if (s == nullptr) return wrong_type(*node, key, "a string");
    const std::string& v = s->get();
    if (v.size() > kMaxTextBytes) {
      return error(*node, join_path(path_, key) + " is longer than " + std::to_string(kMaxTextBytes) + " bytes");
    }
    if (!choices.empty() && std::find(choices.begin(), choices.end(), v) == choices.end()) {
      std::string allowed;
      for (const std::string& c : choices) allowed += (allowed.empty() ? "" : ", ") + c;
      return error(*node, join_path(path_, key) + " = " + quoted(v) + " is not one of " + allowed);
    }
    value = v;
  }

  void integer_list(const char* key, std::vector<int>& value, int min, int max, std::size_t max_count,
                    const char*) override {
    const toml::node* node = find(key);
    if (node == nullptr) return;
    const auto* a = node->as_array();
    if (a == nullptr) return wrong_type(*node, key, "an array of integers");
    if (a->size() > max_count) {
      return error(*node, join_path(path_, key) + " holds " + std::to_string(a->size()) + " values (at most " +
                              std::to_string(max_count) + ")");
    }
    std::vector<int> out;
    for (const toml::node& e : *a) {
      const auto* i = e.as_integer();
      if (i == nullptr) return wrong_type(e, key, "an array of integers");
      if (i->get() < min || i->get() > max) {
        return error(e, join_path(path_, key) + " holds " + std::to_string(i->get()) +
                            ", out of range (allowed: " + integer_range(min, max) + ")");
      }
      out.push_back(static_cast<int>(i->get()));
    }
    value = std::move(out);
  }

  void text_list(const char* key, std::vector<std::string>& value, std::size_t max_count, const char*) override {
    const toml::node* node = find(key);
    if (node == nullptr) return;
    const auto* a = node->as_array();
    if (a == nullptr) return wrong_type(*node, key, "an array of strings");
    if (a->size() > max_count) {
      return error(*node, join_path(path_, key) + " holds " + std::to_string(a->size()) + " values (at most " +
                              std::to_string(max_count) + ")");
    }
    std::vector<std::string> out;
    for (const toml::node& e : *a) {
      const auto* s = e.as_string();
      if (s == nullptr) return wrong_type(e, key, "an array of strings");
      if (s->get().size() > kMaxTextBytes) return error(e, join_path(path_, key) + " holds a string that is too long");
      out.push_back(s->get());
    }
    value = std::move(out);
  }

  // Every key of the file the visits did not name is an error.
  Status finish() {
    std::vector<std::string> path;
    find_unknown(root_, path);
    if (errors_.empty()) return Status::Ok();
    // In the file's order, whichever pass found them.
    std::stable_sort(errors_.begin(), errors_.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    std::string message;
    for (std::size_t i = 0; i < errors_.size() && i < kMaxReportedErrors; ++i) {
      message += (i == 0 ? "" : "\n  ") + errors_[i].second;
    }
    if (errors_.size() > kMaxReportedErrors) {
      message += "\n  ... and " + std::to_string(errors_.size() - kMaxReportedErrors) + " more";
    }
    return InvalidArgument(message);
  }

 private:
  const toml::node* find(const char* key) {
    known_keys_.insert(join_path(path_, key, kSchemaSeparator));
    return current_ != nullptr ? current_->get(key) : nullptr;
  }

  void find_unknown(const toml::table& table, std::vector<std::string>& path) {
    for (const auto& [key, node] : table) {
      const std::string name(key.str());
      const std::string full = join_path(path, name);
      const std::string schema_key = join_path(path, name, kSchemaSeparator);
      if (known_tables_.count(schema_key) != 0) {
        if (const auto* sub = node.as_table()) {
          path.push_back(name);
          find_unknown(*sub, path);
          path.pop_back();
        }
        continue;
      }
      if (known_keys_.count(schema_key) != 0) continue;
      const bool is_table = node.is_table();
      error_at(key.source().begin.line != 0 ? key.source() : node.source(),
               std::string(is_table ? "unknown table [" : "unknown key '") + full + (is_table ? "]" : "'"));
    }
  }

  void wrong_type(const toml::node& node, const char* key, const char* expected) {
    error(node, join_path(path_, key) + ": expected " + expected + ", got " + type_name(node));
  }
  void error(const toml::node& node, const std::string& message) { error_at(node.source(), message); }
  void error_at(const toml::source_region& where, const std::string& message) {
    errors_.emplace_back(where.begin.line, source_ + ":" + std::to_string(where.begin.line) + ": " + message);
  }

  const toml::table& root_;
  const std::string& source_;
  const toml::table* current_;
  std::vector<std::string> path_;
  std::set<std::string> known_keys_, known_tables_;
  std::vector<std::pair<toml::source_index, std::string>> errors_;  // (line, message)
};

// Writes every key with its comment, table by table.
class Dumper final : public SettingsVisitor {
 public:
  void table(const char* name, const char* comment, const std::function<void()>& body) override {
    path_.emplace_back(name);
    std::string header;
    for (const std::string& p : path_) header += (header.empty() ? "" : ".") + p;
    out_ << "\n# " << comment << "\n[" << header << "]\n";
    subtable_seen_.push_back(false);
    body();
    subtable_seen_.pop_back();
    path_.pop_back();
    if (!subtable_seen_.empty()) subtable_seen_.back() = true;
  }
  void number(const char* key, double& value, const NumberRange& range, const char* comment) override {
    line(key, format_number(value), std::string(comment) + "; " + range.describe());
  }
  void integer(const char* key, std::int64_t& value, std::int64_t min, std::int64_t max, const char* comment) override {
    line(key, std::to_string(value), std::string(comment) + "; integer in " + integer_range(min, max));
  }
  void flag(const char* key, bool& value, const char* comment) override {
    line(key, value ? "true" : "false", comment);
  }
  void text(const char* key, std::string& value, const std::vector<std::string>&, const char* comment) override {
    line(key, quoted(value), comment);
  }
  void integer_list(const char* key, std::vector<int>& value, int min, int max, std::size_t max_count,
                    const char* comment) override {
    std::string list = "[";
    for (std::size_t i = 0; i < value.size(); ++i) list += (i == 0 ? "" : ", ") + std::to_string(value[i]);
    line(key, list + "]",
         std::string(comment) + "; at most " + std::to_string(max_count) + " integers in " + integer_range(min, max));
  }
  void text_list(const char* key, std::vector<std::string>& value, std::size_t max_count,
                 const char* comment) override {
    std::string list = "[";
    for (std::size_t i = 0; i < value.size(); ++i) list += (i == 0 ? "" : ", ") + quoted(value[i]);
    line(key, list + "]", std::string(comment) + "; at most " + std::to_string(max_count));
  }

  std::string text() const { return out_.str(); }

 private:
  void line(const char* key, const std::string& value, const std::string& comment) {
    // TOML gives a table's keys to the last header: a key after a
    // sub-table would land in the sub-table (a schema bug, not user input).
    assert(subtable_seen_.empty() || !subtable_seen_.back());
    out_ << key << " = " << value << "  # " << comment << "\n";
  }

  std::ostringstream out_;
  std::vector<std::string> path_;
  std::vector<bool> subtable_seen_;
};

// Every command's settings, for checking a file whole.
struct AllSettings {
  LocalizerSettings localize;
  LoamLocalizerSettings loam;
  RepairSettings repair;
  ServeOptions serve;
  robot::RobotOptions robot;
};

void visit_all(SettingsVisitor& v, AllSettings& all) {
  visit_localize_settings(v, all.localize);
  visit_loam_settings(v, all.loam);
  visit_repair_settings(v, all.repair);
  visit_serve_options(v, all.serve);
  visit_robot_options(v, all.robot);
}

// Loads every command's tables: `target` into `member`, scratch defaults
// for the others (checked, then dropped).
template <typename T>
Status load_all(const toml::table& root, const std::string& source, T AllSettings::*member, T& target) {
  Loader loader(root, source);
  AllSettings all;
  all.*member = target;
  visit_all(loader, all);
  FLEETMAP_RETURN_IF_ERROR(loader.finish());
  target = std::move(all.*member);
  return Status::Ok();
}

Status with_source(const Status& st, const std::string& source) {
  if (st.ok()) return st;
  return InvalidArgument(source + ": " + st.message());
}

}  // namespace

Result<SettingsFile> SettingsFile::parse(std::string_view text, const std::string& source_name) {
  if (text.size() > kMaxSettingsFileBytes) {
    return ResourceExhausted(source_name + ": settings file of " + std::to_string(text.size()) +
                             " bytes is over the limit of " + std::to_string(kMaxSettingsFileBytes));
  }
  auto parsed = std::make_shared<Parsed>();
  parsed->source_name = source_name;
  try {
    parsed->root = toml::parse(text, source_name);
  } catch (const toml::parse_error& e) {
    return InvalidArgument(source_name + ":" + std::to_string(e.source().begin.line) + ":" +
                           std::to_string(e.source().begin.column) +
                           ": not valid TOML: " + std::string(e.description()));
  }
  // Every key checked now, before a command does any work.
  Loader loader(parsed->root, parsed->source_name);
  AllSettings all;
  visit_all(loader, all);
  FLEETMAP_RETURN_IF_ERROR(loader.finish());
  return SettingsFile(std::move(parsed));
}

Result<SettingsFile> SettingsFile::read(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return NotFound("settings file '" + path + "' not found");
  if (!S_ISREG(st.st_mode)) return InvalidArgument("settings file '" + path + "' is not a regular file");
  if (static_cast<std::size_t>(st.st_size) > kMaxSettingsFileBytes) {
    return ResourceExhausted("settings file '" + path + "' is " + std::to_string(st.st_size) +
                             " bytes, over the limit of " + std::to_string(kMaxSettingsFileBytes));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("settings file '" + path + "' cannot be opened");
  // Read at most one byte past the limit: the file may have grown since stat.
  std::string text(kMaxSettingsFileBytes + 1, '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  text.resize(static_cast<std::size_t>(in.gcount()));
  if (in.bad()) return Internal("settings file '" + path + "': read failed");
  return parse(text, path);
}

std::optional<std::string> SettingsFile::localize_method() const {
  if (const auto* m = parsed_->root["localize"]["method"].as_string()) return m->get();
  return std::nullopt;
}

bool SettingsFile::holds(const std::string& dotted_path) const {
  return static_cast<bool>(parsed_->root.at_path(dotted_path));
}

const std::string& SettingsFile::source_name() const { return parsed_->source_name; }

Status SettingsFile::apply_to(LocalizerSettings& settings) const {
  LocalizerSettings out = settings;
  FLEETMAP_RETURN_IF_ERROR(load_all(parsed_->root, parsed_->source_name, &AllSettings::localize, out));
  FLEETMAP_RETURN_IF_ERROR(with_source(out.validate(), parsed_->source_name));
  // validate() checks the mismatch monitor only when it is on; a file that
  // tunes it must be right before --detect-mismatch turns it on.
  FLEETMAP_RETURN_IF_ERROR(with_source(out.mismatch.validate(), parsed_->source_name));
  settings = std::move(out);
  return Status::Ok();
}

Status SettingsFile::apply_to(LoamLocalizerSettings& settings) const {
  LoamLocalizerSettings out = settings;
  FLEETMAP_RETURN_IF_ERROR(load_all(parsed_->root, parsed_->source_name, &AllSettings::loam, out));
  FLEETMAP_RETURN_IF_ERROR(with_source(out.validate(), parsed_->source_name));
  settings = std::move(out);
  return Status::Ok();
}

Status SettingsFile::apply_to(RepairSettings& settings) const {
  RepairSettings out = settings;
  FLEETMAP_RETURN_IF_ERROR(load_all(parsed_->root, parsed_->source_name, &AllSettings::repair, out));
  FLEETMAP_RETURN_IF_ERROR(with_source(out.rebuild.validate(), parsed_->source_name));
  FLEETMAP_RETURN_IF_ERROR(with_source(out.validation.validate(), parsed_->source_name));
  settings = std::move(out);
  return Status::Ok();
}

Status SettingsFile::apply_to(ServeOptions& options) const {
  ServeOptions out = options;
  FLEETMAP_RETURN_IF_ERROR(load_all(parsed_->root, parsed_->source_name, &AllSettings::serve, out));
  options = std::move(out);
  return Status::Ok();
}

Status SettingsFile::apply_to(robot::RobotOptions& options) const {
  robot::RobotOptions out = options;
  FLEETMAP_RETURN_IF_ERROR(load_all(parsed_->root, parsed_->source_name, &AllSettings::robot, out));
  const std::pair<const char*, const dataset::Extrinsic*> extrinsics[] = {
      {"lidar_to_base", &out.rig_metadata.lidar_to_base}, {"imu_to_base", &out.rig_metadata.imu_to_base}};
  for (const auto& [name, e] : extrinsics) {
    // As the dataset reader checks a rig's metadata.
    const double norm = e->rotation.norm();
    if (std::abs(norm - 1.0) > 1e-6) {
      return InvalidArgument(parsed_->source_name + ": robot.sensors." + name + ": (qx, qy, qz, qw) has norm " +
                             shortest(norm) + ", not a unit quaternion");
    }
  }
  options = std::move(out);
  return Status::Ok();
}

namespace {

constexpr const char* kDumpHeader =
    "# fleetmap settings file (docs/configuration.md). Every key is optional: a key left out\n"
    "# keeps its default, and command-line flags win over the file.\n";

}  // namespace

std::string dump_settings(const LocalizerSettings& settings) {
  Dumper d;
  LocalizerSettings copy = settings;
  visit_localize_settings(d, copy);
  return kDumpHeader + d.text();
}

std::string dump_settings(const LoamLocalizerSettings& settings) {
  Dumper d;
  // The method these tables tune, so that the file alone runs LOAM.
  std::string method = method_name(LocalizerMethod::kLoam);
  d.table("localize", "fleetmap localize (localizer/localizer_pipeline.hpp)",
          [&] { d.text("method", method, {}, "the method: loam takes the [loam] tables (--method wins)"); });
  LoamLocalizerSettings copy = settings;
  visit_loam_settings(d, copy);
  return kDumpHeader + d.text();
}

std::string dump_settings(const RepairSettings& settings) {
  Dumper d;
  RepairSettings copy = settings;
  visit_repair_settings(d, copy);
  return kDumpHeader + d.text();
}

std::string dump_settings(const LocalizerSettings& localizer, const robot::RobotOptions& options, bool rig_table) {
  Dumper d;
  LocalizerSettings localizer_copy = localizer;
  robot::RobotOptions copy = options;
  visit_localize_settings(d, localizer_copy);
  visit_robot_options(d, copy, rig_table);
  return kDumpHeader + d.text();
}

std::string dump_settings(const ServeOptions& options) {
  Dumper d;
  ServeOptions copy = options;
  visit_serve_options(d, copy);
  return kDumpHeader + d.text();
}

}  // namespace fleetmap::tools
