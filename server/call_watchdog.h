// Cuts off calls whose client stopped making progress: a stream opened and never used, a
// header and then silence, an upload trickled a byte at a time, a client that stopped
// reading its answers. A reactor arms its Watch with a deadline whenever it waits on the
// client (a read, or a write the client has to drain) and disarms it when the wait ends;
// one thread checks every watch each tick and runs the expiry action (the service calls
// CallbackServerContext::TryCancel) of those past their deadline. gRPC then completes the
// pending operation with ok = false and the reactor finishes as for any cancellation,
// releasing its stream slot and cache pins.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace rigless::server {

class CallWatchdog {
 public:
  using Clock = std::chrono::steady_clock;

  class Watch {
   public:
    // The expiry action runs if Disarm is not called before `deadline`; `what` says what
    // the call was waiting for (logged and put in the error). No effect once expired.
    void Arm(Clock::time_point deadline, std::string what);
    void Disarm();
    // What the call was waiting for when its deadline passed; "" if it never did.
    std::string expired() const;

   private:
    friend class CallWatchdog;
    // Recursive: the expiry action runs under it and gRPC may run the reactor's
    // reactions (which Disarm, and Remove this watch) inline on the same thread. The one
    // lock here that is not an absl::Mutex, which is not reentrant (so not annotated).
    mutable std::recursive_mutex mutex_;
    std::function<void()> on_expiry_;
    Clock::time_point deadline_ = Clock::time_point::max();
    std::string what_;
    std::string expired_;
  };

  // `tick`: how often deadlines are checked (a deadline is enforced up to one tick late).
  explicit CallWatchdog(std::chrono::milliseconds tick);
  ~CallWatchdog();  // stops the thread; remaining watches never expire after it
  CallWatchdog(const CallWatchdog&) = delete;
  CallWatchdog& operator=(const CallWatchdog&) = delete;

  std::shared_ptr<Watch> Add(std::function<void()> on_expiry);
  // After it returns the expiry action of `watch` never runs (call it before the state the
  // action touches goes away). Idempotent.
  void Remove(Watch& watch);
  size_t size() const;

 private:
  void Loop();

  const std::chrono::milliseconds tick_;
  mutable absl::Mutex mutex_;
  bool stop_ ABSL_GUARDED_BY(mutex_) = false;
  std::vector<std::shared_ptr<Watch>> watches_ ABSL_GUARDED_BY(mutex_);
  std::thread thread_;
};

}  // namespace rigless::server
