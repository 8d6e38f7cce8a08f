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
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  ready_.notify_all();
  for (std::thread& t : workers_) t.join();
}

bool WorkerPool::TrySubmit(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_) return false;
    // Idle workers take queued tasks at once, so they add to the capacity.
    if (queue_.size() >= capacity_ + static_cast<size_t>(idle_)) return false;
    queue_.push_back(std::move(task));
  }
  ready_.notify_one();
  return true;
}

size_t WorkerPool::queued() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return queue_.size();
}

int WorkerPool::busy() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return busy_;
}

int WorkerPool::idle() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return idle_;
}

void WorkerPool::Run() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    // This worker is counted in idle_ here (by the constructor, or after its last task).
    ready_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
    --idle_;
    if (queue_.empty()) return;  // stopping and drained
    std::function<void()> task = std::move(queue_.front());
    queue_.pop_front();
    ++busy_;
    lock.unlock();
    task();
    lock.lock();
    --busy_;
    ++idle_;
  }
}

}  // namespace rigless::server
