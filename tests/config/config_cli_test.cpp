// Settings files as a user meets them, through the fleetmap binary: `config
// dump` loads back to the same text, `localize --config` with the dump of its
// own settings writes the byte-identical trajectory, a file's key changes the
// run and a flag beats the file (localize, repair, serve), and bad files fail
// before any work.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "tests/sim/cli_test_run.hpp"
#include "tools/dataset/dataset_metadata.hpp"
#include "tools/sim/dataset_simulation.hpp"

namespace fleetmap {
namespace {

namespace fs = std::filesystem;
using sim::testing::read_text;
using sim::testing::run_command;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";
const std::string kBin = kFleetmap.string();

fs::path scratch_dir() {
  // One directory per test: ctest runs the cases as parallel processes.
  const fs::path dir = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "config_cli" /
                       ::testing::UnitTest::GetInstance()->current_test_info()->name();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

void write_text(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

// A trajectory CSV without its last column, processing_ms: the wall time of
// each output, the one column that differs between identical runs.
std::string without_processing_time(const std::string& csv) {
  std::istringstream in(csv);
  std::string line, out;
  while (std::getline(in, line)) out += line.substr(0, line.rfind(',')) + "\n";
  return out;
}

TEST(ConfigCli, DumpLoadsBackToTheSameText) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dir = scratch_dir();
  for (const std::string args :
       {"--method ndt++w", "--method gnss", "--method loam", "--for repair", "--for serve", "--for robot"}) {
    SCOPED_TRACE(args);
    const fs::path first = dir / "first.toml", second = dir / "second.toml";
    ASSERT_EQ(run_command(kBin + " config dump " + args + " > " + first.string()), 0);
    // The method comes back from the file itself.
    const std::string again = args.rfind("--method", 0) == 0 ? "" : args;
    ASSERT_EQ(run_command(kBin + " config dump " + again + " --config " + first.string() + " > " + second.string()), 0);
    EXPECT_EQ(read_text(first), read_text(second));
    EXPECT_GT(read_text(first).size(), 500u);
  }
}

TEST(ConfigCli, BadFilesFailBeforeAnyWork) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dir = scratch_dir();
  const fs::path bad = dir / "bad.toml", log = dir / "log.txt";
  write_text(bad, "[localize.scan]\nleaf_size_m = 0.5\nleaf_sise_m = 0.4\n");
  EXPECT_EQ(run_command(kBin + " config dump --config " + bad.string() + " > " + log.string() + " 2>&1"), 2);
  EXPECT_NE(read_text(log).find(bad.string() + ":3: unknown key 'localize.scan.leaf_sise_m'"), std::string::npos)
      << read_text(log);
  // localize, repair and serve refuse it before they open anything.
  const std::string missing = (dir / "no_such").string();
  EXPECT_EQ(run_command(kBin + " localize --dataset " + missing + " --out " + (dir / "t.csv").string() + " --config " +
                        bad.string() + " > " + log.string() + " 2>&1"),
            2);
  EXPECT_NE(read_text(log).find("leaf_sise_m"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_command(kBin + " repair --dataset " + missing + " --db " + missing + " --tiles 0,0 --trajectory " +
                        missing + " --config " + bad.string() + " > " + log.string() + " 2>&1"),
            2);
  EXPECT_NE(read_text(log).find("leaf_sise_m"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_command(kBin + " serve --db " + missing + " --config " + bad.string() + " > " + log.string() + " 2>&1"),
            2);
  EXPECT_NE(read_text(log).find("leaf_sise_m"), std::string::npos) << read_text(log);
  const std::string robot = kBin + " robot --server http://127.0.0.1:9 --map m --rig " + missing;
  EXPECT_EQ(run_command(robot + " --config " + bad.string() + " > " + log.string() + " 2>&1"), 2);
  EXPECT_NE(read_text(log).find("leaf_sise_m"), std::string::npos) << read_text(log);
  // The robot takes the file's method; --method wins over it (and the run
  // then stops at the missing rig).
  const fs::path gnss = dir / "gnss.toml";
  write_text(gnss, "[localize]\nmethod = \"gnss\"\n");
  EXPECT_EQ(run_command(robot + " --config " + gnss.string() + " > " + log.string() + " 2>&1"), 2);
  EXPECT_NE(read_text(log).find("not 'gnss'"), std::string::npos) << read_text(log);
  EXPECT_NE(run_command(robot + " --config " + gnss.string() + " --method ndt++ > " + log.string() + " 2>&1"), 0);
  EXPECT_EQ(read_text(log).find("not 'gnss'"), std::string::npos) << read_text(log);
  EXPECT_NE(read_text(log).find("no_such"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_command(kBin + " serve --db " + missing + " --config " + (dir / "absent.toml").string() + " > " +
                        log.string() + " 2>&1"),
            1);
  EXPECT_NE(read_text(log).find("absent.toml' not found"), std::string::npos) << read_text(log);
}

// The robot's file: `config dump --for robot --rig` prints the rig's
// extrinsics and every [robot] key and loads back to the same text; the
// file's rig and server are taken, the flags beat them, and bad values are
// refused (exit 2, naming the key) before the robot connects or binds.
TEST(ConfigCli, RobotFileRoundTripsAndBadValuesFailBeforeAnySocket) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dir = scratch_dir();
  dataset::DatasetMetadata rig;
  rig.lidar = dataset::make_16_beam_ring_model();
  rig.lidar.sweep_period_s = 0.05;
  rig.lidar_to_base.translation_m = {0.25, 0.0, 1.75};
  rig.lidar_to_base.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.02, Eigen::Vector3d::UnitZ()));
  write_text(dir / "rig.json", dataset::metadata_to_json(rig));
  const fs::path first = dir / "first.toml", second = dir / "second.toml", log = dir / "log.txt";
  ASSERT_EQ(run_command(kBin + " config dump --for robot --method ndt++w --rig " + (dir / "rig.json").string() + " > " +
                        first.string()),
            0);
  const std::string dump = read_text(first);
  EXPECT_NE(dump.find("method = \"ndt++w\""), std::string::npos);
  EXPECT_NE(dump.find("[robot.inputs]\nlisten = \"0.0.0.0\""), std::string::npos) << dump;
  EXPECT_NE(dump.find("lidar_port = 2368"), std::string::npos);
  EXPECT_NE(dump.find("sweep_period_s = 0.05"), std::string::npos) << "the rig's, not the default";
  EXPECT_NE(dump.find("[robot.sensors.lidar_to_base]\nx_m = 0.25"), std::string::npos) << dump;
  EXPECT_NE(dump.find("wait_for_tiles = false"), std::string::npos) << "live: the robot's own default";
  ASSERT_EQ(run_command(kBin + " config dump --for robot --config " + first.string() + " > " + second.string()), 0);
  EXPECT_EQ(read_text(second), dump);
  // Without a rig the rig's table is left out: its defaults would override
  // the rig a run names.
  ASSERT_EQ(run_command(kBin + " config dump --for robot > " + second.string()), 0);
  EXPECT_EQ(read_text(second).find("\n[robot.sensors"), std::string::npos);

  // The file's server and rig are used, and a flag beats each. Nothing
  // listens on ports 8 and 9: the run fails at its first connection.
  const fs::path file = dir / "robot.toml";
  write_text(file, "[robot]\nserver = \"http://127.0.0.1:9\"\nrig = \"" + (dir / "rig.json").string() + "\"\n");
  const std::string robot = kBin + " robot --config " + file.string();
  EXPECT_EQ(run_command(robot + " > " + log.string() + " 2>&1"), 1);
  EXPECT_NE(read_text(log).find("http://127.0.0.1:9 unreachable"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_command(robot + " --server http://127.0.0.1:8 > " + log.string() + " 2>&1"), 1);
  EXPECT_NE(read_text(log).find("http://127.0.0.1:8 unreachable"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_command(robot + " --rig " + (dir / "absent").string() + " > " + log.string() + " 2>&1"), 1);
  EXPECT_NE(read_text(log).find("absent/metadata.json"), std::string::npos) << read_text(log);

  // Bad values: refused before the server is asked (that would fail with
  // exit 1) and before any port is bound (no "robot ready" line).
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"[robot.inputs]\nlidar_port = 70000\n", "robot.inputs.lidar_port = 70000 is out of range"},
      {"[robot.inputs]\nvelodyne_model = \"VLP-64\"\n", "robot.inputs.velodyne_model = \"VLP-64\" is not one of"},
      {"[robot.realtime]\nsweep_queue = 0\n", "robot.realtime.sweep_queue = 0 is out of range"},
      {"[robot.clock]\nmax_offset_s = nan\n", "robot.clock.max_offset_s = nan is not a finite number"},
      {"[robot.sensors.lidar_to_base]\nqx = 0.5\n", "robot.sensors.lidar_to_base: (qx, qy, qz, qw) has norm"},
      {"[robot.outputs]\nhttp_port = 8090\n", "unknown key 'robot.outputs.http_port'"},
  };
  for (const auto& [text, message] : bad) {
    SCOPED_TRACE(text);
    write_text(file,
               "[robot]\nserver = \"http://127.0.0.1:9\"\nrig = \"" + (dir / "rig.json").string() + "\"\n" + text);
    EXPECT_EQ(run_command(robot + " > " + log.string() + " 2>&1"), 2);
    EXPECT_NE(read_text(log).find(message), std::string::npos) << read_text(log);
    EXPECT_EQ(read_text(log).find("robot ready"), std::string::npos);
    EXPECT_EQ(run_command(kBin + " config dump --for robot --config " + file.string() + " > " + log.string() + " 2>&1"),
              2);
  }
}

// serve's connection limits are checked before the store opens: the file's
// reserved_workers with the flag's threads is refused, with the file's own
// threads it passes (and the run stops at the missing store).
TEST(ConfigCli, ServeFlagsBeatTheFile) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dir = scratch_dir();
  const fs::path file = dir / "serve.toml", log = dir / "log.txt";
  write_text(file, "[serve]\nthreads = 4\nreserved_workers = 3\n");
  const std::string base = kBin + " serve --db " + (dir / "no_such.db").string() + " --config " + file.string();
  EXPECT_EQ(run_command(base + " --threads 2 > " + log.string() + " 2>&1"), 2);
  EXPECT_NE(read_text(log).find("--reserved-workers must be below --threads"), std::string::npos) << read_text(log);
  EXPECT_EQ(run_command(base + " > " + log.string() + " 2>&1"), 1);
  EXPECT_NE(read_text(log).find("no map database"), std::string::npos) << read_text(log);
}

class LocalizeWithConfig : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // Per process: ctest runs each case as its own process, maybe in parallel.
    dir_ = new fs::path(fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "config_cli" /
                        ("localize_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_);
    if (!fs::exists(kFleetmap)) return;
    auto sim = sim::run_simulation(sim::testing::short_cli_run((*dir_ / "sim").string()));
    ASSERT_TRUE(sim.ok()) << sim.status();
    ASSERT_EQ(run_command(kBin + " import --dataset " + (*dir_ / "sim").string() + " --db " +
                          (*dir_ / "map.db").string() + " > " + (*dir_ / "import.txt").string() + " 2>&1"),
              0)
        << read_text(*dir_ / "import.txt");
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }

  // The trajectory of `localize` with the extra arguments, all but the wall times.
  static std::string localize(const std::string& name, const std::string& args) {
    const fs::path out = *dir_ / (name + ".csv"), log = *dir_ / (name + ".txt");
    const int rc =
        run_command(kBin + " localize --dataset " + (*dir_ / "sim").string() + " --db " + (*dir_ / "map.db").string() +
                    " --duration 6 --threads 1 --out " + out.string() + " " + args + " > " + log.string() + " 2>&1");
    EXPECT_EQ(rc, 0) << read_text(log);
    // Written to a file, not a terminal: no progress line (tools/progress_reporter.hpp).
    EXPECT_EQ(read_text(log).find('\r'), std::string::npos) << read_text(log);
    return without_processing_time(read_text(out));
  }

  // The tile where the run starts (the first ground-truth pose, 20 m tiles).
  static std::string start_tile() {
    std::ifstream in(*dir_ / "sim" / "ground_truth.tum");
    std::string line;
    while (std::getline(in, line) && (line.empty() || line[0] == '#')) {
    }
    double t = 0, x = 0, y = 0;
    std::istringstream(line) >> t >> x >> y;
    return std::to_string(static_cast<int>(std::floor(x / 20.0))) + "," +
           std::to_string(static_cast<int>(std::floor(y / 20.0)));
  }

  static fs::path* dir_;
};
fs::path* LocalizeWithConfig::dir_ = nullptr;

TEST_F(LocalizeWithConfig, TheDumpOfItsSettingsChangesNothingAndAFlagBeatsTheFile) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dump = *dir_ / "effective.toml";
  ASSERT_EQ(
      run_command(kBin + " config dump --method ndt++w --dataset " + (*dir_ / "sim").string() + " > " + dump.string()),
      0);
  const std::string plain = localize("plain", "--method ndt++w");
  ASSERT_GT(plain.size(), 1000u);
  // The method from the file, every other key as the run's own.
  EXPECT_TRUE(localize("dumped", "--config " + dump.string()) == plain);

