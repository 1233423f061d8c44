// `fleetmap --version` prints "fleetmap VERSION (commit HASH)": the CMake
// project version and the commit the build was configured from
// (cmake/GitCommit.cmake), so a bug report names the exact build.
#include <gtest/gtest.h>

#include <cctype>
#include <filesystem>
#include <string>

#include "tests/sim/cli_test_run.hpp"

namespace fleetmap {
namespace {

namespace fs = std::filesystem;
using sim::testing::read_text;
using sim::testing::run_command;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "version_cli";
  fs::create_directories(dir);
  return dir / name;
}

std::string first_line(const std::string& text) { return text.substr(0, text.find('\n')); }

bool is_hex_hash(const std::string& s) {
  if (s.size() < 7) return false;
  for (char c : s) {
    if (!std::isxdigit(static_cast<unsigned char>(c)) || std::isupper(static_cast<unsigned char>(c))) return false;
  }
  return true;
}

TEST(VersionCli, PrintsTheProjectVersionAndTheCommit) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path out = scratch("version.txt");
  ASSERT_EQ(run_command(kFleetmap.string() + " --version > " + out.string() + " 2>&1"), 0) << read_text(out);
  const std::string line = first_line(read_text(out));

  const std::string prefix = std::string("fleetmap ") + FLEETMAP_PROJECT_VERSION + " (commit ";
  ASSERT_EQ(line.rfind(prefix, 0), 0u) << line;
  ASSERT_EQ(line.back(), ')') << line;
  const std::string commit = line.substr(prefix.size(), line.size() - prefix.size() - 1);
  EXPECT_TRUE(commit == "unknown" || is_hex_hash(commit)) << commit;

  // Built from a git checkout: the commit is the checkout's HEAD (CMake
  // re-runs when HEAD moves, so it is never the commit of an older build).
  const fs::path head = scratch("head.txt");
  if (run_command("git -C " + std::string(FLEETMAP_SOURCE_DIR) + " rev-parse HEAD > " + head.string() +
                  " 2> /dev/null") == 0) {
    const std::string full = first_line(read_text(head));
    ASSERT_TRUE(is_hex_hash(commit)) << "a git checkout printed commit " << commit;
    EXPECT_EQ(full.rfind(commit, 0), 0u) << "printed " << commit << ", HEAD is " << full
                                         << " (a binary built before the last commit: rebuild)";
  }
}

}  // namespace
}  // namespace fleetmap
