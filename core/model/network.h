// The pose-transfer network in its inference form (docs/network.md, forward
// order: docs/weights-format.md §Inference): skinning predictor g_s, mesh
// encoder g_e and decoder g_d, float32 on the CPU with Eigen.
//
// Loaded once (BatchNorm folded into per-channel affines at load), immutable
// afterwards: every method is const and may be called from any number of
// threads at once, each with its own Workspace (or none: then a local one is
// allocated per call).
//
// Inputs are in the normalised frame of the mesh's rest pose
// (core/preprocess/normalize.h); features are core/preprocess/features.h's
// N×6 [position, unit normal]; graphs are core/preprocess/graph.h's one-ring
// CSR with self-loops.
#pragma once

#include <filesystem>
#include <vector>

#include "absl/status/statusor.h"
#include "core/model/layers.h"
#include "core/model/model_config.h"
#include "core/model/weights.h"
#include "core/model/workspace.h"
#include "core/preprocess/features.h"
#include "core/preprocess/graph.h"
#include "core/skinning/articulation.h"

namespace rigless {

// K×P part codes Z (rows are parts).
using PartCodes = RowMatrixXf;

struct DecoderOutput {
  PartTransformVectors raw;  // K×7 decoder output u = [δt, δq] (or [t, q] if not residual)
  PartTransformVectors transforms;  // K×7 T̂ = [t̂, q̂ wxyz], unit q̂
};

class PoseTransferNetwork {
 public:
  // Folds validated weights into the inference form. Errors: InvalidArgument
  // on inconsistent shapes (cannot happen for ValidateWeights' output).
  static absl::StatusOr<PoseTransferNetwork> Create(const ModelWeights& weights);
  // LoadWeights (weights.h, same errors) then Create.
  static absl::StatusOr<PoseTransferNetwork> Load(const std::filesystem::path& path);

  const ModelConfig& config() const { return config_; }
  int num_parts() const { return config_.num_parts; }

  // Trunk outputs F (N×T, T = config().trunk_out()), [h0, h1, h2] concatenated.
  // Exposed for parity tests and profiling.
  // Errors (all methods taking a mesh): InvalidArgument if features and graph
  // disagree on N, N = 0, or the graph is malformed (a row without edges, a
  // neighbour outside [0, N)).
  absl::StatusOr<RowMatrixXf> PredictorTrunk(const VertexFeatureMatrix& features,
                                             const VertexGraph& graph,
                                             Workspace* workspace = nullptr) const;
  absl::StatusOr<RowMatrixXf> EncoderTrunk(const VertexFeatureMatrix& features,
                                           const VertexGraph& graph,
                                           Workspace* workspace = nullptr) const;

  // Skinning weights W (N×K, rows on the simplex) of a REST mesh.
  absl::StatusOr<DenseWeights> PredictSkinning(const VertexFeatureMatrix& features,
                                               const VertexGraph& graph,
                                               Workspace* workspace = nullptr) const;

  // Column-normalised weights H_ik = W_ik / (Σ_j W_jk + part_weight_eps) (N×K),
  // the part pooling of the encoder.
  DenseWeights PartPoolingWeights(const DenseWeights& weights) const;

  // Part codes Z (K×P) of a mesh pooled with `pooling` (N×K, PartPoolingWeights
  // of the mesh's REST skinning; a posed frame uses its rest mesh's H).
  // Errors: as above, and InvalidArgument if pooling is not N×K.
  absl::StatusOr<PartCodes> Encode(const VertexFeatureMatrix& features, const VertexGraph& graph,
                                   const DenseWeights& pooling,
                                   Workspace* workspace = nullptr) const;

  // Decoder per part on [Zˢ − Z̄ˢ, Z̄ᵗ, Tˢ] (each K rows), composing the residual
  // when config().decoder_residual: t̂ = tˢ + δt,
  // q̂ = normalise(normalise((1,0,0,0) + δq) ⊗ qˢ).
  // Errors: InvalidArgument if the inputs are not K×P, K×P, K×7.
  absl::StatusOr<DecoderOutput> Decode(const PartCodes& source_code_delta,
                                       const PartCodes& target_rest_codes,
                                       const PartTransformVectors& source_transforms) const;

 private:
  struct Gcu {
    EdgeConv edge;
    DenseLayer mlp;
  };
  using Trunk = std::vector<Gcu>;

  PoseTransferNetwork() = default;
  absl::Status CheckMesh(const VertexFeatureMatrix& features, const VertexGraph& graph) const;
  // F into the workspace's kTrunkOut slot.
  Eigen::Map<RowMatrixXf> RunTrunk(const Trunk& trunk, const VertexFeatureMatrix& features,
                                   const VertexGraph& graph, Workspace* workspace) const;

  ModelConfig config_;
  Trunk predictor_trunk_;
  DenseLayer predictor_global_;  // only when config().predictor_global_width > 0
  DenseLayer predictor_mlp0_;
  std::vector<DenseLayer> predictor_mlp1_;  // 2 layers
  DenseLayer predictor_out_;
  Trunk encoder_trunk_;
  DenseLayer encoder_local_;
  DenseLayer encoder_global_;
  DenseLayer encoder_part_;
  std::vector<DenseLayer> decoder_;  // ReLU between layers, none after the last
};

}  // namespace rigless