  // One key changed: the run changes; the flag for it restores the plain run.
  std::string text = read_text(dump);
  const std::string key = "leaf_size_m = 0.6";
  const std::size_t at = text.find(key);
  ASSERT_NE(at, std::string::npos);
  text.replace(at, key.size(), "leaf_size_m = 1.2");
  const fs::path coarse = *dir_ / "coarse.toml";
  write_text(coarse, text);
  EXPECT_TRUE(localize("coarse", "--config " + coarse.string()) != plain);
  EXPECT_TRUE(localize("coarse_flag", "--config " + coarse.string() + " --leaf 0.6") == plain);
  // --method beats the file's method.
  EXPECT_TRUE(localize("ndt_plus_plus", "--method ndt++") ==
              localize("file_then_flag", "--config " + dump.string() + " --method ndt++"));
}

// loam takes the [loam] tables: the dump of its settings for the recording
// changes nothing, a key changes the run, and a flag beats the file.
TEST_F(LocalizeWithConfig, LoamTakesItsTablesAndTheFlagsOverThem) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dump = *dir_ / "loam.toml";
  ASSERT_EQ(
      run_command(kBin + " config dump --method loam --dataset " + (*dir_ / "sim").string() + " > " + dump.string()),
      0);
  const std::string plain = localize("loam_plain", "--method loam");
  ASSERT_GT(plain.size(), 1000u);
  EXPECT_TRUE(localize("loam_dumped", "--config " + dump.string()) == plain);
  std::string text = read_text(dump);
  const std::string key = "use_imu = true";
  const std::size_t at = text.find(key);
  ASSERT_NE(at, std::string::npos);
  text.replace(at, key.size(), "use_imu = false");
  const fs::path no_imu = *dir_ / "loam_no_imu.toml";
  write_text(no_imu, text);
  const std::string without_imu = localize("loam_file_no_imu", "--config " + no_imu.string());
  EXPECT_TRUE(without_imu != plain);
  EXPECT_TRUE(localize("loam_flag_no_imu", "--method loam --loam-no-imu") == without_imu);
  // --loam-heading-distance beats the file's heading_alignment_distance_m.
  text = read_text(dump);
  const std::string heading = "heading_alignment_distance_m = 30.0";
  ASSERT_NE(text.find(heading), std::string::npos);
  text.replace(text.find(heading), heading.size(), "heading_alignment_distance_m = 0.0");
  const fs::path receiver = *dir_ / "loam_receiver.toml";
  write_text(receiver, text);
  EXPECT_TRUE(localize("loam_receiver", "--config " + receiver.string()) != plain);
  EXPECT_TRUE(localize("loam_receiver_flag", "--config " + receiver.string() + " --loam-heading-distance 30") == plain);
}

