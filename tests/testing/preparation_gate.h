// A gate for the tests of the preparation threads (server/prepare_queue_test.cc,
// server/service_test.cc): a preparation that calls Hold waits there until the test opens
// the gate, unless its PrepareControl stops it first (its callers gone, the deadline). The
// test sees how many preparations reached the gate and how each stopped one ended.
#pragma once

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/retarget/retargeter.h"

namespace rigless::testing {

class PreparationGate {
 public:
  // `only`: hold only the preparation of this mesh id (empty: every one).
  explicit PreparationGate(std::string only = {}) : only_(std::move(only)) {}

  // OK once the gate is open (at once for a mesh it does not hold); the control's status
  // when that stops the preparation first. The control is polled every 5 ms: it is not
  // signalled through this gate.
  absl::Status Hold(const std::string& id, const PrepareControl& control) {
    if (!only_.empty() && id != only_) return absl::OkStatus();
    absl::MutexLock lock(&mutex_);
    ++started_;
    for (;;) {
      if (absl::Status s = control.Check(); !s.ok()) {
        stopped_.push_back(s);
        return s;
      }
      if (open_) return absl::OkStatus();
      mutex_.AwaitWithTimeout(absl::Condition(&open_), absl::Milliseconds(5));
    }
  }

  void Open() {
    absl::MutexLock lock(&mutex_);
    open_ = true;
  }
  // Blocks until `n` preparations have reached the gate.
  void WaitStarted(int n) {
    absl::MutexLock lock(&mutex_);
    auto reached = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) { return started_ >= n; };
    mutex_.Await(absl::Condition(&reached));
  }
  // Blocks until `n` preparations have been stopped by their control; how each ended.
  std::vector<absl::Status> WaitStopped(size_t n) {
    absl::MutexLock lock(&mutex_);
    auto enough = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) { return stopped_.size() >= n; };
    mutex_.Await(absl::Condition(&enough));
    return stopped_;
  }
  int started() {
    absl::MutexLock lock(&mutex_);
    return started_;
  }

 private:
  const std::string only_;
  absl::Mutex mutex_;
  bool open_ ABSL_GUARDED_BY(mutex_) = false;
  int started_ ABSL_GUARDED_BY(mutex_) = 0;
  std::vector<absl::Status> stopped_ ABSL_GUARDED_BY(mutex_);
};

}  // namespace rigless::testing
