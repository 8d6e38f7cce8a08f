#include "core/simd/simd_kernels.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>

// The copies core/simd/CMakeLists.txt compiled (RIGLESS_SIMD_HAVE_* say which).
namespace rigless::simd {
namespace baseline {
extern const KernelTable kTable;
}
#ifdef RIGLESS_SIMD_HAVE_AVX2
namespace avx2 {
extern const KernelTable kTable;
}
#endif
#ifdef RIGLESS_SIMD_HAVE_AVX512
namespace avx512 {
extern const KernelTable kTable;
}
#endif

namespace {

#if defined(__x86_64__) || defined(__i386__)
// What each copy was compiled with (-m flags in core/model/CMakeLists.txt). libgcc's and
// compiler-rt's checks include the OS saving the wide registers (XCR0).
bool CpuHasAvx2() { return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"); }
bool CpuHasAvx512() {
  return CpuHasAvx2() && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
         __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl");
}
#endif

std::vector<const KernelTable*> Detect() {
  std::vector<const KernelTable*> tables;
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
#ifdef RIGLESS_SIMD_HAVE_AVX512
  if (CpuHasAvx512()) tables.push_back(&avx512::kTable);
#endif
#ifdef RIGLESS_SIMD_HAVE_AVX2
  if (CpuHasAvx2()) tables.push_back(&avx2::kTable);
#endif
#endif
  tables.push_back(&baseline::kTable);
  return tables;
}

const KernelTable& Choose() {
  const std::vector<const KernelTable*> tables = SupportedKernels();
  const char* wanted = std::getenv("RIGLESS_SIMD");
  if (wanted == nullptr || *wanted == '\0') return *tables.front();
  for (const KernelTable* t : tables) {
    if (std::strcmp(t->isa, wanted) == 0) return *t;
  }
  // Not fatal: the result is the same up to rounding, only the speed differs.
  std::fprintf(stderr, "rigless: RIGLESS_SIMD=%s is not supported here (supported: %s); using %s\n",
               wanted, SupportedKernelNames().c_str(), tables.front()->isa);
  return *tables.front();
}

}  // namespace

std::vector<const KernelTable*> SupportedKernels() {
  static const std::vector<const KernelTable*> tables = Detect();
  return tables;
}

const KernelTable& ActiveKernels() {
  static const KernelTable& active = Choose();
  return active;
}

std::string SupportedKernelNames() {
  std::string names;
  for (const KernelTable* t : SupportedKernels()) {
    if (!names.empty()) names += ",";
    names += t->isa;
  }
  return names;
}

}  // namespace rigless::simd
