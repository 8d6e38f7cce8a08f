#include "core/model/layers.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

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

void DenseLayer::Forward(ConstMatrixRef x, MatrixRef y) const {
  y.noalias() = x * weight_t_;
  for (Eigen::Index r = 0; r < y.rows(); ++r) {
    if (relu_bn_) {
      y.row(r).array() =
          (y.row(r).array() + bias_.array()).max(0.0f) * bn_.scale.array() + bn_.shift.array();
    } else {
      y.row(r) += bias_;
    }
  }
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

void EdgeConv::Forward(ConstMatrixRef x, const VertexGraph& graph, Workspace* ws,
                       MatrixRef out) const {
  const int n = static_cast<int>(x.rows());
  const int c = out_channels();
  Eigen::Map<RowMatrixXf> receiver = ws->Matrix(WorkspaceSlot::kEdgeReceiver, n, c);
  Eigen::Map<RowMatrixXf> sender = ws->Matrix(WorkspaceSlot::kEdgeSender, n, c);
  receiver.noalias() = x * receiver_t_;
  receiver.rowwise() += bias0_;
  sender.noalias() = x * sender_t_;
  const int32_t* offsets = graph.row_offsets.data();
  const int32_t* neighbours = graph.neighbours.data();
  const auto s0 = bn0_.scale.array();
  const auto t0 = bn0_.shift.array();
  const auto s1 = bn1_.scale.array();
  const auto t1 = bn1_.shift.array();
  int v0 = 0;
  while (v0 < n) {
    // Consecutive receivers whose edges fit one block (at least one receiver).
    int v1 = v0 + 1;
    while (v1 < n && offsets[v1 + 1] - offsets[v0] <= kEdgeBlockRows) ++v1;
    const int e0 = offsets[v0];
    const int rows = offsets[v1] - e0;
    Eigen::Map<RowMatrixXf> hidden = ws->Matrix(WorkspaceSlot::kEdgeHidden, rows, c);
    for (int i = v0; i < v1; ++i) {
      const auto ri = receiver.row(i).array();
      for (int e = offsets[i]; e < offsets[i + 1]; ++e) {
        hidden.row(e - e0).array() = (ri + sender.row(neighbours[e]).array()).max(0.0f) * s0 + t0;
      }
    }
    Eigen::Map<RowMatrixXf> messages = ws->Matrix(WorkspaceSlot::kEdgeMessages, rows, c);
    messages.noalias() = hidden * lin1_t_;
    for (int i = v0; i < v1; ++i) {
      auto o = out.row(i).array();
      for (int e = offsets[i]; e < offsets[i + 1]; ++e) {
        const auto m = (messages.row(e - e0).array() + bias1_.array()).max(0.0f) * s1 + t1;
        if (e == offsets[i]) {
          o = m;
        } else {
          o = o.max(m);
        }
      }
    }
    v0 = v1;
  }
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