// Whether two repair reports agree: the same keys, texts and counts, and
// numbers within 0.1 mm (or 1e-3 relative). repair's NDT and pose graph
// are not reproducible to the last digit from run to run (their sums go
// over threads), nor is the pose graph's iteration count, left out.
bool same_report(const nlohmann::json& a, const nlohmann::json& b, const std::string& where = "") {
  if (a.is_number_float() || b.is_number_float()) {
    const double x = a.get<double>(), y = b.get<double>();
    if (std::abs(x - y) <= std::max(1e-4, 1e-3 * std::abs(y))) return true;
    ADD_FAILURE() << where << ": " << x << " vs " << y;
    return false;
  }
  if (a.type() != b.type() || a.size() != b.size() || (!a.is_structured() && a != b)) {
    ADD_FAILURE() << where << ": " << a.dump() << " vs " << b.dump();
    return false;
  }
  bool same = true;
  if (a.is_object()) {
    for (auto it = a.begin(); it != a.end(); ++it) {
      if (it.key() == "graph_iterations") continue;
      if (!b.contains(it.key())) {
        ADD_FAILURE() << where << "." << it.key() << " missing";
        same = false;
      } else {
        same = same_report(it.value(), b[it.key()], where + "." + it.key()) && same;
      }
    }
  } else if (a.is_array()) {
    for (std::size_t i = 0; i < a.size(); ++i) {
      same = same_report(a[i], b[i], where + "[" + std::to_string(i) + "]") && same;
    }
  }
  return same;
}

