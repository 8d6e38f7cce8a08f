// Single-core float32 GEMM rate of Eigen, as JSON: rigless_gemm_peak [N]. Built twice by
// bench/CMakeLists.txt: with the project's flags (what rigless_core runs with) and with
// -march=native (what the same Eigen code reaches with the CPU's widest SIMD).
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <optional>
#include <vector>

#include "cli/cli.h"

int main(int argc, char** argv) {
  int n = 1024;
  CLI::App app("Single-core float32 GEMM rate of Eigen (N x N), as JSON.", "rigless_gemm_peak");
  app.add_option("N", n, "matrix size")->capture_default_str()->check(CLI::Range(16, 8192));
  if (std::optional<int> exit = rigless::cli::Parse(app, argc, argv)) return *exit;
  Eigen::setNbThreads(1);
  using M = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const M a = M::Random(n, n), b = M::Random(n, n);
  M c(n, n);
  c.noalias() = a * b;
  std::vector<double> t;
  for (int r = 0; r < 9; ++r) {
    const auto s = std::chrono::steady_clock::now();
    c.noalias() = a * b;
    t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - s).count());
  }
  std::sort(t.begin(), t.end());
  const double gf = 2.0 * n * n * n * 1e-9;
  std::printf(
      "{\"kind\": \"gemm_eigen\", \"n\": %d, \"simd\": \"%s\", \"gflops_median\": %.2f, "
      "\"gflops_best\": %.2f, \"checksum\": %.3f}\n",
      n, Eigen::SimdInstructionSetsInUse(), gf / t[t.size() / 2], gf / t.front(),
      static_cast<double>(c(0, 0)));
  return 0;
}
