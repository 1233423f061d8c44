// The SDK as an integrator uses it (docs/sdk.md): `cmake --install` of this
// build into a scratch prefix, then examples/robot_integration configured
// with find_package(fleetmap) against that prefix alone, built, and run on a
// short simulated run whose prior map the installed `fleetmap import` put in
// a store. Its poses must follow the simulator's ground truth.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "tests/sim/cli_test_run.hpp"
#include "tools/dataset/dataset_reader.hpp"

namespace fleetmap {
namespace {

namespace fs = std::filesystem;
using sim::testing::read_text;
using sim::testing::run_command;

std::string quoted(const fs::path& p) { return "'" + p.string() + "'"; }

struct ExamplePose {
  double stamp_s = 0.0;
  Eigen::Vector3d position_m;
  std::string status;
};

// Ground truth at `t` by linear interpolation (the truth is denser than the poses).
std::optional<Eigen::Vector3d> truth_at(const std::vector<PoseStamped>& truth, double t) {
  auto after =
      std::lower_bound(truth.begin(), truth.end(), t, [](const PoseStamped& p, double s) { return p.stamp_s < s; });
  if (after == truth.begin() || after == truth.end()) return std::nullopt;
  const PoseStamped& b = *after;
  const PoseStamped& a = *(after - 1);
  const double w = (t - a.stamp_s) / (b.stamp_s - a.stamp_s);
  return a.position_m + w * (b.position_m - a.position_m);
}

TEST(SdkExample, BuildsAgainstTheInstalledPackageAndLocalizes) {
  const fs::path build = FLEETMAP_BINARY_DIR;
  if (!fs::exists(build / "tools" / "fleetmap")) GTEST_SKIP() << "fleetmap binary not built in " << build;
  const fs::path dir = build / "test_scratch" / "sdk_example";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path prefix = dir / "prefix";
  const std::string cmake = quoted(FLEETMAP_CMAKE_COMMAND);

  // 1. Install: the binary, the libraries, the headers with their folders, the config.
  ASSERT_EQ(run_command(cmake + " --install " + quoted(build) + " --prefix " + quoted(prefix) + " > " +
                        quoted(dir / "install.txt") + " 2>&1"),
            0)
      << read_text(dir / "install.txt");
  for (const char* file :
       {"bin/fleetmap", "include/fleetmap/localizer/localizer_pipeline.hpp", "include/fleetmap/storage/status.hpp",
        "include/fleetmap/tools/dataset/dataset_reader.hpp", "lib/cmake/fleetmap/fleetmapConfig.cmake",
        "lib/cmake/fleetmap/fleetmapConfigVersion.cmake", "lib/cmake/fleetmap/fleetmapTargets.cmake"}) {
    EXPECT_TRUE(fs::exists(prefix / file)) << file << " not installed";
  }
  EXPECT_FALSE(fs::exists(prefix / "include/fleetmap/storage/internal")) << "private headers were installed";

  // 2. A short simulated run and its prior map, imported by the installed binary.
  const fs::path dataset = dir / "sim";
  auto simulated = sim::run_simulation(sim::testing::short_cli_run(dataset.string()));
  ASSERT_TRUE(simulated.ok()) << simulated.status();
  const fs::path db = dir / "map.db";
  ASSERT_EQ(run_command(quoted(prefix / "bin/fleetmap") + " import --dataset " + quoted(dataset) + " --db " +
                        quoted(db) + " --map sim > " + quoted(dir / "import.txt") + " 2>&1"),
            0)
      << read_text(dir / "import.txt");

  // 3. The example, configured against the prefix only (as with -DCMAKE_PREFIX_PATH=/opt/fleetmap).
  std::string configure = cmake + " -S " + quoted(fs::path(FLEETMAP_SOURCE_DIR) / "examples/robot_integration") +
                          " -B " + quoted(dir / "example") + " -G '" FLEETMAP_CMAKE_GENERATOR "'" +
                          " -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=" + quoted(prefix) +
                          " -DCMAKE_CXX_COMPILER=" + quoted(FLEETMAP_CXX_COMPILER);
  if (std::string(FLEETMAP_MAKE_PROGRAM).size()) configure += " -DCMAKE_MAKE_PROGRAM=" + quoted(FLEETMAP_MAKE_PROGRAM);
  if (std::string(FLEETMAP_CXX_LAUNCHER).size())
    configure += " -DCMAKE_CXX_COMPILER_LAUNCHER=" + quoted(FLEETMAP_CXX_LAUNCHER);
  ASSERT_EQ(run_command(configure + " > " + quoted(dir / "configure.txt") + " 2>&1"), 0)
      << read_text(dir / "configure.txt");
  ASSERT_EQ(run_command(cmake + " --build " + quoted(dir / "example") + " > " + quoted(dir / "build.txt") + " 2>&1"), 0)
      << read_text(dir / "build.txt");

  // 4. Run it and read its poses.
  const fs::path out = dir / "poses.txt";
  ASSERT_EQ(run_command(quoted(dir / "example/robot_integration") + " " + quoted(dataset) + " " + quoted(db) +
                        " sim > " + quoted(out) + " 2> " + quoted(dir / "example.err")),
            0)
      << read_text(dir / "example.err");
  std::istringstream lines(read_text(out));
  std::vector<ExamplePose> poses;
  std::size_t summary_poses = 0, summary_tracking = 0;
  for (std::string line; std::getline(lines, line);) {
    std::istringstream row(line);
    std::string kind;
    row >> kind;
    if (kind == "pose") {
      ExamplePose p;
      double q[4];
      row >> p.stamp_s >> p.position_m.x() >> p.position_m.y() >> p.position_m.z() >> q[0] >> q[1] >> q[2] >> q[3] >>
          p.status;
      ASSERT_FALSE(row.fail()) << line;
      poses.push_back(p);
    } else if (kind == "summary") {
      row >> summary_poses >> summary_tracking;
    }
  }

  // One pose per sweep (10 Hz over the 14 s run), tracking after the start,
  // and on the true path.
  auto reader = dataset::DatasetReader::open(dataset.string());
  ASSERT_TRUE(reader.ok()) << reader.status();
  const std::size_t scans = reader->scans().size();
  ASSERT_GE(scans, 100u);
  EXPECT_GE(poses.size() + 2, scans);
  EXPECT_EQ(summary_poses, poses.size());
  std::size_t tracking = 0;
  double worst_m = 0.0;
  for (const ExamplePose& p : poses) {
    ASSERT_TRUE(p.position_m.allFinite()) << "at " << p.stamp_s;
    if (p.status != "tracking") continue;
    ++tracking;
    const auto truth = truth_at(reader->ground_truth(), p.stamp_s);
    if (!truth) continue;
    worst_m = std::max(worst_m, (p.position_m - *truth).head<2>().norm());
  }
  EXPECT_EQ(summary_tracking, tracking);
  EXPECT_GE(tracking, poses.size() * 8 / 10) << read_text(out);
  EXPECT_LT(worst_m, 0.1) << "largest horizontal error of a tracking pose";
}

}  // namespace
}  // namespace fleetmap
