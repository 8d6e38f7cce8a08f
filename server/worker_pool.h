// A fixed set of threads running pose-transfer work from one bounded FIFO queue.
//
// Bounded on purpose: when every worker is busy and the queue is full, TrySubmit fails
// and the service answers RESOURCE_EXHAUSTED at once, so load beyond capacity turns
// into fast errors clients can retry elsewhere instead of unbounded latency and memory.
// Thread-safe.
#pragma once

#include <cstddef>
#include <deque>
#include <functional>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace rigless::server {

class WorkerPool {
 public:
  // threads ≥ 1, queue_capacity ≥ 0 (0: a task runs only if a worker is idle).
  WorkerPool(int threads, int queue_capacity);
  // Runs the tasks already queued, then joins the workers.
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  // Queues `task`; false (task dropped) if the queue is full or the pool is stopping.
  bool TrySubmit(std::function<void()> task);

  int threads() const { return static_cast<int>(workers_.size()); }
  // Tasks waiting for a worker now / running now; workers waiting for a task now.
  size_t queued() const;
  int busy() const;
  int idle() const;

 private:
  void Run();
  bool HasWorkOrStopping() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex_) {
    return stopping_ || !queue_.empty();
  }

  const size_t capacity_;
  mutable absl::Mutex mutex_;
  std::deque<std::function<void()>> queue_ ABSL_GUARDED_BY(mutex_);
  int idle_ ABSL_GUARDED_BY(mutex_) = 0;
  int busy_ ABSL_GUARDED_BY(mutex_) = 0;
  bool stopping_ ABSL_GUARDED_BY(mutex_) = false;
  std::vector<std::thread> workers_;
};

}  // namespace rigless::server
