#include "server/prepare_queue.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"

namespace rigless::server {
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::string ShortId(const std::string& id) { return id.substr(0, 12); }

// One caller's copy of a job's result. An error gets a status of its own: sharing one
// status between callers on several threads shares its heap representation, released in
// Debian's abseil library, which ThreadSanitizer cannot see into (docs/hardening.md).
absl::StatusOr<PreparedHandle> ForOneCaller(const absl::StatusOr<PreparedHandle>& result) {
  if (result.ok()) return result;
  return absl::Status(result.status().code(), result.status().message());
}

}  // namespace

struct PrepareQueue::Job {
  std::string id;
  std::optional<std::string> upload;
  std::vector<std::shared_ptr<Waiter>> waiters;
  Clock::time_point queued_at;
  Clock::time_point deadline = Clock::time_point::max();
  Clock::time_point started_at;
  // Set once the job is out of jobs_ (stopped, or finished): later callers start a new one.
  bool ended = false;
};

PrepareQueue::PrepareQueue(MeshCache* cache, const PrepareQueueOptions& options, Observer observer)
    : cache_(cache),
      options_(options),
      observer_(std::move(observer)),
      pool_(std::max(options.threads, 1), std::max(options.queue_capacity, 0)) {}

PrepareQueue::~PrepareQueue() = default;

absl::Status PrepareQueue::Submit(const std::string& id, std::optional<std::string> upload,
                                  Waiter waiter) {
  auto shared_waiter = std::make_shared<Waiter>(std::move(waiter));
  absl::MutexLock lock(&mutex_);
  if (auto it = jobs_.find(id); it != jobs_.end()) {
    Job& job = *it->second;
    job.waiters.push_back(std::move(shared_waiter));
    // A rebuild from the cache's upload that has not started yet may as well use these
    // bytes: the cache's copy can be evicted before it runs.
    if (!job.upload.has_value() && upload.has_value() && job.started_at == Clock::time_point())
      job.upload = std::move(upload);
    return absl::OkStatus();
  }
  auto job = std::make_shared<Job>();
  job->id = id;
  job->upload = std::move(upload);
  job->waiters.push_back(std::move(shared_waiter));
  job->queued_at = Clock::now();
  if (options_.timeout.count() > 0) job->deadline = job->queued_at + options_.timeout;
  if (!pool_.TrySubmit([this, job] { Run(job); })) {
    ++stats_.rejected;
    return absl::ResourceExhaustedError(absl::StrCat(
        "every preparation thread (--prepare-threads ", pool_.threads(),
        ") is busy and the preparation queue (--prepare-queue ", options_.queue_capacity,
        ") is full; mesh ", ShortId(id), " was not accepted"));
  }
  jobs_.emplace(id, std::move(job));
  return absl::OkStatus();
}

std::chrono::milliseconds PrepareQueue::retry_after() const {
  const double ahead = static_cast<double>(pool_.queued()) + pool_.busy();
  double mean;
  {
    absl::MutexLock lock(&mutex_);
    mean = mean_build_seconds_;
  }
  const double seconds = ahead / pool_.threads() * mean;
  return std::chrono::milliseconds(static_cast<int64_t>(std::clamp(seconds, 0.1, 30.0) * 1000));
}

PrepareQueueStats PrepareQueue::stats() const {
  PrepareQueueStats s;
  {
    absl::MutexLock lock(&mutex_);
    s = stats_;
  }
  s.queued = pool_.queued();
  s.running = pool_.busy();
  return s;
}

void PrepareQueue::DropGoneWaiters(const std::shared_ptr<Job>& job) {
  std::vector<std::shared_ptr<Waiter>> waiters;
  {
    absl::MutexLock lock(&mutex_);
    waiters = job->waiters;
  }
  // `gone` may take the caller's own locks (gRPC's): never call it under ours.
  std::vector<std::shared_ptr<Waiter>> left;
  for (const std::shared_ptr<Waiter>& w : waiters) {
    if (w->gone && w->gone()) left.push_back(w);
  }
  if (left.empty()) return;
  std::vector<std::shared_ptr<Waiter>> removed;
  {
    absl::MutexLock lock(&mutex_);
    auto& list = job->waiters;
    for (const std::shared_ptr<Waiter>& w : left) {
      // Not there any more: Finish took it and tells it the result.
      if (auto it = std::find(list.begin(), list.end(), w); it != list.end()) {
        list.erase(it);
        removed.push_back(w);
      }
    }
  }
  for (const std::shared_ptr<Waiter>& w : removed) {
    w->done(absl::CancelledError(
        absl::StrCat("the call waiting for mesh ", ShortId(job->id), " has gone")));
  }
}

