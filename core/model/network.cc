#include "core/model/network.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/model/tensor_names.h"
#include "core/simd/simd_kernels.h"

namespace rigless {
namespace {

absl::StatusOr<Eigen::RowVectorXf> Vector(const ModelWeights& w, const std::string& name) {
  RIGLESS_ASSIGN_OR_RETURN(RowMatrixXf m, w.Tensor(name));
  return Eigen::RowVectorXf(Eigen::Map<const Eigen::RowVectorXf>(m.data(), m.size()));
}

absl::StatusOr<BatchNormParams> LoadBatchNorm(const ModelWeights& w, const std::string& prefix) {
  BatchNormParams bn;
  RIGLESS_ASSIGN_OR_RETURN(bn.weight, Vector(w, absl::StrCat(prefix, ".weight")));
  RIGLESS_ASSIGN_OR_RETURN(bn.bias, Vector(w, absl::StrCat(prefix, ".bias")));
  RIGLESS_ASSIGN_OR_RETURN(bn.running_mean, Vector(w, absl::StrCat(prefix, ".running_mean")));
  RIGLESS_ASSIGN_OR_RETURN(bn.running_var, Vector(w, absl::StrCat(prefix, ".running_var")));
  return bn;
}

// <prefix>.lin<layer> (+ <prefix>.bn<layer> when with_bn).
absl::StatusOr<DenseLayer> LoadDense(const ModelWeights& w, const std::string& prefix, int layer,
                                     bool with_bn) {
  RIGLESS_ASSIGN_OR_RETURN(RowMatrixXf weight,
                           w.Tensor(absl::StrCat(prefix, ".lin", layer, ".weight")));
  RIGLESS_ASSIGN_OR_RETURN(RowMatrixXf bias,
                           w.Tensor(absl::StrCat(prefix, ".lin", layer, ".bias")));
  if (!with_bn) return DenseLayer::Create(weight, bias, nullptr, w.config.bn_eps);
  RIGLESS_ASSIGN_OR_RETURN(BatchNormParams bn,
                           LoadBatchNorm(w, absl::StrCat(prefix, ".bn", layer)));
  return DenseLayer::Create(weight, bias, &bn, w.config.bn_eps);
}

absl::StatusOr<DenseLayer> LoadLinear(const ModelWeights& w, const std::string& prefix) {
  RIGLESS_ASSIGN_OR_RETURN(RowMatrixXf weight, w.Tensor(absl::StrCat(prefix, ".weight")));
  RIGLESS_ASSIGN_OR_RETURN(RowMatrixXf bias, w.Tensor(absl::StrCat(prefix, ".bias")));
  return DenseLayer::Create(weight, bias, nullptr, w.config.bn_eps);
}

absl::StatusOr<EdgeConvParams> LoadEdgeConvParams(const ModelWeights& w, const std::string& edge) {
  EdgeConvParams p;
  RIGLESS_ASSIGN_OR_RETURN(p.lin0_weight, w.Tensor(absl::StrCat(edge, ".lin0.weight")));
  RIGLESS_ASSIGN_OR_RETURN(p.lin0_bias, Vector(w, absl::StrCat(edge, ".lin0.bias")));
  RIGLESS_ASSIGN_OR_RETURN(p.bn0, LoadBatchNorm(w, absl::StrCat(edge, ".bn0")));
  RIGLESS_ASSIGN_OR_RETURN(p.lin1_weight, w.Tensor(absl::StrCat(edge, ".lin1.weight")));
  RIGLESS_ASSIGN_OR_RETURN(p.lin1_bias, Vector(w, absl::StrCat(edge, ".lin1.bias")));
  RIGLESS_ASSIGN_OR_RETURN(p.bn1, LoadBatchNorm(w, absl::StrCat(edge, ".bn1")));
  return p;
}

// Hamilton product a ⊗ b (w, x, y, z): rotate by b, then by a.
Eigen::Vector4f QuaternionMultiply(const Eigen::Vector4f& a, const Eigen::Vector4f& b) {
  return {a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
          a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
          a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
          a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]};
}

Eigen::Vector4f NormaliseQuaternion(const Eigen::Vector4f& q) {
  return q / std::max(q.norm(), 1e-12f);
}

}  // namespace

