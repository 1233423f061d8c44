#include "localizer/background_job.hpp"

#include <pthread.h>

#include <string>
#include <utility>

namespace fleetmap {

BackgroundJob::BackgroundJob(const char* name, std::function<void()> body) : body_(std::move(body)) {
  thread_ = std::thread([this] { loop(); });
  (void)pthread_setname_np(thread_.native_handle(), std::string(name).substr(0, 15).c_str());
}

BackgroundJob::~BackgroundJob() {
  wait();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

void BackgroundJob::start() {
  wait();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    requested_ = true;
  }
  started_ = true;
  wake_.notify_one();
}

void BackgroundJob::wait() {
  if (!started_) return;
  std::unique_lock<std::mutex> lock(mutex_);
  done_.wait(lock, [&] { return !requested_; });
  started_ = false;
}

void BackgroundJob::loop() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    wake_.wait(lock, [&] { return stop_ || requested_; });
    if (stop_) return;
    lock.unlock();
    body_();
    lock.lock();
    requested_ = false;
    done_.notify_all();
  }
}

}  // namespace fleetmap