absl::Status PrepareQueue::Check(const std::shared_ptr<Job>& job) {
  DropGoneWaiters(job);
  absl::MutexLock lock(&mutex_);
  if (Clock::now() > job->deadline) {
    return absl::DeadlineExceededError(
        absl::StrCat("preparing mesh ", ShortId(job->id), " took longer than --prepare-timeout ",
                     static_cast<double>(options_.timeout.count()) / 1000, " s"));
  }
  if (job->waiters.empty()) {
    // Out of jobs_ now, so a caller arriving from here on starts a fresh job instead of
    // joining one that is stopping (the cache lets that one build again).
    if (!job->ended) {
      job->ended = true;
      jobs_.erase(job->id);
    }
    return absl::CancelledError(absl::StrCat("every call waiting for the preparation of mesh ",
                                             ShortId(job->id), " has gone"));
  }
  return absl::OkStatus();
}

void PrepareQueue::Run(const std::shared_ptr<Job>& job) {
  const double queue_seconds = Since(job->queued_at);
  {
    absl::MutexLock lock(&mutex_);
    job->started_at = Clock::now();
  }
  // Before any work: callers that gave up while it was queued, a deadline passed there.
  if (absl::Status s = Check(job); !s.ok()) {
    const PrepareResult how =
        absl::IsCancelled(s) ? PrepareResult::kCancelled : PrepareResult::kTimedOut;
    if (observer_) observer_(how, queue_seconds, -1);
    return Finish(job, s, how, 0);
  }
  const PrepareControl control{[this, job] { return Check(job); }};
  std::optional<std::string> upload;
  {
    absl::MutexLock lock(&mutex_);
    upload = std::move(job->upload);
    job->upload.reset();
  }
  const Clock::time_point start = Clock::now();
  absl::StatusOr<PreparedHandle> result = upload.has_value()
                                              ? cache_->Insert(job->id, *std::move(upload), control)
                                              : cache_->Get(job->id, control);
  const double build_seconds = Since(start);
  PrepareResult how = PrepareResult::kOk;
  if (!result.ok()) {
    how = absl::IsCancelled(result.status())          ? PrepareResult::kCancelled
          : absl::IsDeadlineExceeded(result.status()) ? PrepareResult::kTimedOut
                                                      : PrepareResult::kFailed;
  }
  if (observer_) observer_(how, queue_seconds, build_seconds);
  Finish(job, result, how, build_seconds);
}

void PrepareQueue::Finish(const std::shared_ptr<Job>& job,
                          const absl::StatusOr<PreparedHandle>& result, PrepareResult how,
                          double build_seconds) {
  std::vector<std::shared_ptr<Waiter>> waiters;
  {
    absl::MutexLock lock(&mutex_);
    if (!job->ended) {
      job->ended = true;
      jobs_.erase(job->id);
    }
    waiters.swap(job->waiters);
    switch (how) {
      case PrepareResult::kOk:
        ++stats_.ok;
        break;
      case PrepareResult::kFailed:
        ++stats_.failed;
        break;
      case PrepareResult::kCancelled:
        ++stats_.cancelled;
        break;
      case PrepareResult::kTimedOut:
        ++stats_.timed_out;
        break;
      case PrepareResult::kRejected:
        ++stats_.rejected;
        break;
    }
    // Only whole preparations say how long the next ones will take.
    if (how == PrepareResult::kOk && build_seconds > 0) {
      mean_build_seconds_ = 0.8 * mean_build_seconds_ + 0.2 * build_seconds;
    }
  }
  for (const std::shared_ptr<Waiter>& w : waiters) w->done(ForOneCaller(result));
}

}  // namespace rigless::server
