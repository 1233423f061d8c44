// process_watch --pid P [--pid P2 ...] [--period-ms 250] -- COMMAND [ARGS...]
// Runs COMMAND and samples the process trees rooted at each P (a PostgreSQL
// postmaster with its backends, a `fleetmap serve`) while it runs: their CPU
// time over the run and their peak memory (tools/process_tree_sample.hpp).
// The report, one JSON line, goes to stderr so that COMMAND's stdout stays
// its own. Exits with COMMAND's status. Used for the PostgreSQL server's cost
// during a city import (docs/scale.md).
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "tools/process_tree_sample.hpp"

namespace {

using fleetmap::tools::observe_all;
using fleetmap::tools::ProcessTreeWatch;

int usage() {
  std::fprintf(stderr, "usage: process_watch --pid P [--pid P ...] [--period-ms MS] -- COMMAND [ARGS...]\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<ProcessTreeWatch> watched;
  int period_ms = 250;
  int i = 1;
  for (; i < argc && std::strcmp(argv[i], "--") != 0; ++i) {
    if (std::strcmp(argv[i], "--pid") == 0 && i + 1 < argc) {
      const int pid = std::atoi(argv[++i]);
      if (pid <= 0) return usage();
      watched.emplace_back(pid);
    } else if (std::strcmp(argv[i], "--period-ms") == 0 && i + 1 < argc) {
      period_ms = std::clamp(std::atoi(argv[++i]), 10, 60000);
    } else {
      return usage();
    }
  }
  if (watched.empty() || i + 1 >= argc) return usage();
  char** command = argv + i + 1;

  for (ProcessTreeWatch& w : watched) w.start();
  const auto t0 = std::chrono::steady_clock::now();
  const pid_t child = fork();
  if (child < 0) {
    std::perror("fork");
    return 1;
  }
  if (child == 0) {
    execvp(command[0], command);
    std::perror(command[0]);
    _exit(127);
  }
  int status = 0;
  while (waitpid(child, &status, WNOHANG) == 0) {
    observe_all(watched);
    std::this_thread::sleep_for(std::chrono::milliseconds(period_ms));
  }
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::string out = "{\"wall_s\": " + std::to_string(wall_s) + ", \"processes\": [";
  for (std::size_t k = 0; k < watched.size(); ++k) {
    ProcessTreeWatch& w = watched[k];
    w.finish();
    if (k > 0) out += ", ";
    if (!w.complete()) {
      out += "{\"pid\": " + std::to_string(w.pid) + ", \"sampled\": false}";
      continue;
    }
    const double cpu_s = w.cpu_s();
    out += "{\"pid\": " + std::to_string(w.pid) + ", \"cpu_s\": " + std::to_string(cpu_s) +
           ", \"cpu_cores\": " + std::to_string(cpu_s / wall_s) +
           ", \"processes_peak\": " + std::to_string(w.peak_processes) +
           ", \"rss_mib_peak\": " + std::to_string(w.peak_rss_mib) +
           ", \"pss_mib_peak\": " + std::to_string(w.peak_pss_mib) +
           ", \"pss_mib_end\": " + std::to_string(w.last.pss_mib) + "}";
  }
  out += "]}";
  std::fprintf(stderr, "%s\n", out.c_str());
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}
