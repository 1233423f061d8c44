// The progress lines of `fleetmap sim` and `fleetmap import` through the
// binary (tools/progress_reporter.hpp): on a terminal (a pseudo terminal
// from script(1)) they show the stage, done of total, the rate and the time
// left; written to a file the same commands print no progress line at all.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace fleetmap {
namespace {

namespace fs = std::filesystem;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int run(const std::string& command) {
  const int rc = std::system(command.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

// `command` on a pseudo terminal, everything it wrote into `log`.
int run_on_terminal(const std::string& command, const fs::path& log) {
  return run("script -qec '" + command + "' " + log.string() + " > /dev/null 2>&1 < /dev/null");
}

class ProgressCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
    if (run("command -v script > /dev/null") != 0) GTEST_SKIP() << "script(1) (bsdutils) not installed";
    dir_ = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "progress_cli" /
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  fs::path dir_;
};

TEST_F(ProgressCli, SimShowsTheStageRateAndTimeLeftOnATerminalOnly) {
  const std::string sim = kFleetmap.string() + " sim --duration 3 --no-prior-map --no-truth-scene --threads 1 --out ";
  const fs::path tty_log = dir_ / "tty.txt", file_log = dir_ / "file.txt";
  ASSERT_EQ(run_on_terminal(sim + (dir_ / "tty").string(), tty_log), 0) << read_text(tty_log);
  const std::string tty = read_text(tty_log);
  EXPECT_NE(tty.find("\rsim: lidar: "), std::string::npos) << tty;
  EXPECT_NE(tty.find(" sweeps ("), std::string::npos) << tty;
  ASSERT_EQ(run(sim + (dir_ / "file").string() + " > " + file_log.string() + " 2>&1"), 0) << read_text(file_log);
  EXPECT_EQ(read_text(file_log).find('\r'), std::string::npos) << read_text(file_log);
  EXPECT_NE(read_text(file_log).find("sim: lidar: "), std::string::npos) << "the stage lines stay";
}

TEST_F(ProgressCli, ImportShowsPointsReadOnATerminalOnly) {
  const fs::path pcd = dir_ / "cloud.pcd";
  {
    std::ofstream out(pcd);
    const int n = 200000;
    out << "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " << n
        << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << n << "\nDATA ascii\n";
    for (int i = 0; i < n; ++i) out << (i % 400) * 0.1 << " " << (i / 400) * 0.1 << " 0.5\n";
  }
  const std::string import = kFleetmap.string() + " import " + pcd.string() + " --origin 48.1,11.5,500 --db ";
  const fs::path tty_log = dir_ / "tty.txt", file_log = dir_ / "file.txt";
  ASSERT_EQ(run_on_terminal(import + (dir_ / "tty.db").string(), tty_log), 0) << read_text(tty_log);
  const std::string tty = read_text(tty_log);
  EXPECT_NE(tty.find("\rimport: reading: "), std::string::npos) << tty;
  EXPECT_NE(tty.find(" of 0.2 M points ("), std::string::npos) << tty;
  ASSERT_EQ(run(import + (dir_ / "file.db").string() + " > " + file_log.string() + " 2>&1"), 0) << read_text(file_log);
  EXPECT_EQ(read_text(file_log).find('\r'), std::string::npos) << read_text(file_log);
}

}  // namespace
}  // namespace fleetmap
