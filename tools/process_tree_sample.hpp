// CPU time and memory of a process and every process below it, read from
// /proc: what `fleetmap loadtest` and the benchmarks report for a server
// (`fleetmap serve`, or a PostgreSQL postmaster and its backends).
//
// A PostgreSQL server is many processes: the postmaster forks a backend per
// connection and reaps it when the connection closes. So CPU time counts each
// live process's own time plus what its reaped children used (the cutime and
// cstime fields of /proc/PID/stat), which keeps the time of backends that
// exited between two samples. Memory is given twice: the sum of resident set
// sizes counts shared memory (shared_buffers) once per process that touched
// it, the sum of proportional set sizes (Pss, /proc/PID/smaps_rollup) counts
// each shared page once in total, which is what the server costs the machine.
#pragma once

#include <vector>

namespace fleetmap::tools {

struct ProcessTreeSample {
  bool ok = false;       // false: the root process does not exist (or /proc is unreadable)
  int processes = 0;     // the root and its descendants
  double cpu_s = 0.0;    // user + system, including reaped children
  double rss_mib = 0.0;  // sum of VmRSS
  double pss_mib = 0.0;  // sum of Pss (0 where smaps_rollup is unreadable)
};

// One look at the tree rooted at `root_pid` (one pass over /proc).
ProcessTreeSample sample_process_tree(int root_pid);

// The pids of the tree rooted at `root_pid`, root first (empty if it is gone).
std::vector<int> process_tree(int root_pid);

// A tree watched over a run: sampled at start(), at each observe() (for the
// peaks) and at finish(); CPU is what the tree used in between.
struct ProcessTreeWatch {
  explicit ProcessTreeWatch(int root_pid) : pid(root_pid) {}
  void start();
  void observe();
  void finish();
  bool complete() const { return first.ok && last.ok; }  // false: gone at the start or the end
  double cpu_s() const { return last.cpu_s - first.cpu_s; }

  int pid = 0;
  ProcessTreeSample first, last;
  double peak_rss_mib = 0.0, peak_pss_mib = 0.0;
  int peak_processes = 0;

 private:
  friend void observe_all(std::vector<ProcessTreeWatch>& watches);
  void note(const ProcessTreeSample& s);
};

// observe() on each, with one pass over /proc for all of them.
void observe_all(std::vector<ProcessTreeWatch>& watches);

}  // namespace fleetmap::tools
