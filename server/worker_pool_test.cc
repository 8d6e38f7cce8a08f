#include "server/worker_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <future>

namespace rigless::server {
namespace {

TEST(WorkerPoolTest, RunsEverySubmittedTask) {
  std::atomic<int> done{0};
  {
    WorkerPool pool(3, 100);
    for (int i = 0; i < 100; ++i) ASSERT_TRUE(pool.TrySubmit([&] { ++done; }));
  }  // the destructor drains the queue
  EXPECT_EQ(done.load(), 100);
}

TEST(WorkerPoolTest, RejectsWhenWorkersAndQueueAreFull) {
  // Declared before the pool so that they outlive its workers (the pool joins first).
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  std::promise<void> started;
  WorkerPool pool(1, 1);
  ASSERT_TRUE(pool.TrySubmit([&started, gate] {
    started.set_value();
    gate.wait();
  }));
  started.get_future().wait();          // the only worker is busy
  EXPECT_TRUE(pool.TrySubmit([] {}));   // one may wait
  EXPECT_FALSE(pool.TrySubmit([] {}));  // the next is refused
  EXPECT_EQ(pool.queued(), 1u);
  EXPECT_EQ(pool.busy(), 1);
  release.set_value();
}

TEST(WorkerPoolTest, IdleWorkersCountAsCapacity) {
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  WorkerPool pool(2, 0);
  // Idle from construction on, whether or not the threads have run yet (they used to count
  // only once waiting, so a pool with a queue of 0 refused its first tasks under load).
  EXPECT_EQ(pool.idle(), 2);
  EXPECT_TRUE(pool.TrySubmit([gate] { gate.wait(); }));
  EXPECT_TRUE(pool.TrySubmit([gate] { gate.wait(); }));
  release.set_value();
}

}  // namespace
}  // namespace rigless::server
