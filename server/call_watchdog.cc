#include "server/call_watchdog.h"

#include <algorithm>

namespace rigless::server {

void CallWatchdog::Watch::Arm(Clock::time_point deadline, std::string what) {
  std::lock_guard<std::recursive_mutex> lock(mutex_);
  if (!expired_.empty()) return;
  deadline_ = deadline;
  what_ = std::move(what);
}

void CallWatchdog::Watch::Disarm() {
  std::lock_guard<std::recursive_mutex> lock(mutex_);
  deadline_ = Clock::time_point::max();
}

std::string CallWatchdog::Watch::expired() const {
  std::lock_guard<std::recursive_mutex> lock(mutex_);
  return expired_;
}

CallWatchdog::CallWatchdog(std::chrono::milliseconds tick)
    : tick_(std::max(tick, std::chrono::milliseconds(1))), thread_([this] { Loop(); }) {}

CallWatchdog::~CallWatchdog() {
  {
    absl::MutexLock lock(&mutex_);
    stop_ = true;
  }
  thread_.join();
}

std::shared_ptr<CallWatchdog::Watch> CallWatchdog::Add(std::function<void()> on_expiry) {
  auto watch = std::make_shared<Watch>();
  watch->on_expiry_ = std::move(on_expiry);
  absl::MutexLock lock(&mutex_);
  watches_.push_back(watch);
  return watch;
}

void CallWatchdog::Remove(Watch& watch) {
  {
    // Waits for an expiry action of this watch running on the watchdog thread to return.
    std::lock_guard<std::recursive_mutex> lock(watch.mutex_);
    watch.on_expiry_ = nullptr;
    watch.deadline_ = Clock::time_point::max();
  }
  absl::MutexLock lock(&mutex_);
  watches_.erase(std::remove_if(watches_.begin(), watches_.end(),
                                [&](const std::shared_ptr<Watch>& w) { return w.get() == &watch; }),
                 watches_.end());
}

size_t CallWatchdog::size() const {
  absl::MutexLock lock(&mutex_);
  return watches_.size();
}

void CallWatchdog::Loop() {
  std::vector<std::shared_ptr<Watch>> snapshot;
  mutex_.Lock();
  while (!stop_) {
    mutex_.AwaitWithTimeout(absl::Condition(&stop_), absl::FromChrono(tick_));
    if (stop_) break;
    snapshot = watches_;  // the shared_ptrs keep every watch alive while it is checked
    mutex_.Unlock();
    const Clock::time_point now = Clock::now();
    for (const std::shared_ptr<Watch>& watch : snapshot) {
      // Never under mutex_: the action may end the call inline, which calls Remove.
      std::lock_guard<std::recursive_mutex> watch_lock(watch->mutex_);
      if (watch->on_expiry_ == nullptr || watch->deadline_ > now) continue;
      watch->expired_ = watch->what_.empty() ? "the client" : watch->what_;
      watch->deadline_ = Clock::time_point::max();
      std::function<void()> action = watch->on_expiry_;
      action();
    }
    snapshot.clear();
    mutex_.Lock();
  }
  mutex_.Unlock();
}

}  // namespace rigless::server