absl::StatusOr<PoseTransferNetwork> PoseTransferNetwork::Create(const ModelWeights& w) {
  PoseTransferNetwork net;
  net.config_ = w.config;
  const ModelConfig& c = w.config;
  for (auto [prefix, trunk] : {std::pair{kPredictorTrunk, &net.predictor_trunk_},
                               std::pair{kEncoderTrunk, &net.encoder_trunk_}}) {
    for (int g = 0; g < static_cast<int>(c.trunk_widths.size()); ++g) {
      const std::string gcu = GcuPrefix(prefix, g);
      RIGLESS_ASSIGN_OR_RETURN(EdgeConvParams params,
                               LoadEdgeConvParams(w, absl::StrCat(gcu, ".edge")));
      RIGLESS_ASSIGN_OR_RETURN(EdgeConv edge, EdgeConv::Create(params, c.bn_eps));
      RIGLESS_ASSIGN_OR_RETURN(DenseLayer mlp, LoadDense(w, absl::StrCat(gcu, ".mlp"), 0, true));
      trunk->push_back({std::move(edge), std::move(mlp)});
    }
  }
  if (c.predictor_global_width > 0) {
    RIGLESS_ASSIGN_OR_RETURN(net.predictor_global_, LoadDense(w, "predictor.global_mlp", 0, true));
  }
  RIGLESS_ASSIGN_OR_RETURN(net.predictor_mlp0_, LoadDense(w, "predictor.mlp0", 0, true));
  for (int l = 0; l < 2; ++l) {
    RIGLESS_ASSIGN_OR_RETURN(DenseLayer layer, LoadDense(w, "predictor.mlp1", l, true));
    net.predictor_mlp1_.push_back(std::move(layer));
  }
  RIGLESS_ASSIGN_OR_RETURN(net.predictor_out_, LoadLinear(w, "predictor.out"));
  RIGLESS_ASSIGN_OR_RETURN(net.encoder_local_, LoadDense(w, "encoder.local_mlp", 0, true));
  RIGLESS_ASSIGN_OR_RETURN(net.encoder_global_, LoadDense(w, "encoder.global_mlp", 0, true));
  RIGLESS_ASSIGN_OR_RETURN(net.encoder_part_, LoadDense(w, "encoder.part", 0, true));
  for (int l = 0; l <= static_cast<int>(c.decoder_widths.size()); ++l) {
    RIGLESS_ASSIGN_OR_RETURN(DenseLayer layer, LoadLinear(w, absl::StrCat("decoder.lin", l)));
    net.decoder_.push_back(std::move(layer));
  }
  return net;
}

absl::StatusOr<PoseTransferNetwork> PoseTransferNetwork::Load(const std::filesystem::path& path) {
  RIGLESS_ASSIGN_OR_RETURN(ModelWeights weights, LoadWeights(path));
  return Create(weights);
}

absl::Status PoseTransferNetwork::CheckMesh(const VertexFeatureMatrix& features,
                                            const VertexGraph& graph) const {
  const int n = static_cast<int>(features.rows());
  if (n == 0) return absl::InvalidArgumentError("network input has no vertices");
  if (graph.num_vertices() != n) {
    return absl::InvalidArgumentError(absl::StrCat("features have ", n, " rows but the graph has ",
                                                   graph.num_vertices(), " vertices"));
  }
  if (graph.row_offsets[0] != 0 || graph.row_offsets[n] != graph.num_edges()) {
    return absl::InvalidArgumentError("graph row offsets do not span its edges");
  }
  for (int i = 0; i < n; ++i) {
    if (graph.row_offsets[i + 1] <= graph.row_offsets[i]) {
      return absl::InvalidArgumentError(absl::StrCat(
          "graph vertex ", i, " has no incoming edge (BuildVertexGraph adds self-loops)"));
    }
  }
  for (int e = 0; e < graph.num_edges(); ++e) {
    if (graph.neighbours[e] < 0 || graph.neighbours[e] >= n) {
      return absl::InvalidArgumentError(absl::StrCat("graph edge ", e, " has neighbour ",
                                                     graph.neighbours[e], " outside [0, ", n, ")"));
    }
  }
  return absl::OkStatus();
}