// repair with the dump of its settings for the recording (LOAM, fusion and
// the pose graph in it) rebuilds the same tile with the same counts and
// figures as without; a changed fusion key changes the counts.
TEST_F(LocalizeWithConfig, RepairWithTheDumpOfItsSettingsChangesNothing) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dump = *dir_ / "repair_effective.toml";
  ASSERT_EQ(
      run_command(kBin + " config dump --for repair --dataset " + (*dir_ / "sim").string() + " > " + dump.string()), 0);
  const std::string trajectory = (*dir_ / "repair_trajectory.csv").string();
  ASSERT_EQ(run_command(kBin + " localize --dataset " + (*dir_ / "sim").string() + " --db " +
                        (*dir_ / "map.db").string() + " --duration 6 --threads 1 --out " + trajectory + " > " +
                        (*dir_ / "repair_localize.txt").string() + " 2>&1"),
            0);
  const std::string tile = start_tile();
  // The report without its wall times.
  auto repair = [&](const std::string& name, const std::string& args) {
    const fs::path out = *dir_ / (name + ".json"), log = *dir_ / (name + ".txt");
    EXPECT_EQ(
        run_command(kBin + " repair --dataset " + (*dir_ / "sim").string() + " --db " + (*dir_ / "map.db").string() +
                    " --tiles " + tile + " --trajectory " + trajectory + " --pose-source loam --dry-run --json " +
                    args + " > " + out.string() + " 2> " + log.string()),
        0)
        << read_text(log);
    auto report = nlohmann::json::parse(read_text(out), nullptr, /*allow_exceptions=*/false);
    EXPECT_TRUE(report.is_object() && !report["stretches"].empty()) << read_text(out);
    for (auto& stretch : report["stretches"]) stretch["rebuild"].erase("ms");
    return report;
  };
  const auto plain = repair("repair_plain", "");
  ASSERT_FALSE(plain["stretches"][0]["tiles"].empty()) << plain.dump();
  EXPECT_GT(plain["stretches"][0]["rebuild"]["loam_sweeps"].get<int>(), 0) << plain.dump();
  EXPECT_TRUE(same_report(repair("repair_dumped", "--config " + dump.string()), plain));
  std::string text = read_text(dump);
  const std::string key = "[repair.fusion]\nresolution_m = 0.1";
  ASSERT_NE(text.find(key), std::string::npos);
  text.replace(text.find(key), key.size(), "[repair.fusion]\nresolution_m = 0.2");
  const fs::path coarse = *dir_ / "repair_coarse.toml";
  write_text(coarse, text);
  const auto coarse_report = repair("repair_coarse", "--config " + coarse.string());
  ASSERT_FALSE(coarse_report["stretches"][0]["tiles"].empty());
  EXPECT_NE(coarse_report["stretches"][0]["tiles"][0]["points"], plain["stretches"][0]["tiles"][0]["points"]);
}

