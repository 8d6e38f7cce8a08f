// Inference-time refinement of predicted part transforms T̂ (docs/network.md,
// last bullet of Losses): a short as-rigid-as-possible style optimisation that
// keeps the edge lengths of the LBS output close to those of the rest mesh
// while staying close to what the decoder predicted.
//
// It runs on a network-sized mesh (the target's proxy, ~1.5k faces) with the
// LBS weights of its vertices; the refined transforms then pose the full mesh
// by the usual LbsTopK. The objective, with v(T) = LbsTopK(rest, W, C, T):
//
//   E(T) = edge_weight · (1/|E|) Σ_e r_e²
//        + prior_weight · Σ_k (|t_k − t̂_k|² + |Log(R_k R̂_kᵀ)|²)
//   r_e  = (|v_i − v_j|² − |v̄_i − v̄_j|²) / L²,   e = (i, j) a mesh edge,
//
// with L² the mean squared rest edge length (so r_e is dimensionless and E
// does not depend on the mesh's resolution). Squared residuals, not the
// training loss's |·| of docs/network.md: they make E smooth at r_e = 0 and the
// problem a least-squares one that Gauss-Newton solves in a few steps.
// Translations are in the frame of `rest` (the normalised frame: units of the
// target's height), rotation deviations in radians.
//
// The variables are each part's translation t_k and a rotation-vector
// increment δ_k composed on the left of its current rotation,
// R_k ← Exp(δ_k) R_k. LBS is linear in the per-part affine maps, so
// ∂v_i/∂t_k = W_ik I and ∂v_i/∂δ_k = −W_ik [R_k (v̄_i − C_k)]×; the gradient
// and the Gauss-Newton matrix (6K×6K) follow in closed form. Each iteration is
// a Levenberg-Marquardt step; a step that does not lower E is rejected (the
// damping grows), so E never increases.
//
// Everything here is thread-compatible: a RefineProblem is immutable after
// Create and may be used from many threads at once.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "core/skinning/articulation.h"

namespace rigless {

struct RefineOptions {
  // Levenberg-Marquardt iterations (accepted or rejected steps), ≥ 0.
  // Default 0: refinement off, the transforms are used as predicted. Each
  // iteration costs one 6K×6K solve and one evaluation of E; a few (2-5)
  // capture most of the decrease.
  int iterations = 0;
  // Weight of the edge term (mean squared relative change of squared edge
  // lengths), ≥ 0. Default 1.
  float edge_weight = 1.0f;
  // Weight of the prior that keeps each part near T̂, ≥ 0 (with translations in
  // target heights and rotations in radians). Default 0.01: on eval/dev with
  // models/default, 3 iterations remove ~75% of the edge error; 1 removes
  // ~33% and moves the vertices less. The edge term alone cannot see a motion
  // that is the same rigid motion for all parts, so with prior_weight 0 that
  // direction is left to the damping.
  float prior_weight = 0.01f;
  // Initial Levenberg-Marquardt damping λ > 0: a step solves
  // (H + λ diag(H)) Δ = −∇E, H the Gauss-Newton matrix. It plays the role of a
  // step size: small λ takes the full Gauss-Newton step, large λ a short
  // gradient-like one. λ is divided by 3 after an accepted step and multiplied
  // by 4 after a rejected one. Default 1e-3.
  float damping = 1e-3f;
  // Influences per vertex (largest first) whose parts get the cross terms
  // between parts in the Gauss-Newton matrix, 1..kMaxInfluences; the others
  // contribute only their own 6×6 diagonal block. E and its gradient always
  // use all influences, so fewer only makes steps less exact (and each step is
  // still checked). An edge costs ~(2·this)² blocks, the bulk of an iteration.
  // Default 8 (all: exact Gauss-Newton). With 4, an iteration costs about a
  // third, but on the default model's diffuse weights 3 iterations then remove
  // less than half as much edge error (measured on eval/dev).
  int hessian_influences = kMaxInfluences;
};

// What one refinement did (for tests, logs and benchmarks).
struct RefineReport {
  double initial_objective = 0;  // E(T̂)
  double final_objective = 0;    // E(result) ≤ initial_objective
  double initial_edge_term = 0;  // (1/|E|) Σ r_e² at T̂ (unweighted)
  double final_edge_term = 0;    // the same at the result
  int iterations = 0;            // steps tried (≤ RefineOptions::iterations)
  int accepted_steps = 0;        // steps that lowered E
};

// The fixed data of one refinement: a rest mesh (its edges and their rest
// lengths), LBS weights of its vertices and the part centres.
class RefineProblem {
 public:
  // rest: N×3 rest vertices (normalised frame); faces: M×3 indices into rest,
  // whose unique undirected edges are the edge term's edges; weights: LBS
  // weights of the N vertices (rows summing to 1, as TopK returns them);
  // centres: K×3 part centres of the same frame.
  // Errors: InvalidArgument when weights has a row count other than N, K
  // differs between weights and centres, a part index is outside [0, K), or
  // a face index is outside [0, N) (names the face).
  static absl::StatusOr<RefineProblem> Create(const Vertices& rest, const Faces& faces,
                                              const SparseWeights& weights,
                                              const PartCentres& centres);

