#include "server/prepare_queue.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

#include "tests/testing/preparation_gate.h"

namespace rigless::server {
namespace {

using std::chrono::milliseconds;

// A builder whose preparations wait at a gate (tests/testing/preparation_gate.h) until the
// test opens it, or until their control asks them to stop.
class GatedBuilder : public testing::PreparationGate {
 public:
  MeshCache::Builder Make() {
    return [this](const std::string& id, const std::string&, const PrepareControl& control)
               -> absl::StatusOr<std::shared_ptr<const PreparedMesh>> {
      if (absl::Status held = Hold(id, control); !held.ok()) return held;
      auto mesh = std::make_shared<PreparedMesh>();
      mesh->name = id;
      return mesh;
    };
  }
};

// What a caller got.
struct Outcome {
  std::mutex mutex;
  std::condition_variable done;
  std::vector<absl::StatusOr<PreparedHandle>> results;

  PrepareQueue::Waiter Waiter(std::atomic<bool>* gone = nullptr) {
    PrepareQueue::Waiter w;
    w.gone = [gone] { return gone != nullptr && gone->load(); };
    w.done = [this](absl::StatusOr<PreparedHandle> r) {
      std::lock_guard<std::mutex> lock(mutex);
      results.push_back(std::move(r));
      done.notify_all();
    };
    return w;
  }
  std::vector<absl::StatusOr<PreparedHandle>> Wait(size_t n) {
    std::unique_lock<std::mutex> lock(mutex);
    done.wait(lock, [&] { return results.size() >= n; });
    return results;
  }
};

TEST(PrepareQueueTest, CallersOfOneMeshShareOneBuild) {
  GatedBuilder builder;
  MeshCache cache({}, builder.Make());
  PrepareQueue queue(&cache, {.threads = 1, .queue_capacity = 0});
  Outcome outcome;
  ASSERT_TRUE(queue.Submit("a", "bytes", outcome.Waiter()).ok());
  builder.WaitStarted(1);
  // The only thread is busy and the queue holds nothing more, but these join the job of "a".
  ASSERT_TRUE(queue.Submit("a", "bytes", outcome.Waiter()).ok());
  ASSERT_TRUE(queue.Submit("a", std::nullopt, outcome.Waiter()).ok());
  builder.Open();
  const auto results = outcome.Wait(3);
  for (const auto& r : results) {
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->get(), results[0]->get());
  }
  EXPECT_EQ(builder.started(), 1);
  EXPECT_EQ(cache.stats().builds, 1u);
  EXPECT_EQ(queue.stats().ok, 1u);
}

TEST(PrepareQueueTest, AFullQueueRefusesNewMeshesWithARetryHint) {
  GatedBuilder builder;
  MeshCache cache({}, builder.Make());
  PrepareQueue queue(&cache, {.threads = 1, .queue_capacity = 1});
  Outcome outcome;
  ASSERT_TRUE(queue.Submit("a", "bytes", outcome.Waiter()).ok());
  builder.WaitStarted(1);
  ASSERT_TRUE(queue.Submit("b", "bytes", outcome.Waiter()).ok());  // waits in the queue
  Outcome refused;
  const absl::Status full = queue.Submit("c", "bytes", refused.Waiter());
  EXPECT_TRUE(absl::IsResourceExhausted(full)) << full;
  EXPECT_NE(full.message().find("--prepare-queue 1"), std::string::npos) << full;
  EXPECT_GE(queue.retry_after(), milliseconds(100));
  EXPECT_LE(queue.retry_after(), milliseconds(30'000));
  EXPECT_EQ(queue.stats().rejected, 1u);
  EXPECT_EQ(queue.stats().queued, 1u);
  EXPECT_EQ(queue.stats().running, 1);
  builder.Open();
  for (const auto& r : outcome.Wait(2)) EXPECT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(refused.results.empty()) << "a refused caller is never called back";
  // Room again.
  ASSERT_TRUE(queue.Submit("c", "bytes", refused.Waiter()).ok());
  EXPECT_TRUE(refused.Wait(1)[0].ok());
}

TEST(PrepareQueueTest, APreparationStopsWhenEveryCallerHasGone) {
  GatedBuilder builder;
  MeshCache cache({}, builder.Make());
  PrepareQueue queue(&cache, {.threads = 1, .queue_capacity = 4});
  std::atomic<bool> first_gone{false}, second_gone{false};
  Outcome outcome;
  ASSERT_TRUE(queue.Submit("a", "bytes", outcome.Waiter(&first_gone)).ok());
  ASSERT_TRUE(queue.Submit("a", std::nullopt, outcome.Waiter(&second_gone)).ok());
  builder.WaitStarted(1);
  first_gone.store(true);
  // One caller is still waiting: the build goes on; that one is told it was cancelled.
  EXPECT_TRUE(absl::IsCancelled(outcome.Wait(1)[0].status()));
  second_gone.store(true);
  const std::vector<absl::Status> stopped = builder.WaitStopped(1);
  EXPECT_TRUE(absl::IsCancelled(stopped[0])) << stopped[0];
  const auto results = outcome.Wait(2);
  EXPECT_TRUE(absl::IsCancelled(results[1].status())) << results[1].status();
  // Counted once the thread is done with the job (and the cache with the build).
  for (int i = 0; i < 200 && queue.stats().cancelled == 0; ++i) {
    std::this_thread::sleep_for(milliseconds(5));
  }
  EXPECT_EQ(queue.stats().cancelled, 1u);
  EXPECT_FALSE(cache.Contains("a")) << "a stopped upload stores nothing";
  // A caller arriving afterwards gets a fresh preparation, not the stopped one's error.
  builder.Open();
  Outcome later;
  ASSERT_TRUE(queue.Submit("a", "bytes", later.Waiter()).ok());
  EXPECT_TRUE(later.Wait(1)[0].ok());
}

TEST(PrepareQueueTest, AJobWhoseCallersLeftWhileQueuedNeverStarts) {
  GatedBuilder builder;
  MeshCache cache({}, builder.Make());
  PrepareQueue queue(&cache, {.threads = 1, .queue_capacity = 4});
  Outcome outcome;
  ASSERT_TRUE(queue.Submit("a", "bytes", outcome.Waiter()).ok());
  builder.WaitStarted(1);
  std::atomic<bool> gone{false};
  Outcome quitter;
  ASSERT_TRUE(queue.Submit("b", "bytes", quitter.Waiter(&gone)).ok());
  gone.store(true);
  builder.Open();
  EXPECT_TRUE(absl::IsCancelled(quitter.Wait(1)[0].status()));
  EXPECT_TRUE(outcome.Wait(1)[0].ok());
  EXPECT_EQ(builder.started(), 1) << "b was built although nobody waited for it";
}

TEST(PrepareQueueTest, APreparationPastItsDeadlineStops) {
  GatedBuilder builder;  // never opened: only the deadline ends it
  MeshCache cache({}, builder.Make());
  PrepareQueue queue(&cache, {.threads = 1, .queue_capacity = 1, .timeout = milliseconds(100)});
  Outcome outcome;
  ASSERT_TRUE(queue.Submit("a", "bytes", outcome.Waiter()).ok());
  const absl::Status status = outcome.Wait(1)[0].status();
  EXPECT_TRUE(absl::IsDeadlineExceeded(status)) << status;
  EXPECT_NE(status.message().find("--prepare-timeout 0.1 s"), std::string::npos) << status;
  for (int i = 0; i < 200 && queue.stats().timed_out == 0; ++i) {
    std::this_thread::sleep_for(milliseconds(5));
  }
  EXPECT_EQ(queue.stats().timed_out, 1u);
}

TEST(PrepareQueueTest, ObserverSeesEveryFinishedJob) {
  GatedBuilder builder;
  builder.Open();
  MeshCache cache({}, builder.Make());
  std::mutex mutex;
  std::vector<PrepareResult> seen;
  PrepareQueue queue(&cache, {}, [&](PrepareResult r, double queue_s, double build_s) {
    EXPECT_GE(queue_s, 0);
    EXPECT_GE(build_s, 0);
    std::lock_guard<std::mutex> lock(mutex);
    seen.push_back(r);
  });
  Outcome outcome;
  ASSERT_TRUE(queue.Submit("a", "bytes", outcome.Waiter()).ok());
  ASSERT_TRUE(outcome.Wait(1)[0].ok());
  Outcome missing;
  ASSERT_TRUE(queue.Submit("never-uploaded", std::nullopt, missing.Waiter()).ok());
  EXPECT_TRUE(absl::IsNotFound(missing.Wait(1)[0].status()));
  for (int i = 0; i < 200; ++i) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (seen.size() == 2) break;
    }
    std::this_thread::sleep_for(milliseconds(5));
  }
  std::lock_guard<std::mutex> lock(mutex);
  EXPECT_EQ(seen, (std::vector<PrepareResult>{PrepareResult::kOk, PrepareResult::kFailed}));
}

}  // namespace
}  // namespace rigless::server
