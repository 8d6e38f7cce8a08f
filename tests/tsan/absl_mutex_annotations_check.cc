// Checks tests/tsan/absl_mutex_annotations.cc under ThreadSanitizer (scripts/test-sanitized-
// service runs it twice): `ordered` touches data only under an absl::Mutex (Lock, and Await on
// a condition that another thread makes true) and must run without a report; `racy` adds one
// write in each thread outside the mutex, which TSan must still report (exit code 66 there).
#include <cstdio>
#include <cstring>
#include <thread>

#include "absl/synchronization/mutex.h"

namespace {

absl::Mutex mu;
int guarded_count ABSL_GUARDED_BY(mu) = 0;
bool ready ABSL_GUARDED_BY(mu) = false;
int unguarded = 0;

}  // namespace

int main(int argc, char** argv) {
  const bool racy = argc == 2 && std::strcmp(argv[1], "racy") == 0;
  if (argc != 2 || (!racy && std::strcmp(argv[1], "ordered") != 0)) {
    std::fprintf(stderr, "usage: %s ordered|racy\n", argv[0]);
    return 2;
  }
  std::thread other([racy] {
    if (racy) unguarded = 1;
    absl::MutexLock lock(&mu);
    ++guarded_count;
    ready = true;
  });
  if (racy) unguarded = 2;
  {
    absl::MutexLock lock(&mu);
    mu.Await(absl::Condition(&ready));
    ++guarded_count;
  }
  other.join();
  absl::MutexLock lock(&mu);
  // `unguarded` is read here (after the join, so no race) to keep its writes in the program.
  return guarded_count == 2 && (unguarded != 0) == racy ? 0 : 1;
}
