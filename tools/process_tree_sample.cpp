#include "tools/process_tree_sample.hpp"

#include <dirent.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

namespace fleetmap::tools {
namespace {

struct StatFields {
  int ppid = 0;
  unsigned long long ticks = 0;  // utime + stime + cutime + cstime
};

// /proc/PID/stat: "pid (comm) state ppid ..." where comm may hold spaces and
// parentheses, so the fields are counted from the last ')'.
bool read_stat(int pid, StatFields& out) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  if (!in) return false;
  std::string text;  // one line
  if (!std::getline(in, text)) return false;
  const auto close = text.rfind(')');
  if (close == std::string::npos || close + 2 > text.size()) return false;
  std::istringstream fields(text.substr(close + 2));
  std::string f;
  for (int i = 3; i <= 17 && fields >> f; ++i) {
    if (i == 4) out.ppid = std::atoi(f.c_str());
    if (i >= 14) out.ticks += std::strtoull(f.c_str(), nullptr, 10);
  }
  return true;
}

// The value in kB of the line starting with `key` in a /proc status-like file.
double kib_field(const std::string& path, const char* key) {
  std::ifstream in(path);
  std::string line;
  const std::string prefix(key);
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) == 0) return std::strtod(line.c_str() + prefix.size(), nullptr);
  }
  return 0.0;
}

std::map<int, StatFields> all_processes() {
  std::map<int, StatFields> out;
  DIR* proc = opendir("/proc");
  if (proc == nullptr) return out;
  while (const dirent* e = readdir(proc)) {
    char* end = nullptr;
    const long pid = std::strtol(e->d_name, &end, 10);
    if (end == e->d_name || *end != '\0' || pid <= 0) continue;
    StatFields s;
    if (read_stat(static_cast<int>(pid), s)) out[static_cast<int>(pid)] = s;
  }
  closedir(proc);
  return out;
}

std::vector<int> tree_of(int root_pid, const std::map<int, StatFields>& processes) {
  std::vector<int> tree;
  if (root_pid <= 0 || processes.count(root_pid) == 0) return tree;
  std::multimap<int, int> children;
  for (const auto& [pid, s] : processes) children.emplace(s.ppid, pid);
  tree.push_back(root_pid);
  for (std::size_t i = 0; i < tree.size(); ++i) {
    const auto [first, last] = children.equal_range(tree[i]);
    for (auto it = first; it != last; ++it) tree.push_back(it->second);
  }
  return tree;
}

ProcessTreeSample sample_tree(int root_pid, const std::map<int, StatFields>& processes) {
  ProcessTreeSample sample;
  const std::vector<int> tree = tree_of(root_pid, processes);
  if (tree.empty()) return sample;
  unsigned long long ticks = 0;
  double rss_kib = 0.0, pss_kib = 0.0;
  for (int pid : tree) {
    ticks += processes.at(pid).ticks;
    const std::string dir = "/proc/" + std::to_string(pid);
    rss_kib += kib_field(dir + "/status", "VmRSS:");
    pss_kib += kib_field(dir + "/smaps_rollup", "Pss:");
  }
  sample.ok = true;
  sample.processes = static_cast<int>(tree.size());
  sample.cpu_s = static_cast<double>(ticks) / static_cast<double>(sysconf(_SC_CLK_TCK));
  sample.rss_mib = rss_kib / 1024.0;
  sample.pss_mib = pss_kib / 1024.0;
  return sample;
}

}  // namespace

ProcessTreeSample sample_process_tree(int root_pid) { return sample_tree(root_pid, all_processes()); }

void observe_all(std::vector<ProcessTreeWatch>& watches) {
  if (watches.empty()) return;
  const std::map<int, StatFields> processes = all_processes();
  for (ProcessTreeWatch& w : watches) w.note(sample_tree(w.pid, processes));
}

std::vector<int> process_tree(int root_pid) { return tree_of(root_pid, all_processes()); }

void ProcessTreeWatch::note(const ProcessTreeSample& s) {
  if (!s.ok) return;
  peak_rss_mib = std::max(peak_rss_mib, s.rss_mib);
  peak_pss_mib = std::max(peak_pss_mib, s.pss_mib);
  peak_processes = std::max(peak_processes, s.processes);
}

void ProcessTreeWatch::start() {
  first = sample_process_tree(pid);
  note(first);
}

void ProcessTreeWatch::observe() { note(sample_process_tree(pid)); }

void ProcessTreeWatch::finish() {
  last = sample_process_tree(pid);
  note(last);
}

}  // namespace fleetmap::tools