// repair: the file's gate and validation apply and --pose-source beats the
// file's pose source, in one dry run over the tile where the run starts (the
// ground truth as poses, the quick path).
TEST_F(LocalizeWithConfig, RepairTakesTheFileAndTheFlagOverIt) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path truth = *dir_ / "sim" / "ground_truth.tum";
  const std::string tile = start_tile();
  const fs::path file = *dir_ / "repair.toml", out = *dir_ / "repair.json", log = *dir_ / "repair.txt";
  write_text(file,
             "[repair]\npose_source = \"localizer\"\n[repair.validation]\ncompleteness_min_view_points = "
             "1000000000\n[repair.gate]\nmin_rebuilt_points = 1000000000\n");
  ASSERT_EQ(
      run_command(kBin + " repair --dataset " + (*dir_ / "sim").string() + " --db " + (*dir_ / "map.db").string() +
                  " --tiles " + tile + " --trajectory " + truth.string() + " --dry-run --json --config " +
                  file.string() + " --pose-source trajectory > " + out.string() + " 2> " + log.string()),
      0)
      << read_text(log);
  const auto report = nlohmann::json::parse(read_text(out), nullptr, /*allow_exceptions=*/false);
  ASSERT_TRUE(report.is_object() && !report["stretches"].empty()) << read_text(out);
  const auto& stretch = report["stretches"][0];
  EXPECT_EQ(stretch["rebuild"]["pose_source"], "trajectory");
  ASSERT_FALSE(stretch["tiles"].empty()) << stretch.dump();
  EXPECT_FALSE(stretch["tiles"][0]["gate"]["publish"].get<bool>());
  EXPECT_NE(stretch["tiles"][0]["gate"]["reasons"].dump().find("(< 1000000000)"), std::string::npos)
      << stretch["tiles"][0]["gate"].dump();
  // No held-out view has that many points in the tile: none is judged alone.
  EXPECT_GT(stretch["tiles"][0]["completeness"]["points"].get<std::size_t>(), 0u) << stretch["tiles"][0].dump();
  EXPECT_EQ(stretch["tiles"][0]["completeness"]["views"].get<std::size_t>(), 0u) << stretch["tiles"][0].dump();
}

}  // namespace
}  // namespace fleetmap
