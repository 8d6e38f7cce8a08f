// Per-part rigid fit: the analytic source transform T^s of docs/network.md.
//
// Given a rest mesh, a posed frame of it (same vertex order) and the rest
// mesh's skinning weights W (N×K), part k gets
//   translation t_k = C_k − C̄_k, the change of its soft centre
//     C_k = Σ_i H_ik v_i with H_ik = W_ik / Σ_j W_jk (regularised exactly as
//     ComputePartCentres in articulation.h, so C̄ = ComputePartCentres(rest, W)
//     and an empty part stays at the origin: no translation);
//   rotation R_k = the rotation (det +1, never a reflection) minimising
//     Σ_i ω_ik |(v_i − C_k) − R_k (v̄_i − C̄_k)|²  (Kabsch),
//     ω_ik = 1 if argmax_j W_ij = k else 0 (docs/network.md; ties: lower part index),
//     or ω_ik = W_ik with RigidFitWeighting::kSoft.
// The result plugs into LBS (articulation.h) with centres C̄: part k maps v̄ to
// R_k (v̄ − C̄_k) + C̄_k + t_k.
//
// Degenerate parts get the identity rotation (their translation is still
// fitted): with kArgmax, parts with fewer than RigidFitOptions::min_vertices
// vertices; with either weighting, parts whose weighted cross-covariance has
// σ₂ ≤ degenerate_ratio · σ₁ (all points on one line or at the centre, where
// the rotation is not determined).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "core/skinning/articulation.h"

namespace rigless {

enum class RigidFitWeighting {
  // Unweighted over the vertices whose largest weight is part k (docs/network.md).
  kArgmax,
  // Every vertex weighted by W_ik. Weighting by H_ik instead gives the same
  // rotation: H_ik = W_ik / Σ_j W_jk differs from W_ik by a positive factor
  // per part, which Kabsch is invariant to.
  kSoft,
};

struct RigidFitOptions {
  // Which vertices drive each part's rotation. Default: kArgmax (docs/network.md).
  RigidFitWeighting weighting = RigidFitWeighting::kArgmax;
  // kArgmax only: parts with fewer vertices get the identity rotation.
  // Default 3 (fewer points do not determine a rotation). Must be ≥ 1.
  int min_vertices = 3;
  // Rotation is identity when singular values of the cross-covariance satisfy
  // σ₂ ≤ degenerate_ratio · σ₁. Singular values scale as squared length, so
  // the default 1e-6 catches parts thinner than ~1e-3 of their length.
  double degenerate_ratio = 1e-6;
};

// Below this largest singular value of the cross-covariance (squared units of
// the frame; normalised meshes have height 1) a part is too small to define a
// rotation: float noise would pick one. The same absolute limit as training
// (KABSCH_ABS_EPS in training/rigless_train/articulation.py).
inline constexpr double kKabschMinSingularValue = 1e-12;

// The Kabsch rotation for a cross-covariance M = Σ ω (y − ȳ)(x − x̄)ᵀ (y posed,
// x rest): R = U diag(1, 1, det(U Vᵀ)) Vᵀ from M = U S Vᵀ, so det R = +1; the
// identity when σ₁ ≤ kKabschMinSingularValue or σ₂ ≤ degenerate_ratio · σ₁
// (including M = 0).
Eigen::Matrix3f KabschRotation(const Eigen::Matrix3d& cross_covariance, double degenerate_ratio);

// Reference implementation: straight loops in double over all N×K weights.
// Slow; it defines the result PartRigidFitter::Fit is tested against.
// Errors: InvalidArgument if rest and posed differ in vertex count, W's rows
// differ from it, there are no vertices or parts, or options are invalid.
absl::StatusOr<PartTransforms> FitPartTransformsReference(const Vertices& rest,
                                                          const Vertices& posed,
                                                          const DenseWeights& weights,
                                                          const RigidFitOptions& options = {});

// The per-frame path: everything that depends only on the rest mesh and W
// (rest centres, argmax labels, centred rest vectors, H) is computed once in
// Create; Fit then costs one (K×N)(N×3) product for the posed centres, one
// pass over the vertices and K 3×3 SVDs.
// Immutable after Create: Fit may be called from many threads at once.
class PartRigidFitter {
 public:
  // Errors: as FitPartTransformsReference (shape and options checks).
  static absl::StatusOr<PartRigidFitter> Create(const Vertices& rest, const DenseWeights& weights,
                                                const RigidFitOptions& options = {});

  // T^s for one posed frame of the rest mesh (N×3, same vertex order and
  // frame/units as the rest mesh). Equal to FitPartTransformsReference to
  // float rounding. Errors: InvalidArgument if posed has a different vertex count.
  absl::StatusOr<PartTransforms> Fit(const Vertices& posed) const;

  int num_vertices() const { return static_cast<int>(centre_weights_.rows()); }
  int num_parts() const { return static_cast<int>(rest_centres_.rows()); }
  // C̄ (K×3), equal to ComputePartCentres(rest, W) to float rounding.
  const PartCentres& rest_centres() const { return rest_centres_; }

 private:
  PartRigidFitter() = default;
  // Soft centres of `vertices` (N×3) under W: Σ_i W_ik v_i / (Σ_i W_ik + ε).
  PartCentres CentresOf(const Vertices& vertices) const;

  RigidFitOptions options_;
  DenseWeights centre_weights_;  // N×K, W_ik / (Σ_j W_jk + ε)
  Eigen::VectorXf mass_ratio_;   // K, M_k / (M_k + ε) with M_k = Σ_i W_ik
  PartCentres rest_centres_;     // K×3, C̄
  // kArgmax: vertices sorted by part (CSR), with their rest vectors v̄_i − C̄_k.
  std::vector<int32_t> part_offsets_;  // K+1
  std::vector<int32_t> part_vertices_;
  Vertices part_rest_vectors_;  // one row per entry of part_vertices_
  // kSoft: the rest vertices (N×3) and W itself (N×K).
  Vertices rest_;
  DenseWeights weights_;
};

}  // namespace rigless