  // E(current) with the prior around `initial` (see the file comment). When
  // `gradient` is non-null it receives ∇E, 6K entries, part k at 6k:
  // [∂E/∂t_k (3), ∂E/∂δ_k (3)] with δ_k the left rotation-vector increment.
  // When `edge_term` is non-null it receives (1/|E|) Σ r_e² (unweighted).
  // Preconditions: both transforms have K parts (Refine checks; this does
  // not), options are valid.
  double Objective(const PartTransforms& current, const PartTransforms& initial,
                   const RefineOptions& options, Eigen::VectorXd* gradient = nullptr,
                   double* edge_term = nullptr) const;

  // Minimises E from T̂ = `initial` by options.iterations Levenberg-Marquardt
  // steps (fewer when a step no longer changes E). Returns the best transforms
  // found; `initial` itself when iterations is 0 or nothing lowers E.
  // Errors: InvalidArgument naming the option out of range (a negative or
  // non-finite weight, damping ≤ 0, negative iterations) or when `initial`
  // does not have K parts.
  absl::StatusOr<PartTransforms> Refine(const PartTransforms& initial, const RefineOptions& options,
                                        RefineReport* report = nullptr) const;

  int num_parts() const { return static_cast<int>(centres_.rows()); }
  int num_edges() const { return static_cast<int>(edges_.size()); }

 private:
  RefineProblem() = default;

  // Edge residuals r_e at the posed vertices, and their mean square.
  double EdgeResiduals(const Vertices& posed, std::vector<double>* residuals) const;
  // Adds `scale` × the Gauss-Newton matrix of the edge term at `current`
  // (posed = its LBS) to the lower triangle of *h, cross blocks from the first
  // `influences` influences of each vertex only.
  void EdgeNormalEquations(const PartTransforms& current, const Vertices& posed, double scale,
                           int influences, Eigen::MatrixXf* h) const;

  Vertices rest_;                              // N×3
  SparseWeights weights_;                      // N×k
  PartCentres centres_;                        // K×3
  std::vector<std::array<int32_t, 2>> edges_;  // unique, i < j
  std::vector<float> rest_squared_;            // |v̄_i − v̄_j|² per edge
  double inverse_scale_ = 1;                   // 1 / L²
};

// RefineProblem::Create(rest, faces, weights, centres) followed by Refine:
// the refined transforms of `initial` (K parts). Errors: those two.
absl::StatusOr<PartTransforms> RefinePartTransforms(const Vertices& rest, const Faces& faces,
                                                    const SparseWeights& weights,
                                                    const PartCentres& centres,
                                                    const PartTransforms& initial,
                                                    const RefineOptions& options,
                                                    RefineReport* report = nullptr);

}  // namespace rigless
