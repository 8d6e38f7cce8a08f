#include "core/model/layers.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/simd/simd_kernels.h"

namespace rigless {
namespace {

absl::Status CheckBatchNorm(const BatchNormParams& bn, Eigen::Index channels) {
  for (const Eigen::RowVectorXf* v : {&bn.weight, &bn.bias, &bn.running_mean, &bn.running_var}) {
    if (v->size() != channels) {
      return absl::InvalidArgumentError(
          absl::StrCat("BatchNorm has ", v->size(), " channels, layer has ", channels));
    }
  }
  return absl::OkStatus();
}

}  // namespace

ChannelAffine ChannelAffine::FoldBatchNorm(const BatchNormParams& bn, double eps) {
  const Eigen::Index c = bn.weight.size();
  ChannelAffine a;
  a.scale.resize(c);
  a.shift.resize(c);
  for (Eigen::Index k = 0; k < c; ++k) {
    const double scale = double{bn.weight[k]} / std::sqrt(double{bn.running_var[k]} + eps);
    a.scale[k] = static_cast<float>(scale);
    a.shift[k] = static_cast<float>(double{bn.bias[k]} - double{bn.running_mean[k]} * scale);
  }
  return a;
}

absl::StatusOr<DenseLayer> DenseLayer::Create(const RowMatrixXf& weight, const RowMatrixXf& bias,
                                              const BatchNormParams* bn, double eps) {
  if (bias.size() != weight.rows()) {
    return absl::InvalidArgumentError(absl::StrCat("Linear weight is ", weight.rows(), "×",
                                                   weight.cols(), " but bias has ", bias.size()));
  }
  DenseLayer layer;
  layer.weight_t_ = weight.transpose();
  layer.bias_ = Eigen::Map<const Eigen::RowVectorXf>(bias.data(), bias.size());
  if (bn != nullptr) {
    if (absl::Status s = CheckBatchNorm(*bn, weight.rows()); !s.ok()) return s;
    layer.relu_bn_ = true;
    layer.bn_ = ChannelAffine::FoldBatchNorm(*bn, eps);
  }
  return layer;
}

namespace {

simd::ConstMatrixView ConstView(ConstMatrixRef m) {
  return {m.data(), static_cast<int>(m.rows()), static_cast<int>(m.cols()),
          static_cast<int>(m.outerStride())};
}
simd::MatrixView View(MatrixRef m) {
  return {m.data(), static_cast<int>(m.rows()), static_cast<int>(m.cols()),
          static_cast<int>(m.outerStride())};
}

}  // namespace

void DenseLayer::Forward(ConstMatrixRef x, MatrixRef y, const simd::KernelTable* kernels) const {
  (kernels ? *kernels : simd::ActiveKernels())
      .dense({ConstView(x), weight_t_.data(), bias_.data(), relu_bn_ ? bn_.scale.data() : nullptr,
              relu_bn_ ? bn_.shift.data() : nullptr, View(y)});
}

absl::StatusOr<EdgeConv> EdgeConv::Create(const EdgeConvParams& p, double eps) {
  const Eigen::Index c_out = p.lin0_weight.rows();
  if (p.lin0_weight.cols() % 2 != 0 || p.lin0_bias.size() != c_out ||
      p.lin1_weight.rows() != c_out || p.lin1_weight.cols() != c_out ||
      p.lin1_bias.size() != c_out) {
    return absl::InvalidArgumentError(absl::StrCat(
        "EdgeConv shapes are inconsistent: lin0 ", p.lin0_weight.rows(), "×", p.lin0_weight.cols(),
        ", lin1 ", p.lin1_weight.rows(), "×", p.lin1_weight.cols()));
  }
  if (absl::Status s = CheckBatchNorm(p.bn0, c_out); !s.ok()) return s;
  if (absl::Status s = CheckBatchNorm(p.bn1, c_out); !s.ok()) return s;
  const Eigen::Index c_in = p.lin0_weight.cols() / 2;
  const auto a = p.lin0_weight.leftCols(c_in);
  const auto b = p.lin0_weight.rightCols(c_in);
  EdgeConv e;
  e.receiver_t_ = (a - b).transpose();
  e.sender_t_ = b.transpose();
  e.bias0_ = p.lin0_bias;
  e.bn0_ = ChannelAffine::FoldBatchNorm(p.bn0, eps);
  e.lin1_t_ = p.lin1_weight.transpose();
  e.bias1_ = p.lin1_bias;
  e.bn1_ = ChannelAffine::FoldBatchNorm(p.bn1, eps);
  return e;
}

void EdgeConv::Forward(ConstMatrixRef x, const VertexGraph& graph, Workspace* ws, MatrixRef out,
                       const simd::KernelTable* kernels) const {
  const int n = static_cast<int>(x.rows());
  const int c = out_channels();
  const int32_t* offsets = graph.row_offsets.data();
  int block_rows = kEdgeBlockRows;
  for (int i = 0; i < n; ++i) block_rows = std::max(block_rows, offsets[i + 1] - offsets[i]);
  simd::EdgeConvArgs args{ConstView(x),
                          receiver_t_.data(),
                          sender_t_.data(),
                          bias0_.data(),
                          bn0_.scale.data(),
                          bn0_.shift.data(),
                          lin1_t_.data(),
                          bias1_.data(),
                          bn1_.scale.data(),
                          bn1_.shift.data(),
                          c,
                          offsets,
                          graph.neighbours.data(),
                          block_rows,
                          ws->Matrix(WorkspaceSlot::kEdgeReceiver, n, c).data(),
                          ws->Matrix(WorkspaceSlot::kEdgeSender, n, c).data(),
                          ws->Matrix(WorkspaceSlot::kEdgeHidden, block_rows, c).data(),
                          ws->Matrix(WorkspaceSlot::kEdgeMessages, block_rows, c).data(),
                          View(out)};
  (kernels ? *kernels : simd::ActiveKernels()).edge_conv(args);
}

RowMatrixXf EdgeConvReference(const EdgeConvParams& p, double eps, ConstMatrixRef x,
                              const VertexGraph& graph) {
  const int n = static_cast<int>(x.rows());
  const Eigen::Index c_in = x.cols();
  const Eigen::Index c_out = p.lin0_weight.rows();
  const auto bn = [eps](const BatchNormParams& b, Eigen::RowVectorXf v) {
    for (Eigen::Index k = 0; k < v.size(); ++k) {
      v[k] = static_cast<float>((v[k] - b.running_mean[k]) /
                                    std::sqrt(double{b.running_var[k]} + eps) * b.weight[k] +
                                b.bias[k]);
    }
    return v;
  };
  RowMatrixXf out(n, c_out);
  Eigen::RowVectorXf input(2 * c_in);
  for (int i = 0; i < n; ++i) {
    for (int e = graph.row_offsets[i]; e < graph.row_offsets[i + 1]; ++e) {
      const int j = graph.neighbours[e];
      input << x.row(i), x.row(j) - x.row(i);
      Eigen::RowVectorXf h = input * p.lin0_weight.transpose() + p.lin0_bias;
      h = bn(p.bn0, h.cwiseMax(0.0f));
      Eigen::RowVectorXf m = h * p.lin1_weight.transpose() + p.lin1_bias;
      m = bn(p.bn1, m.cwiseMax(0.0f));
      out.row(i) = e == graph.row_offsets[i] ? m : Eigen::RowVectorXf(out.row(i).cwiseMax(m));
    }
  }
  return out;
}

}  // namespace rigless
