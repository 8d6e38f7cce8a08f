// The articulation model of docs/network.md: K deformation parts, skinning
// weights W (N×K), part centres C (K×3) and per-part transforms (R_k, t_k):
//
//   v_i = Σ_k W_ik ( R_k (v̄_i − C_k) + C_k + t_k )
//
// v̄ are rest-pose vertices. All coordinates are in one frame (the normalised
// frame of core/preprocess/normalize.h, or the asset's units when C and t are
// expressed in them); nothing here depends on the unit.
//
// Everything here is a pure function of its arguments (no globals, no caches):
// safe to call from any number of threads at once.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/base/matrix.h"
#include "core/geometry/mesh.h"

namespace rigless {

// The weight added to every part's mass in part centres and part pooling. The
// same ε as the network's H = W / (Σ W + ε) (ModelConfig::part_weight_eps, and
// part_weights() in training/rigless_train/articulation.py): the trained
// decoder sees Tˢ of nearly empty parts computed this way, so serving must too.
inline constexpr float kPartWeightEpsilon = 1e-8f;

// Part centres C_k = Σ_i W_ik v̄_i / (Σ_i W_ik + ε) = (Hᵀ v̄)_k, ε = kPartWeightEpsilon.
// An empty part (Σ_i W_ik == 0) sits at the origin of the frame (for a
// normalised mesh, its bounding-box centre); a part of mass M is scaled towards
// the origin by M/(M+ε), continuously as it empties. Accumulates in double.
// Errors: InvalidArgument if there are no vertices or W's rows differ from the
// vertex count.
absl::StatusOr<PartCentres> ComputePartCentres(const Vertices& rest, const DenseWeights& weights);

// K rigid part transforms. Part k maps a rest point p to R_k (p − C_k) + C_k + t_k:
// rotation about its rest centre, then translation of the centre.
struct PartTransforms {
  std::vector<Eigen::Matrix3f> rotations;     // K rotation matrices (orthonormal, det +1)
  std::vector<Eigen::Vector3f> translations;  // K translations of the part centres

  int num_parts() const { return static_cast<int>(rotations.size()); }
  // K identity transforms (the rest pose).
  static PartTransforms Identity(int num_parts);
};

// Encodes as K×7 [t, q_wxyz] with q a unit quaternion in canonical form (w ≥ 0;
// rotation.h's CanonicalQuaternion).
PartTransformVectors EncodePartTransforms(const PartTransforms& transforms);

// Decodes K×7 [t, q_wxyz]; each q is normalised (QuaternionToMatrix; a zero q is
// the identity rotation). Errors: InvalidArgument naming the first part with a
// non-finite value.
absl::StatusOr<PartTransforms> DecodePartTransforms(const PartTransformVectors& vectors);

// Reference LBS: the formula above with straight loops over all N×K weights,
// accumulated in double. Slow (O(NK)); it defines the result that LbsTopK is
// tested against. Weights are used as given (not renormalised).
// Errors: InvalidArgument if W is not N×K with K = centres.rows() =
// transforms.num_parts().
absl::StatusOr<Vertices> LbsReference(const Vertices& rest, const DenseWeights& weights,
                                      const PartCentres& centres, const PartTransforms& transforms);

// Which parts a mesh has: part k is present when at least `min_vertices` rows of W
// have their largest weight in column k (ties: lower part index), the parts whose
// motion a rigid fit of that mesh can see (rigid_fit.h, RigidFitOptions::min_vertices).
std::vector<bool> PresentParts(const DenseWeights& weights, int min_vertices = 3);

// The parts a source lacks move with its parts (docs/parts.md): every part k with
// !present[k] takes the motion of its nearest ancestor a in the part template
// (`parents`, -1 = root) with present[a], as if rigidly attached to it about the
// target's centres: R_k = R_a, t_k = R_a (C_k − C_a) + C_a + t_a − C_k. Parts
// without a present ancestor keep their transform. An empty `parents` (a model
// without a template) returns the transforms unchanged.
// Errors: InvalidArgument if present, parents (when non-empty), centres and
// transforms disagree on K, or a parent is outside [-1, K).
absl::StatusOr<PartTransforms> AttachAbsentParts(const PartTransforms& transforms,
                                                 const std::vector<bool>& present,
                                                 const std::vector<int>& parents,
                                                 const PartCentres& target_centres);

// Most influences per vertex that TopK keeps.
inline constexpr int kMaxInfluences = 8;

// Per-vertex top-k skinning weights: the k largest weights of each row of W,
// renormalised to sum to 1. Row-major N×k arrays; entry (i, j) is vertex i's
// j-th influence, in decreasing weight order (ties: lower part index first).
struct SparseWeights {
  int num_parts = 0;    // K
  RowMatrixXi parts;    // N×k, in [0, K)
  RowMatrixXf weights;  // N×k, rows sum to 1

  int num_vertices() const { return static_cast<int>(parts.rows()); }
  int influences() const { return static_cast<int>(parts.cols()); }  // k
};

// Keeps the min(k, K) largest weights of every row. With k ≥ K the result
// represents W exactly (up to the renormalisation of rows not summing to 1).
// Errors: InvalidArgument if k is outside [1, kMaxInfluences], W has no
// columns, or a row has a negative or non-finite weight or keeps a zero sum
// (the message names the vertex).
absl::StatusOr<SparseWeights> TopK(const DenseWeights& weights, int k);

// Fast LBS with sparse weights, the per-frame path on full-resolution meshes.
// Each part becomes one affine map A_k = [R_k | C_k + t_k − R_k C_k]; a vertex
// blends its k maps and applies the blend once: v_i = (Σ_j w_ij A_{p_ij}) [v̄_i; 1].
// Equal to LbsReference on the dense weights that `sparse` represents, to
// float rounding. Writes N×3 into *posed (resized; must not alias rest).
// `then` is applied to every result (folded into the maps, so it costs nothing per
// vertex): the retargeter's denormalisation back to asset units.
// Errors: InvalidArgument on shape mismatches (rest vs sparse rows, K vs
// centres and transforms) or a part index outside [0, K).
absl::Status LbsTopK(const Vertices& rest, const SparseWeights& sparse, const PartCentres& centres,
                     const PartTransforms& transforms, Vertices* posed,
                     const Eigen::Affine3f& then = Eigen::Affine3f::Identity());
// x ↦ centre + scale · x, the inverse of a normalisation (core/preprocess/normalize.h), as
// LbsTopK's `then`: a mesh posed in its normalised frame, written in asset units. The
// retargeter's last step and the client of the transforms stream both build it here, so
// their LBS results agree to the bit.
inline Eigen::Affine3f Denormalizing(const Eigen::Vector3f& centre, float scale) {
  return Eigen::Translation3f(centre) * Eigen::Scaling(scale);
}
// As above, returning a new array.
absl::StatusOr<Vertices> LbsTopK(const Vertices& rest, const SparseWeights& sparse,
                                 const PartCentres& centres, const PartTransforms& transforms);

}  // namespace rigless
