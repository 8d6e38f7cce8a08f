// The building blocks of the network in their inference form
// (docs/weights-format.md §Inference): BatchNorm folded into per-channel
// affines, Linear→ReLU→BN layers, and EdgeConv with its fast split path and the
// naive per-edge reference it is tested against.
//
// Layers are immutable after Create and safe to share between threads; all
// mutable scratch is in the caller's Workspace.
#pragma once

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/model/workspace.h"
#include "core/preprocess/graph.h"
#include "core/simd/simd_kernels.h"

namespace rigless {

using ConstMatrixRef = Eigen::Ref<const RowMatrixXf, 0, Eigen::OuterStride<>>;
using MatrixRef = Eigen::Ref<RowMatrixXf, 0, Eigen::OuterStride<>>;

// Raw eval-mode BatchNorm: y = (x − running_mean) / sqrt(running_var + ε) · weight + bias.
struct BatchNormParams {
  Eigen::RowVectorXf weight, bias, running_mean, running_var;  // C each
};

// y = x · scale + shift per channel (row vectors of C).
struct ChannelAffine {
  Eigen::RowVectorXf scale, shift;

  // Folds eval-mode BN, in double: scale = γ / sqrt(σ² + ε), shift = β − μ·scale.
  static ChannelAffine FoldBatchNorm(const BatchNormParams& bn, double eps);
};

// y = x Wᵀ + b (PyTorch nn.Linear), optionally followed by ReLU and a folded BN
// (the MLP layer of docs/network.md: Linear → ReLU → BN).
class DenseLayer {
 public:
  // weight out×in, bias 1×out; `bn` absent for a plain Linear (no ReLU either).
  // Errors: InvalidArgument on inconsistent shapes.
  static absl::StatusOr<DenseLayer> Create(const RowMatrixXf& weight, const RowMatrixXf& bias,
                                           const BatchNormParams* bn, double eps);

  int in_channels() const { return static_cast<int>(weight_t_.rows()); }
  int out_channels() const { return static_cast<int>(weight_t_.cols()); }

  // y (R×out) = layer(x (R×in)); y must not alias x. `kernels` null: the process's
  // simd::ActiveKernels() (tests pass each supported copy).
  void Forward(ConstMatrixRef x, MatrixRef y, const simd::KernelTable* kernels = nullptr) const;

 private:
  RowMatrixXf weight_t_;  // in×out
  Eigen::RowVectorXf bias_;
  bool relu_bn_ = false;
  ChannelAffine bn_;
};

// Raw EdgeConv tensors as stored in a weights file (<gcu>.edge.*).
struct EdgeConvParams {
  RowMatrixXf lin0_weight;  // C_out × 2C_in, columns [0, C_in) act on x_i, the rest on x_j − x_i
  Eigen::RowVectorXf lin0_bias;
  BatchNormParams bn0;
  RowMatrixXf lin1_weight;  // C_out × C_out
  Eigen::RowVectorXf lin1_bias;
  BatchNormParams bn1;
};

// EdgeConv(C_in → C_out): out_i = max over edges j→i of
// BN1(ReLU(lin1(BN0(ReLU(lin0([x_i, x_j − x_i])))))). The BNs act per message
// before the max (γ may be negative, so they do not commute with it).
//
// Fast path: lin0 splits into (A − B) x_i + b₀ and B x_j, two per-vertex GEMMs
// gathered per edge; lin1 is one GEMM per block of edges (rows of consecutive
// receivers, so the max reduces each block in cache).
class EdgeConv {
 public:
  // Errors: InvalidArgument on inconsistent shapes.
  static absl::StatusOr<EdgeConv> Create(const EdgeConvParams& params, double eps);

  int in_channels() const { return static_cast<int>(receiver_t_.rows()); }
  int out_channels() const { return static_cast<int>(receiver_t_.cols()); }

  // out (N×C_out) for x (N×C_in) on `graph` (N vertices, every row non-empty,
  // as BuildVertexGraph makes). out must not alias x.
  void Forward(ConstMatrixRef x, const VertexGraph& graph, Workspace* workspace, MatrixRef out,
               const simd::KernelTable* kernels = nullptr) const;

 private:
  RowMatrixXf receiver_t_;  // C_in×C_out, (A − B)ᵀ
  RowMatrixXf sender_t_;    // C_in×C_out, Bᵀ
  Eigen::RowVectorXf bias0_;
  ChannelAffine bn0_;
  RowMatrixXf lin1_t_;  // C_out×C_out
  Eigen::RowVectorXf bias1_;
  ChannelAffine bn1_;
};

// Edges per block of the fast path's second GEMM (a vertex with more incoming
// edges gets a block of its own).
inline constexpr int kEdgeBlockRows = 512;

// REFERENCE EdgeConv: the message MLP literally on [x_i, x_j − x_i] per edge,
// unfolded BN, no split. Slow; defines what EdgeConv::Forward is tested against.
RowMatrixXf EdgeConvReference(const EdgeConvParams& params, double eps, ConstMatrixRef x,
                              const VertexGraph& graph);

}  // namespace rigless
