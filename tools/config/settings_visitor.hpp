// One description of every setting a settings file may hold, walked by
// visitors: the loader (settings_file.cpp) reads each key from the file into
// the struct, the dumper writes each one out with its comment, and tests
// walk the same list. A setting is described once, next to its unit and
// range (settings_schema.hpp), so the file format, the dump and the checks
// cannot drift apart.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace fleetmap::tools {

// Allowed values of a number: [min, max], each end open when said so.
struct NumberRange {
  double min = -std::numeric_limits<double>::max();
  double max = std::numeric_limits<double>::max();
  bool min_open = false;
  bool max_open = false;

  bool contains(double v) const { return (min_open ? v > min : v >= min) && (max_open ? v < max : v <= max); }
  // "(0, 1]", "[0, inf)": for error messages and the dump's comments.
  std::string describe() const;
};

// Common ranges.
inline constexpr double kUnbounded = std::numeric_limits<double>::max();
inline NumberRange positive(double max = kUnbounded) { return {0.0, max, true, false}; }
inline NumberRange non_negative(double max = kUnbounded) { return {0.0, max, false, false}; }
inline NumberRange closed(double min, double max) { return {min, max, false, false}; }
inline NumberRange fraction() { return {0.0, 1.0, false, false}; }

class SettingsVisitor {
 public:
  virtual ~SettingsVisitor() = default;

  // The keys `body` visits belong to the table `name` (nested in the
  // current one). A table's own keys come before its sub-tables.
  virtual void table(const char* name, const char* comment, const std::function<void()>& body) = 0;
  virtual void number(const char* key, double& value, const NumberRange& range, const char* comment) = 0;
  virtual void integer(const char* key, std::int64_t& value, std::int64_t min, std::int64_t max,
                       const char* comment) = 0;
  virtual void flag(const char* key, bool& value, const char* comment) = 0;
  // `choices` empty: any text up to kMaxTextBytes.
  virtual void text(const char* key, std::string& value, const std::vector<std::string>& choices,
                    const char* comment) = 0;
  virtual void integer_list(const char* key, std::vector<int>& value, int min, int max, std::size_t max_count,
                            const char* comment) = 0;
  virtual void text_list(const char* key, std::vector<std::string>& value, std::size_t max_count,
                         const char* comment) = 0;

  static constexpr std::size_t kMaxTextBytes = 4096;

  // Any integer type through integer().
  template <typename Int>
  void count(const char* key, Int& value, std::int64_t min, std::int64_t max, const char* comment) {
    std::int64_t v = static_cast<std::int64_t>(value);
    integer(key, v, min, max, comment);
    value = static_cast<Int>(v);
  }
  // An enum through text(), by the names given.
  template <typename Enum>
  void choice(const char* key, Enum& value, const std::vector<std::pair<Enum, const char*>>& names,
              const char* comment) {
    std::vector<std::string> choices;
    std::string current;
    for (const auto& [e, name] : names) {
      choices.emplace_back(name);
      if (e == value) current = name;
    }
    text(key, current, choices, comment);
    for (const auto& [e, name] : names) {
      if (current == name) value = e;
    }
  }
};

}  // namespace fleetmap::tools
