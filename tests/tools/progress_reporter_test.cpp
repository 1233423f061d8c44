// The progress line of long commands (tools/progress_reporter.hpp): its text
// (done, rate, time left), drawn when stderr is a terminal (a pseudo
// terminal here), and nothing at all when stderr is a file or a pipe.
#include "tools/progress_reporter.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace fleetmap::tools {
namespace {

namespace fs = std::filesystem;

// Points fd 2 at `fd` for the scope, then puts the original back.
class StderrRedirect {
 public:
  explicit StderrRedirect(int fd) : saved_(::dup(STDERR_FILENO)) {
    std::fflush(stderr);
    ::dup2(fd, STDERR_FILENO);
  }
  ~StderrRedirect() {
    std::fflush(stderr);
    ::dup2(saved_, STDERR_FILENO);
    ::close(saved_);
  }

 private:
  int saved_;
};

TEST(ProgressReporter, LineShowsDoneRateAndTimeLeft) {
  EXPECT_EQ(ProgressReporter::format("localize", "s of data", 120.0, 800.0, 15.0),
            "localize: 120.0 of 800.0 s of data (15%), 8.0 s of data/s, 1m25s left");
  EXPECT_EQ(ProgressReporter::format("repair", "stretches", 3.0, 3.0, 2.0),
            "repair: 3.0 of 3.0 stretches (100%), 1.5 stretches/s");
  EXPECT_EQ(ProgressReporter::format("eval-detection", "scans", 0.0, 8000.0, 0.0),
            "eval-detection: 0.0 of 8000.0 scans (0%)");
  EXPECT_EQ(ProgressReporter::format("import", "points", 5.0, 0.0, 1.0), "import: 5.0 points, 5.0 points/s");
  EXPECT_EQ(ProgressReporter::format("import: reading", "M points", 0.1, 0.2, 0.001),
            "import: reading: 0.1 of 0.2 M points (50%)");
  EXPECT_EQ(ProgressReporter::format("sim", "s", 10.0, 8000.0, 10.0),
            "sim: 10.0 of 8000.0 s (0%), 1.0 s/s, 2h13m left");
}

TEST(ProgressReporter, QuietWhenStderrIsAFile) {
  const fs::path log = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "progress_reporter_quiet.txt";
  fs::create_directories(log.parent_path());
  const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  ASSERT_GE(fd, 0);
  {
    StderrRedirect redirect(fd);
    ProgressReporter progress("localize", "s of data", 10.0);
    EXPECT_FALSE(progress.enabled());
    for (int i = 0; i <= 10; ++i) progress.update(i);
  }
  ::close(fd);
  EXPECT_EQ(fs::file_size(log), 0u);
}

TEST(ProgressReporter, DrawnOnATerminal) {
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY);
  if (master < 0 || ::grantpt(master) != 0 || ::unlockpt(master) != 0) GTEST_SKIP() << "no pseudo terminal";
  const int slave = ::open(::ptsname(master), O_RDWR | O_NOCTTY);
  ASSERT_GE(slave, 0);
  {
    StderrRedirect redirect(slave);
    ProgressReporter progress("localize", "s of data", 10.0);
    EXPECT_TRUE(progress.enabled());
    progress.update(5.0);
    progress.update(6.0);  // within the redraw interval: not drawn
    progress.finish();
    progress.update(7.0);  // after finish: nothing
  }
  ::close(slave);
  char buf[1024];
  const ssize_t n = ::read(master, buf, sizeof(buf));
  ::close(master);
  ASSERT_GT(n, 0);
  const std::string drawn(buf, static_cast<std::size_t>(n));
  EXPECT_NE(drawn.find("\rlocalize: 5.0 of 10.0 s of data (50%)"), std::string::npos) << drawn;
  EXPECT_EQ(drawn.find("6.0 of"), std::string::npos) << drawn;
  EXPECT_EQ(drawn.find("7.0 of"), std::string::npos) << drawn;
}

}  // namespace
}  // namespace fleetmap::tools
