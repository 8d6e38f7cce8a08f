#include "server/worker_pool.h"

#include <algorithm>

namespace rigless::server {

WorkerPool::WorkerPool(int threads, int queue_capacity)
    : capacity_(static_cast<size_t>(std::max(queue_capacity, 0))) {
  // Idle from the start, not from when each thread first runs: otherwise a pool with a
  // queue of 0 refused work submitted right after construction, before its threads ran.
  idle_ = std::max(threads, 1);
  for (int i = 0; i < std::max(threads, 1); ++i) workers_.emplace_back([this] { Run(); });
}

WorkerPool::~WorkerPool() {
  {
    absl::MutexLock lock(&mutex_);
    stopping_ = true;
  }
  for (std::thread& t : workers_) t.join();
}

bool WorkerPool::TrySubmit(std::function<void()> task) {
  absl::MutexLock lock(&mutex_);
  if (stopping_) return false;
  // Idle workers take queued tasks at once, so they add to the capacity.
  if (queue_.size() >= capacity_ + static_cast<size_t>(idle_)) return false;
  queue_.push_back(std::move(task));
  return true;
}

size_t WorkerPool::queued() const {
  absl::MutexLock lock(&mutex_);
  return queue_.size();
}

int WorkerPool::busy() const {
  absl::MutexLock lock(&mutex_);
  return busy_;
}

int WorkerPool::idle() const {
  absl::MutexLock lock(&mutex_);
  return idle_;
}

void WorkerPool::Run() {
  mutex_.Lock();
  for (;;) {
    // This worker is counted in idle_ here (by the constructor, or after its last task).
    mutex_.Await(absl::Condition(this, &WorkerPool::HasWorkOrStopping));
    --idle_;
    if (queue_.empty()) break;  // stopping and drained
    std::function<void()> task = std::move(queue_.front());
    queue_.pop_front();
    ++busy_;
    mutex_.Unlock();
    task();
    mutex_.Lock();
    --busy_;
    ++idle_;
  }
  mutex_.Unlock();
}

}  // namespace rigless::server