Eigen::Map<RowMatrixXf> PoseTransferNetwork::RunTrunk(const Trunk& trunk,
                                                      const VertexFeatureMatrix& features,
                                                      const VertexGraph& graph,
                                                      Workspace* ws) const {
  const int n = static_cast<int>(features.rows());
  Eigen::Map<RowMatrixXf> out = ws->Matrix(WorkspaceSlot::kTrunkOut, n, config_.trunk_out());
  int column = 0;
  for (size_t g = 0; g < trunk.size(); ++g) {
    const Gcu& gcu = trunk[g];
    const int width = gcu.edge.out_channels();
    Eigen::Map<RowMatrixXf> edge_out = ws->Matrix(WorkspaceSlot::kGcuEdgeOut, n, width);
    if (g == 0) {
      gcu.edge.Forward(features, graph, ws, edge_out);
    } else {
      const int in = gcu.edge.in_channels();
      gcu.edge.Forward(out.middleCols(column - in, in), graph, ws, edge_out);
    }
    gcu.mlp.Forward(edge_out, out.middleCols(column, width));
    column += width;
  }
  return out;
}

absl::StatusOr<RowMatrixXf> PoseTransferNetwork::PredictorTrunk(const VertexFeatureMatrix& features,
                                                                const VertexGraph& graph,
                                                                Workspace* workspace) const {
  RIGLESS_RETURN_IF_ERROR(CheckMesh(features, graph));
  Workspace local;
  return RowMatrixXf(RunTrunk(predictor_trunk_, features, graph, workspace ? workspace : &local));
}

absl::StatusOr<RowMatrixXf> PoseTransferNetwork::EncoderTrunk(const VertexFeatureMatrix& features,
                                                              const VertexGraph& graph,
                                                              Workspace* workspace) const {
  RIGLESS_RETURN_IF_ERROR(CheckMesh(features, graph));
  Workspace local;
  return RowMatrixXf(RunTrunk(encoder_trunk_, features, graph, workspace ? workspace : &local));
}

absl::StatusOr<DenseWeights> PoseTransferNetwork::PredictSkinning(
    const VertexFeatureMatrix& features, const VertexGraph& graph, Workspace* workspace) const {
  RIGLESS_RETURN_IF_ERROR(CheckMesh(features, graph));
  Workspace local;
  Workspace* ws = workspace ? workspace : &local;
  const int n = static_cast<int>(features.rows());
  const auto trunk = RunTrunk(predictor_trunk_, features, graph, ws);
  auto a = ws->Matrix(WorkspaceSlot::kHeadA, n, predictor_mlp0_.out_channels());
  const int g = config_.predictor_global_width;
  if (g > 0) {
    // The head sees [F, broadcast global code of max over vertices of F] (ModelConfig).
    RowMatrixXf global(1, g);
    predictor_global_.Forward(RowMatrixXf(trunk.colwise().maxCoeff()), global);
    RowMatrixXf with_global(n, trunk.cols() + g);
    with_global.leftCols(trunk.cols()) = trunk;
    with_global.rightCols(g) = global.replicate(n, 1);
    predictor_mlp0_.Forward(with_global, a);
  } else {
    predictor_mlp0_.Forward(trunk, a);
  }
  auto b = ws->Matrix(WorkspaceSlot::kHeadB, n, predictor_mlp1_[0].out_channels());
  predictor_mlp1_[0].Forward(a, b);
  // A new view of slot A (assigning to `a` would copy, not rebind).
  auto c = ws->Matrix(WorkspaceSlot::kHeadA, n, predictor_mlp1_[1].out_channels());
  predictor_mlp1_[1].Forward(b, c);
  DenseWeights w(n, num_parts());
  predictor_out_.Forward(c, w);
  for (int i = 0; i < n; ++i) {
    auto row = w.row(i).array();
    row = (row - row.maxCoeff()).exp();
    row /= row.sum();
  }
  // Diffusion over the graph (ModelConfig::weight_smoothing_steps; diffuse_weights in
  // training/rigless_train/articulation.py): each row becomes the mean of the rows of its
  // incoming edges, self-loop included, so part borders blend.
  DenseWeights next(n, num_parts());
  for (int step = 0; step < config_.weight_smoothing_steps; ++step) {
    for (int i = 0; i < n; ++i) {
      const std::span<const int32_t> nbrs = graph.Neighbours(i);
      next.row(i).setZero();
      for (int32_t j : nbrs) next.row(i) += w.row(j);
      next.row(i) /= static_cast<float>(nbrs.size());
    }
    w.swap(next);
  }
  return w;
}

DenseWeights PoseTransferNetwork::PartPoolingWeights(const DenseWeights& weights) const {
  const Eigen::RowVectorXd sums = weights.cast<double>().colwise().sum();
  DenseWeights h = weights;
  for (Eigen::Index k = 0; k < h.cols(); ++k) {
    // float like PyTorch: the sum is rounded to float before ε is added.
    h.col(k) /= static_cast<float>(sums[k]) + static_cast<float>(config_.part_weight_eps);
  }
  return h;
}

