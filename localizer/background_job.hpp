// BackgroundJob: one fixed piece of work run again and again on a thread of
// its own, one run at a time: start() hands it over and returns, wait()
// blocks until that run finished. For pipelining a stage (the mismatch
// monitor of one scan beside the match of the next, the decoding of the
// next sweep beside the processing of this one) without a thread or an
// allocation per run: the body is set once and reads its inputs from its
// owner, which fills them before start() and reads the outputs after wait().
//
// Thread safety: start() and wait() from one thread (the owner's); the
// body runs on the job's thread, never at the same time as another run.
#pragma once

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace fleetmap {

class BackgroundJob {
 public:
  // `name`: the thread's name in profiles and `top -H` (at most 15 characters kept).
  BackgroundJob(const char* name, std::function<void()> body);
  // Waits for a started run, then stops the thread.
  ~BackgroundJob();
  BackgroundJob(const BackgroundJob&) = delete;
  BackgroundJob& operator=(const BackgroundJob&) = delete;

  // Starts one run of the body. A run still going is waited for first, so
  // runs never overlap and each start() is one run.
  void start();
  // Blocks until the last started run has finished; at once when none is.
  // The body's writes are visible to the caller afterwards.
  void wait();
  // A run was started and not yet waited for.
  bool started() const { return started_; }

 private:
  void loop();

  std::function<void()> body_;
  bool started_ = false;  // owner's side: a start() not yet wait()ed
  std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable done_;
  bool requested_ = false;  // guarded: a run is asked for or running
  bool stop_ = false;       // guarded
  std::thread thread_;
};

}  // namespace fleetmap
