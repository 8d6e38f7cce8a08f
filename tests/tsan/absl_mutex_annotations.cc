// ThreadSanitizer builds only (RIGLESS_TSAN, cmake/RiglessWarnings.cmake links this object into
// every target): makes absl::Mutex visible to TSan.
//
// Why: Debian's Abseil is not built with -fsanitize=thread, so the happens-before edges that
// an instrumented absl::Mutex announces (its ABSL_TSAN_MUTEX_* annotations) are compiled out,
// and TSan reports every pair of accesses that an absl::Mutex orders as a race (the project's
// locks are absl::Mutex, docs/hardening.md). Abseil has to come from Debian, so instead of
// rebuilding it this file interposes the Mutex member functions the project's code calls:
// our executables define them, so calls from our (instrumented) code land here; each one
// calls Abseil's own definition (dlsym RTLD_NEXT) and tells TSan about the acquire or the
// release on the mutex's address. Conditions are wrapped so that their predicate, which
// Abseil may evaluate in the thread that unlocks, is seen to run with the mutex held.
//
// What this does not give: TSan's lock-order (deadlock) checks for absl::Mutex, and races
// inside gRPC's own use of Abseil (gRPC is uninstrumented either way).
#include <dlfcn.h>
#include <sanitizer/tsan_interface.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "absl/base/options.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"

namespace {

#define RIGLESS_STRINGIFY_INNER(x) #x
#define RIGLESS_STRINGIFY(x) RIGLESS_STRINGIFY_INNER(x)

// Abseil's definition of `Mutex::<member>`: `member_mangled` is the member's part of the
// Itanium name after the class (e.g. "4LockEv"), the inline namespace comes from the headers.
void* RealMember(const char* member_mangled) {
  const std::string inline_namespace = RIGLESS_STRINGIFY(ABSL_OPTION_INLINE_NAMESPACE_NAME);
  const std::string name = "_ZN4absl" + std::to_string(inline_namespace.size()) + inline_namespace +
                           "5Mutex" + member_mangled;
  void* real = dlsym(RTLD_NEXT, name.c_str());
  if (real == nullptr) {
    std::fprintf(stderr, "tsan absl::Mutex annotations: %s not found in Abseil (%s)\n",
                 name.c_str(), dlerror());
    std::abort();
  }
  return real;
}

template <typename Fn>
Fn Real(const char* member_mangled) {
  return reinterpret_cast<Fn>(RealMember(member_mangled));
}

void Acquired(absl::Mutex* mu) { __tsan_acquire(mu); }
void Releasing(absl::Mutex* mu) { __tsan_release(mu); }

// A condition whose evaluation acquires and releases the mutex for TSan: Abseil evaluates it
// with the mutex held, in the waiting thread or in the one that unlocks.
struct AnnotatedCondition {
  AnnotatedCondition(const absl::Condition& original, absl::Mutex* mu)
      : original(&original), mu(mu), condition(&Eval, this) {}
  static bool Eval(void* self_pointer) {
    auto* self = static_cast<AnnotatedCondition*>(self_pointer);
    Acquired(self->mu);
    const bool holds = self->original->Eval();
    Releasing(self->mu);
    return holds;
  }
  const absl::Condition* original;
  absl::Mutex* mu;
  absl::Condition condition;
};

using Void = void (*)(absl::Mutex*);
using Bool = bool (*)(absl::Mutex*);
using WithCondition = void (*)(absl::Mutex*, const absl::Condition&);
using WithConditionAndDuration = bool (*)(absl::Mutex*, const absl::Condition&, absl::Duration);
using WithConditionAndTime = bool (*)(absl::Mutex*, const absl::Condition&, absl::Time);

}  // namespace

namespace absl {
ABSL_NAMESPACE_BEGIN

void Mutex::Lock() {
  static const auto real = Real<Void>("4LockEv");
  real(this);
  Acquired(this);
}

void Mutex::ReaderLock() {
  static const auto real = Real<Void>("10ReaderLockEv");
  real(this);
  Acquired(this);
}

bool Mutex::TryLock() {
  static const auto real = Real<Bool>("7TryLockEv");
  const bool locked = real(this);
  if (locked) Acquired(this);
  return locked;
}

bool Mutex::ReaderTryLock() {
  static const auto real = Real<Bool>("13ReaderTryLockEv");
  const bool locked = real(this);
  if (locked) Acquired(this);
  return locked;
}

void Mutex::Unlock() {
  static const auto real = Real<Void>("6UnlockEv");
  Releasing(this);
  real(this);
}

void Mutex::ReaderUnlock() {
  static const auto real = Real<Void>("12ReaderUnlockEv");
  Releasing(this);
  real(this);
}

void Mutex::LockWhen(const Condition& cond) {
  static const auto real = Real<WithCondition>("8LockWhenERKNS0_9ConditionE");
  AnnotatedCondition annotated(cond, this);
  real(this, annotated.condition);
  Acquired(this);
}

void Mutex::ReaderLockWhen(const Condition& cond) {
  static const auto real = Real<WithCondition>("14ReaderLockWhenERKNS0_9ConditionE");
  AnnotatedCondition annotated(cond, this);
  real(this, annotated.condition);
  Acquired(this);
}

bool Mutex::LockWhenWithTimeout(const Condition& cond, Duration timeout) {
  static const auto real =
      Real<WithConditionAndDuration>("19LockWhenWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  AnnotatedCondition annotated(cond, this);
  const bool holds = real(this, annotated.condition, timeout);
  Acquired(this);
  return holds;
}

bool Mutex::LockWhenWithDeadline(const Condition& cond, Time deadline) {
  static const auto real =
      Real<WithConditionAndTime>("20LockWhenWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  AnnotatedCondition annotated(cond, this);
  const bool holds = real(this, annotated.condition, deadline);
  Acquired(this);
  return holds;
}

void Mutex::Await(const Condition& cond) {
  static const auto real = Real<WithCondition>("5AwaitERKNS0_9ConditionE");
  AnnotatedCondition annotated(cond, this);
  Releasing(this);
  real(this, annotated.condition);
  Acquired(this);
}

bool Mutex::AwaitWithTimeout(const Condition& cond, Duration timeout) {
  static const auto real =
      Real<WithConditionAndDuration>("16AwaitWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  AnnotatedCondition annotated(cond, this);
  Releasing(this);
  const bool holds = real(this, annotated.condition, timeout);
  Acquired(this);
  return holds;
}

bool Mutex::AwaitWithDeadline(const Condition& cond, Time deadline) {
  static const auto real =
      Real<WithConditionAndTime>("17AwaitWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  AnnotatedCondition annotated(cond, this);
  Releasing(this);
  const bool holds = real(this, annotated.condition, deadline);
  Acquired(this);
  return holds;
}

ABSL_NAMESPACE_END
}  // namespace absl
