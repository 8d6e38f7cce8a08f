#include "server/call_watchdog.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

namespace rigless::server {
namespace {

using Clock = CallWatchdog::Clock;
using std::chrono::milliseconds;

bool WaitUntil(const std::function<bool()>& done, milliseconds limit = milliseconds(5000)) {
  const Clock::time_point end = Clock::now() + limit;
  while (!done()) {
    if (Clock::now() > end) return false;
    std::this_thread::sleep_for(milliseconds(2));
  }
  return true;
}

TEST(CallWatchdogTest, ExpiresOnlyArmedWatchesPastTheirDeadline) {
  CallWatchdog watchdog(milliseconds(5));
  std::atomic<int> expired_a{0}, expired_b{0}, expired_c{0};
  auto a = watchdog.Add([&] { ++expired_a; });
  auto b = watchdog.Add([&] { ++expired_b; });
  auto c = watchdog.Add([&] { ++expired_c; });
  a->Arm(Clock::now() + milliseconds(20), "the header");
  b->Arm(Clock::now() + milliseconds(20), "frame 3");
  b->Disarm();                                            // the frame came
  c->Arm(Clock::now() + std::chrono::hours(1), "chunk");  // far away
  ASSERT_TRUE(WaitUntil([&] { return expired_a.load() == 1; }));
  std::this_thread::sleep_for(milliseconds(50));
  EXPECT_EQ(expired_a.load(), 1) << "an expiry runs once";
  EXPECT_EQ(expired_b.load(), 0);
  EXPECT_EQ(expired_c.load(), 0);
  EXPECT_EQ(a->expired(), "the header");
  EXPECT_EQ(b->expired(), "");
  a->Arm(Clock::now(), "again");  // no effect once expired
  std::this_thread::sleep_for(milliseconds(30));
  EXPECT_EQ(expired_a.load(), 1);
  EXPECT_EQ(a->expired(), "the header");
  watchdog.Remove(*a);
  watchdog.Remove(*b);
  watchdog.Remove(*c);
  EXPECT_EQ(watchdog.size(), 0u);
}

TEST(CallWatchdogTest, RemovedWatchNeverExpires) {
  CallWatchdog watchdog(milliseconds(1));
  std::atomic<int> expired{0};
  auto w = watchdog.Add([&] { ++expired; });
  w->Arm(Clock::now(), "x");
  watchdog.Remove(*w);
  std::this_thread::sleep_for(milliseconds(30));
  EXPECT_EQ(expired.load(), 0);
}

// The expiry action may end the call inline (gRPC can run reactions on the cancelling
// thread): Remove and Disarm from inside it must not deadlock.
TEST(CallWatchdogTest, ActionMayRemoveItsOwnWatch) {
  CallWatchdog watchdog(milliseconds(1));
  std::atomic<bool> done{false};
  std::shared_ptr<CallWatchdog::Watch> w;
  w = watchdog.Add([&] {
    w->Disarm();
    watchdog.Remove(*w);
    done = true;
  });
  w->Arm(Clock::now(), "x");
  ASSERT_TRUE(WaitUntil([&] { return done.load(); }));
  EXPECT_EQ(watchdog.size(), 0u);
}

// Many calls arming, disarming and going away while the watchdog expires some (run under
// TSan by scripts/test-sanitized-service).
TEST(CallWatchdogTest, ConcurrentCallsAndExpiries) {
  CallWatchdog watchdog(milliseconds(1));
  std::atomic<int> expiries{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 200; ++i) {
        auto w = watchdog.Add([&] { ++expiries; });
        for (int k = 0; k < 5; ++k) {
          w->Arm(Clock::now() + milliseconds((i + t + k) % 3), "wait");
          if ((i + k) % 2 == 0) std::this_thread::sleep_for(std::chrono::microseconds(500));
          w->Disarm();
        }
        watchdog.Remove(*w);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(watchdog.size(), 0u);
  EXPECT_GT(expiries.load(), 0);
}

}  // namespace
}  // namespace rigless::server