absl::StatusOr<PartCodes> PoseTransferNetwork::Encode(const VertexFeatureMatrix& features,
                                                      const VertexGraph& graph,
                                                      const DenseWeights& pooling,
                                                      Workspace* workspace) const {
  RIGLESS_RETURN_IF_ERROR(CheckMesh(features, graph));
  const int n = static_cast<int>(features.rows());
  if (pooling.rows() != n || pooling.cols() != num_parts()) {
    return absl::InvalidArgumentError(absl::StrCat("part pooling weights are ", pooling.rows(), "×",
                                                   pooling.cols(), ", expected ", n, "×",
                                                   num_parts(), " (vertices × parts)"));
  }
  Workspace local;
  Workspace* ws = workspace ? workspace : &local;
  const auto trunk = RunTrunk(encoder_trunk_, features, graph, ws);
  const int l = config_.encoder_local_width;
  const int g = config_.encoder_global_width;
  RowMatrixXf global_in = trunk.colwise().maxCoeff();
  RowMatrixXf global(1, g);
  encoder_global_.Forward(global_in, global);
  auto local_codes = ws->Matrix(WorkspaceSlot::kHeadA, n, l);
  encoder_local_.Forward(trunk, local_codes);
  // Z0 = Hᵀ [local, 1 gᵀ] = [Hᵀ local, (Hᵀ 1) g]: the broadcast global code
  // never needs its N×G copy.
  RowMatrixXf pooled(num_parts(), l + g);
  simd::ActiveKernels().transposed_product(
      {pooling.data(), n, num_parts(), static_cast<int>(pooling.outerStride())},
      {local_codes.data(), n, l, l}, {pooled.data(), num_parts(), l, l + g});
  const Eigen::VectorXf mass = pooling.colwise().sum().transpose();
  pooled.rightCols(g).noalias() = mass * global;
  PartCodes z(num_parts(), config_.part_code_width);
  encoder_part_.Forward(pooled, z);
  return z;
}

absl::StatusOr<DecoderOutput> PoseTransferNetwork::Decode(
    const PartCodes& source_code_delta, const PartCodes& target_rest_codes,
    const PartTransformVectors& source_transforms) const {
  const int k = num_parts();
  const int p = config_.part_code_width;
  if (source_code_delta.rows() != k || source_code_delta.cols() != p ||
      target_rest_codes.rows() != k || target_rest_codes.cols() != p ||
      source_transforms.rows() != k) {
    return absl::InvalidArgumentError(absl::StrCat(
        "decoder inputs are ", source_code_delta.rows(), "×", source_code_delta.cols(), ", ",
        target_rest_codes.rows(), "×", target_rest_codes.cols(), " and ", source_transforms.rows(),
        "×7; expected ", k, "×", p, ", ", k, "×", p, " and ", k, "×7"));
  }
  RowMatrixXf x(k, config_.decoder_in());
  x << source_code_delta, target_rest_codes, source_transforms;
  for (size_t l = 0; l < decoder_.size(); ++l) {
    RowMatrixXf y(k, decoder_[l].out_channels());
    decoder_[l].Forward(x, y);
    if (l + 1 < decoder_.size()) y = y.cwiseMax(0.0f);
    x = std::move(y);
  }
  DecoderOutput out;
  out.raw = x;
  out.transforms.resize(k, 7);
  for (int part = 0; part < k; ++part) {
    const Eigen::Vector4f delta_q = out.raw.row(part).tail<4>().transpose();
    if (config_.decoder_residual) {
      const Eigen::Vector4f qs = source_transforms.row(part).tail<4>().transpose();
      const Eigen::Vector4f dq = NormaliseQuaternion(Eigen::Vector4f(1, 0, 0, 0) + delta_q);
      out.transforms.row(part).head<3>() =
          source_transforms.row(part).head<3>() + out.raw.row(part).head<3>();
      out.transforms.row(part).tail<4>() = NormaliseQuaternion(QuaternionMultiply(dq, qs));
    } else {
      out.transforms.row(part).head<3>() = out.raw.row(part).head<3>();
      out.transforms.row(part).tail<4>() = NormaliseQuaternion(delta_q);
    }
  }
  return out;
}

}  // namespace rigless
