// Preparation of meshes (decode, validate, proxy, skinning, part codes: 0.1 s to minutes
// for a huge mesh) on threads of its own with a bounded queue, apart from the frame
// workers (server/worker_pool.h), so that one big upload never holds up the frames of
// running streams.
//
//   - One job per mesh id: a caller asking for a mesh whose preparation is queued or
//     running joins that job (and is never refused), so concurrent misses build once.
//   - Bounded: when every preparation thread is busy and the queue is full, a new job is
//     refused at once (Submit fails with RESOURCE_EXHAUSTED) with an estimate of when to
//     retry, rather than accepted and started only after a client gave up on it.
//   - Stops when nobody waits: every caller says whether it has gone (its call cancelled);
//     a job whose callers have all gone stops at the preparation's next stage
//     (PrepareControl) or is dropped before it starts.
//   - Has a deadline: a job not done within `timeout` of being queued stops with
//     DEADLINE_EXCEEDED.
//
// Thread-safe. The callbacks of a caller run on a preparation thread (never inside
// Submit), with no lock of this class held.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "server/mesh_cache.h"
#include "server/worker_pool.h"

namespace rigless::server {

struct PrepareQueueOptions {
  // Preparations that run at once (threads). Default 1.
  int threads = 1;
  // Preparations that may wait for a thread; beyond it Submit refuses. Default 16.
  int queue_capacity = 16;
  // A preparation not finished this long after it was queued stops with
  // DEADLINE_EXCEEDED (0 = no deadline). Default 120 s.
  std::chrono::milliseconds timeout{120'000};
};

// How a job ended (the `result` label of rigless_prepare_total).
enum class PrepareResult { kOk, kFailed, kCancelled, kTimedOut, kRejected };

struct PrepareQueueStats {
  uint64_t ok = 0;         // prepared (or found prepared by a rebuild job)
  uint64_t failed = 0;     // the mesh was refused (invalid, over a limit) or not cached
  uint64_t cancelled = 0;  // every caller waiting for it had gone
  uint64_t timed_out = 0;  // past PrepareQueueOptions::timeout
  uint64_t rejected = 0;   // refused by Submit: threads busy and queue full
  size_t queued = 0;       // jobs waiting for a thread now
  int running = 0;         // jobs on a thread now
};

class PrepareQueue {
 public:
  // One caller of a job.
  struct Waiter {
    // Polled before and during the preparation (from a preparation thread): true once the
    // caller no longer wants the result (its call was cancelled). Must stay callable until
    // `done` has been called.
    std::function<bool()> gone;
    // Called exactly once, from a preparation thread: the pinned prepared mesh, or the
    // error (the builder's, NotFound when neither the mesh nor its upload is cached any
    // more, DeadlineExceeded, Cancelled once `gone` said true).
    std::function<void(absl::StatusOr<PreparedHandle>)> done;
  };

  // Called once per finished job (not for refusals): how it ended, seconds it waited for
  // a thread, seconds it ran (-1 if it never started). For metrics.
  using Observer =
      std::function<void(PrepareResult result, double queue_seconds, double build_seconds)>;

  // `cache` must outlive the queue.
  PrepareQueue(MeshCache* cache, const PrepareQueueOptions& options, Observer observer = {});
  // Lets the jobs already queued run (their callers are told), then joins the threads.
  ~PrepareQueue();
  PrepareQueue(const PrepareQueue&) = delete;
  PrepareQueue& operator=(const PrepareQueue&) = delete;

  // Prepares mesh `id` for `waiter`: from `upload` (verified Draco bytes, stored in the
  // cache: MeshCache::Insert) or, without it, from the cache's own upload
  // (MeshCache::Get). Joins the job of `id` if there is one. OK: `waiter.done` will be
  // called. Errors (and then `waiter.done` is never called): ResourceExhausted when every
  // thread is busy and the queue is full (retry_after() says when to try again).
  absl::Status Submit(const std::string& id, std::optional<std::string> upload, Waiter waiter);

  // When a refused caller should try again: the queue's work ahead divided by the
  // threads, at the recent mean preparation time; at least 100 ms, at most 30 s.
  std::chrono::milliseconds retry_after() const;

  const PrepareQueueOptions& options() const { return options_; }
  PrepareQueueStats stats() const;

 private:
  struct Job;
  void Run(const std::shared_ptr<Job>& job);
  // The PrepareControl check of a running job: tells callers that have gone, then
  // Cancelled when none is left, DeadlineExceeded past the deadline.
  absl::Status Check(const std::shared_ptr<Job>& job);
  // Removes the waiters of `job` that have gone and tells them (with no lock held).
  void DropGoneWaiters(const std::shared_ptr<Job>& job);
  // Ends `job` with `result` for everyone still waiting; counts it.
  void Finish(const std::shared_ptr<Job>& job, const absl::StatusOr<PreparedHandle>& result,
              PrepareResult how, double build_seconds);

  MeshCache* const cache_;
  const PrepareQueueOptions options_;
  const Observer observer_;
  // Guards the members below and every Job's fields (waiters, upload, times).
  mutable absl::Mutex mutex_;
  // Queued or running, by mesh id.
  std::map<std::string, std::shared_ptr<Job>> jobs_ ABSL_GUARDED_BY(mutex_);
  PrepareQueueStats stats_ ABSL_GUARDED_BY(mutex_);
  // Exponentially weighted, for retry_after.
  double mean_build_seconds_ ABSL_GUARDED_BY(mutex_) = 1.0;
  // Last member: destroyed (and joined) first, while the rest is still there.
  WorkerPool pool_;
};

}  // namespace rigless::server
