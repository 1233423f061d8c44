// The `fleetmap` binary on bad robot input and careless options (issue 17):
// a sensor file with only its header, corrupt IMU rows, a run that fails
// half way (no trajectory, no mismatch log under the final names), --tile-size 0, --memory-mb -1, a failed import into
// a new database. Runs the real binary on the 2 s synthetic dataset of dataset_test_util.hpp, so each case takes well
// under a second.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "tests/dataset/dataset_test_util.hpp"
#include "tools/dataset/dataset_reader.hpp"

namespace fleetmap::dataset {
namespace {

namespace fs = std::filesystem;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";

int run_command(const std::string& command) {
  const int rc = std::system(command.c_str());
  return rc == -1 ? -1 : WEXITSTATUS(rc);
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_text(const fs::path& p, const std::string& text) { std::ofstream(p, std::ios::binary) << text; }

// Keeps only the header line of a CSV.
void keep_header_only(const fs::path& csv) {
  const std::string text = read_text(csv);
  write_text(csv, text.substr(0, text.find('\n') + 1));
}

// Runs `fleetmap ARGS`, stdout to OUT, stderr to ERR; returns the exit code.
int fleetmap(const std::string& args, const fs::path& out, const fs::path& err) {
  return run_command(kFleetmap.string() + " " + args + " > " + out.string() + " 2> " + err.string());
}

class InputLimitsCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = testing::scratch_dir(std::string("input_limits_cli_") + info->name());
    data_ = dir_ / "data";
    testing::write_synthetic_dataset(data_.string());
  }
  fs::path dir_, data_;
};

TEST_F(InputLimitsCli, HeaderOnlyGnssOrImuFailsWithAClearErrorAndNoTrajectory) {
  const fs::path out = dir_ / "t.csv", log = dir_ / "stdout", err = dir_ / "stderr";
  keep_header_only(data_ / "imu.csv");
  EXPECT_NE(fleetmap("localize --dataset " + data_.string() + " --method imu --out " + out.string(), log, err), 0);
  EXPECT_NE(read_text(err).find("imu.csv holds no samples"), std::string::npos) << read_text(err);
  EXPECT_FALSE(fs::exists(out));
  // gnss does not need the IMU: it runs, and says the file is empty.
  EXPECT_EQ(fleetmap("localize --dataset " + data_.string() + " --method gnss --out " + out.string(), log, err), 0)
      << read_text(err);
  EXPECT_NE(read_text(err).find("warning"), std::string::npos) << read_text(err);
  EXPECT_TRUE(fs::exists(out));

  keep_header_only(data_ / "gnss.csv");
  fs::remove(out);
  EXPECT_NE(fleetmap("localize --dataset " + data_.string() + " --method gnss --out " + out.string(), log, err), 0);
  EXPECT_NE(read_text(err).find("gnss.csv holds no fixes"), std::string::npos) << read_text(err);
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(InputLimitsCli, CorruptImuRowsAreRefusedCountedAndReported) {
  // Rows 50 and 120 of imu.csv (lines 51 and 121): accelerometer x 1e6, gyro z 100.
  std::istringstream in(read_text(data_ / "imu.csv"));
  std::string text, line;
  for (int n = 0; std::getline(in, line); ++n) {
    if (n == 51) line = line.substr(0, line.find(',') + 1) + "0,0,0,1000000,0,9.81";
    if (n == 121) line = line.substr(0, line.find(',') + 1) + "0,0,100,0,0,9.81";
    text += line + "\n";
  }
  write_text(data_ / "imu.csv", text);
  const fs::path out = dir_ / "t.csv", summary = dir_ / "summary.json", err = dir_ / "stderr";
  ASSERT_EQ(
      fleetmap("localize --dataset " + data_.string() + " --method imu --json --out " + out.string(), summary, err), 0)
      << read_text(err);
  const auto run = nlohmann::json::parse(read_text(summary));
  EXPECT_EQ(run["imu_gate"]["rejected"].get<int>(), 2);
  EXPECT_EQ(run["imu_gate"]["rejected_beyond_limits"].get<int>(), 2);
  EXPECT_NE(read_text(err).find("2 IMU samples refused"), std::string::npos) << read_text(err);
}

TEST_F(InputLimitsCli, AFailedLocalizeLeavesNothingUnderTheFinalName) {
  // A bit flipped in the middle of a scan: the replay fails when it reaches it.
  auto reader = DatasetReader::open(data_.string());
  ASSERT_TRUE(reader.ok()) << reader.status();
  const auto entry = reader->scans().index()[10];
  std::string bytes = read_text(data_ / "scans.bin");
  bytes[entry.offset + entry.bytes / 2] ^= 0x40;
  write_text(data_ / "scans.bin", bytes);
  const fs::path out = dir_ / "t.csv", log = dir_ / "stdout", err = dir_ / "stderr";
  const fs::path mismatch_log = dir_ / "mismatch.jsonl";
  const std::string args = "localize --dataset " + data_.string() + " --method gnss --out " + out.string() +
                           " --mismatch-log " + mismatch_log.string();
  EXPECT_NE(fleetmap(args, log, err), 0);
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
  // The mismatch log follows the trajectory: nothing under its name either.
  EXPECT_FALSE(fs::exists(mismatch_log));
  EXPECT_FALSE(fs::exists(mismatch_log.string() + ".partial"));
}

TEST_F(InputLimitsCli, ACompletedLocalizeWritesItsMismatchLogUnderTheFinalName) {
  const fs::path out = dir_ / "t.csv", log = dir_ / "stdout", err = dir_ / "stderr";
  const fs::path mismatch_log = dir_ / "mismatch.jsonl";
  ASSERT_EQ(fleetmap("localize --dataset " + data_.string() + " --method gnss --out " + out.string() +
                         " --mismatch-log " + mismatch_log.string(),
                     log, err),
            0)
      << read_text(err);
  EXPECT_TRUE(fs::exists(out));
  EXPECT_TRUE(fs::exists(mismatch_log));
  EXPECT_FALSE(fs::exists(mismatch_log.string() + ".partial"));
}

TEST_F(InputLimitsCli, ImportRefusesTileSizeZeroAndANegativeMemoryBudget) {
  const fs::path pcd = dir_ / "cloud.pcd", db = dir_ / "map.db", log = dir_ / "stdout", err = dir_ / "stderr";
  write_text(pcd,
             "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n"
             "1 2 3\n4 5 6\n");
  const std::string base = "import " + pcd.string() + " --db " + db.string() + " --origin 48.1,11.5,500";
  EXPECT_NE(fleetmap(base + " --tile-size 0", log, err), 0);
  EXPECT_NE(read_text(err).find("--tile-size"), std::string::npos) << read_text(err);
  EXPECT_NE(fleetmap(base + " --memory-mb -1", log, err), 0);
  EXPECT_NE(read_text(err).find("--memory-mb"), std::string::npos) << read_text(err);
  EXPECT_FALSE(fs::exists(db));
  EXPECT_EQ(fleetmap(base + " --tile-size 25", log, err), 0) << read_text(err);
  EXPECT_TRUE(fs::exists(db));
}

TEST_F(InputLimitsCli, AFailedImportIntoANewPathLeavesNoDatabase) {
  const fs::path pcd = dir_ / "lying.pcd", db = dir_ / "new.db", log = dir_ / "stdout", err = dir_ / "stderr";
  // The second point is infinite: the import fails after it opened the database.
  write_text(pcd,
             "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n"
             "1 2 3\n4 inf 6\n");
  EXPECT_NE(fleetmap("import " + pcd.string() + " --db " + db.string() + " --origin 48.1,11.5,500", log, err), 0);
  EXPECT_NE(read_text(err).find("lying.pcd"), std::string::npos) << read_text(err);
  EXPECT_FALSE(fs::exists(db));
  EXPECT_FALSE(fs::exists(db.string() + "-wal"));
}

// SIGTERM in the middle of an import that spills: the spill directory is
// removed, the new database too, and the exit is non-zero.
TEST_F(InputLimitsCli, SigtermDuringAnImportRemovesItsSpillDirectory) {
  const fs::path pcd = dir_ / "big.pcd", db = dir_ / "big.db", spill = dir_ / "spill";
  fs::create_directories(spill);
  {
    const std::size_t n = 2000000;  // 32 MB: a few seconds of import with a 1 MiB budget
    std::ofstream out(pcd, std::ios::binary);
    out << "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH " << n << "\nHEIGHT 1\nPOINTS " << n
        << "\nDATA binary\n";
    std::vector<float> rows(3 * n);
    for (std::size_t i = 0; i < n; ++i) {
      rows[3 * i] = static_cast<float>(i % 1000) * 0.2f;
      rows[3 * i + 1] = static_cast<float>(i / 1000) * 0.1f;
      rows[3 * i + 2] = 1.0f;
    }
    out.write(reinterpret_cast<const char*>(rows.data()), static_cast<std::streamsize>(rows.size() * sizeof(float)));
  }
  const std::string log = (dir_ / "stderr").string();
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 2);
    ::execl(kFleetmap.c_str(), "fleetmap", "import", pcd.c_str(), "--db", db.c_str(), "--origin", "48.1,11.5,500",
            "--memory-mb", "1", "--temp-dir", spill.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // Wait for the first spill run, then stop the import.
  bool spilled = false;
  for (int i = 0; i < 2000 && !spilled; ++i) {
    for (const auto& d : fs::directory_iterator(spill)) {
      if (fs::is_directory(d) && !fs::is_empty(d)) spilled = true;
    }
    if (!spilled) ::usleep(5000);
  }
  ASSERT_TRUE(spilled) << "the import never spilled";
  ASSERT_EQ(::kill(child, SIGTERM), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status)) << "killed by the signal instead of stopping: " << read_text(log);
  EXPECT_NE(WEXITSTATUS(status), 0);
  EXPECT_NE(read_text(log).find("stopped"), std::string::npos) << read_text(log);
  EXPECT_TRUE(fs::is_empty(spill));
  EXPECT_FALSE(fs::exists(db));
}

}  // namespace
}  // namespace fleetmap::dataset
