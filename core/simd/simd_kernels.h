// The per-frame arithmetic (the network's dense layers and EdgeConv, docs/weights-format.md
// §Inference, and the target's linear blend skinning) behind a table of function pointers chosen
// once per process for the widest SIMD the CPU has, so one portable binary runs AVX-512 code on a
// CPU that has it.
//
// Why a table and raw pointers: the kernels are Eigen code compiled several times with
// different -m flags (simd_kernels_impl.cc). Eigen's templates would otherwise be
// instantiated under the same names in every copy and the linker would keep an arbitrary
// one, so each copy renames Eigen's namespace and this header must not include Eigen.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace rigless::simd {

// A row-major float matrix view: element (r, c) at data[r * stride + c].
struct ConstMatrixView {
  const float* data;
  int rows, cols, stride;
};
struct MatrixView {
  float* data;
  int rows, cols, stride;
};

// y = x · weight_t + bias, then, when `scale` is non-null, ReLU and y·scale + shift per
// channel (the Linear → ReLU → folded-BN layer).
struct DenseArgs {
  ConstMatrixView x;      // R × in
  const float* weight_t;  // in × out, contiguous
  const float* bias;      // out
  const float* scale;     // out, or null for a plain Linear
  const float* shift;     // out
  MatrixView y;           // R × out, must not alias x
};

// The split EdgeConv of core/model/layers.h. Scratch buffers are the caller's (one
// Workspace per thread): receiver and sender N × C_out, hidden and messages
// block_rows × C_out where block_rows ≥ max(kEdgeBlockRows, the largest in-degree).
struct EdgeConvArgs {
  ConstMatrixView x;        // N × C_in
  const float* receiver_t;  // C_in × C_out, (A − B)ᵀ
  const float* sender_t;    // C_in × C_out, Bᵀ
  const float* bias0;
  const float* scale0;
  const float* shift0;
  const float* lin1_t;  // C_out × C_out
  const float* bias1;
  const float* scale1;
  const float* shift1;
  int c_out;
  const int32_t* row_offsets;  // N + 1
  const int32_t* neighbours;
  int block_rows;  // rows of hidden/messages; edges of consecutive receivers per GEMM
  float* receiver;
  float* sender;
  float* hidden;
  float* messages;
  MatrixView out;  // N × C_out, must not alias x
};

// Linear blend skinning with k influences per vertex (core/skinning/articulation.h's
// LbsTopK): out_i = (Σ_j w_ij A_{p_ij}) [rest_i; 1] for 4×4 affines A stored column-major,
// 16 floats each (last row zero).
struct BlendAffinesArgs {
  int vertices;          // N
  int influences;        // k ≥ 1
  const float* rest;     // N × 3, contiguous
  const int32_t* parts;  // N × k, indices into affines
  const float* weights;  // N × k
  const float* affines;  // parts × 16
  float* out;            // N × 3, must not alias rest
};

// One compiled copy of the kernels.
struct KernelTable {
  const char* isa;  // "avx512", "avx2", "baseline"
  void (*dense)(const DenseArgs&);
  void (*edge_conv)(const EdgeConvArgs&);
  // c = aᵀ · b (a R × M, b R × N, c M × N; c must not alias a or b): the encoder's part
  // pooling.
  void (*transposed_product)(const ConstMatrixView& a, const ConstMatrixView& b,
                             const MatrixView& c);
  // The per-frame LBS of the full-resolution target.
  void (*blend_affines)(const BlendAffinesArgs&);
};

// Every copy this CPU can run, widest first (the baseline copy always last).
std::vector<const KernelTable*> SupportedKernels();

// The copy the network uses: the widest supported, or the one RIGLESS_SIMD names
// ("avx512", "avx2", "baseline") if the CPU supports it — for benchmarks and for
// reproducing results of another machine. Chosen on first call; thread-safe.
const KernelTable& ActiveKernels();

// Names of the copies SupportedKernels() returns, comma-separated (for logs and --version).
std::string SupportedKernelNames();

}  // namespace rigless::simd
