// A fixed set of threads running pose-transfer work from one bounded FIFO queue.
//
// Bounded on purpose: when every worker is busy and the queue is full, TrySubmit fails
// and the service answers RESOURCE_EXHAUSTED at once, so load beyond capacity turns
// into fast errors clients can retry elsewhere instead of unbounded latency and memory.
// Thread-safe.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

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

  const size_t capacity_;
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<std::function<void()>> queue_;
  int idle_ = 0;
  int busy_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace rigless::server
