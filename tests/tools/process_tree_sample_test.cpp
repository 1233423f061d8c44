// CPU and memory of a process tree (tools/process_tree_sample.hpp): the
// descendants of a process are found, a reaped child's CPU time stays in its
// parent's total (as a PostgreSQL backend's does after its connection
// closed), and a missing process is reported as such.
#include "tools/process_tree_sample.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>

namespace fleetmap::tools {
namespace {

double own_cpu_s() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_nsec) * 1e-9;
}

// A child that runs `body` and never returns into the test.
template <typename Body>
pid_t spawn(Body body) {
  const pid_t pid = fork();
  if (pid == 0) {
    body();
    _exit(0);
  }
  return pid;
}

void stop(pid_t pid) {
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
}

TEST(ProcessTreeSample, FindsChildrenAndGrandchildren) {
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t child = spawn([&] {
    spawn([&] {
      (void)!write(ready[1], "g", 1);
      pause();
    });
    (void)!write(ready[1], "c", 1);
    pause();
  });
  ASSERT_GT(child, 0);
  char buf[2];
  ASSERT_EQ(read(ready[0], buf, 1), 1);
  ASSERT_EQ(read(ready[0], buf + 1, 1), 1);

  const std::vector<int> tree = process_tree(child);
  ASSERT_EQ(tree.size(), 2u);
  EXPECT_EQ(tree[0], child);
  const ProcessTreeSample s = sample_process_tree(child);
  EXPECT_TRUE(s.ok);
  EXPECT_EQ(s.processes, 2);
  EXPECT_GT(s.rss_mib, 0.0);

  // Several trees from one pass over /proc: each gets its own peaks.
  std::vector<ProcessTreeWatch> watches;
  watches.emplace_back(child);
  watches.emplace_back(static_cast<int>(getpid()));
  for (ProcessTreeWatch& w : watches) w.start();
  observe_all(watches);
  for (ProcessTreeWatch& w : watches) w.finish();
  EXPECT_TRUE(watches[0].complete());
  EXPECT_EQ(watches[0].peak_processes, 2);
  EXPECT_GE(watches[1].peak_processes, 3) << "the test and its two descendants";
  EXPECT_GT(watches[1].peak_rss_mib, 0.0);

  const int grandchild = tree[1];
  kill(grandchild, SIGKILL);
  stop(child);
  close(ready[0]);
  close(ready[1]);
}

TEST(ProcessTreeSample, KeepsTheCpuTimeOfReapedChildren) {
  int done[2];
  ASSERT_EQ(pipe(done), 0);
  const pid_t parent = spawn([&] {
    const pid_t worker = spawn([] {
      volatile double x = 0;
      while (own_cpu_s() < 0.3) x = x + 1.0;
    });
    waitpid(worker, nullptr, 0);
    (void)!write(done[1], "d", 1);
    pause();
  });
  ASSERT_GT(parent, 0);
  char c;
  ASSERT_EQ(read(done[0], &c, 1), 1);

  // The worker is gone; its time is in the parent's reaped-children fields.
  const ProcessTreeSample s = sample_process_tree(parent);
  EXPECT_TRUE(s.ok);
  EXPECT_EQ(s.processes, 1);
  EXPECT_GE(s.cpu_s, 0.25);
  stop(parent);
  close(done[0]);
  close(done[1]);
}

TEST(ProcessTreeSample, MeasuresItselfAndReportsAMissingProcess) {
  const ProcessTreeSample self = sample_process_tree(static_cast<int>(getpid()));
  EXPECT_TRUE(self.ok);
  EXPECT_GE(self.processes, 1);
  EXPECT_GT(self.rss_mib, 0.0);
  EXPECT_GT(self.pss_mib, 0.0);

  const pid_t gone = spawn([] {});
  waitpid(gone, nullptr, 0);
  const ProcessTreeSample missing = sample_process_tree(gone);
  EXPECT_FALSE(missing.ok);
  EXPECT_TRUE(process_tree(gone).empty());
  EXPECT_FALSE(sample_process_tree(0).ok);
}

}  // namespace
}  // namespace fleetmap::tools
