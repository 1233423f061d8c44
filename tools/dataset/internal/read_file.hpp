// Whole-file reads for the dataset's small files. Private to tools/dataset.
#pragma once

#include <cstdio>
#include <string>

#include "storage/status.hpp"

namespace fleetmap::dataset::internal {

// Reads the whole file with stdio (GCC 12 reports false null-dereference
// warnings through std::istreambuf_iterator at -O2).
inline Result<std::string> read_whole_file(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return NotFound("cannot open " + path);
  std::string out;
  char buf[1 << 16];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return Unavailable("cannot read " + path);
  return out;
}

}  // namespace fleetmap::dataset::internal
