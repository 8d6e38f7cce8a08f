// Per-part rigid motion with hard parts: how the oracle, nn-parts and self-fit baselines
// move a target, one rigid map per part fitted on the source (docs/evaluation.md,
// "Part-transfer baselines").
//
// Given per-vertex part ids on a source and a target rest mesh, every part k of the
// source gets the rigid fit of its vertices, rest → posed (Kabsch, det R = +1:
// PartRigidFitter of core/skinning/rigid_fit.h with one-hot weights), and the target's
// part k moves by it about its own centroid:
//
//   v' = R_k (v − c_k) + c_k + d_k · (h_t / h_s)
//
// c_k the target part's centroid, d_k the displacement of the source part's centroid,
// h = Y extent of a rest mesh. Both meshes are worked on in their height-normalised frames
// (core/preprocess/normalize.h: bounding-box centre, divided by the height), which is
// where the factor h_t / h_s comes from. A target part that the source lacks (no source
// vertex) takes the transform (R_j, d_j) of the part j nearest to it, j non-empty in both
// meshes, nearest by the distance between the target's part centroids in the normalised
// target (ties: lower id); it is still applied about the part's own centroid c_k.
//
// With RigidPartMotionOptions::smooth_steps = S > 0 the target's one-hot parts are diffused S
// times over its mesh edges (DiffuseWeights) and every vertex blends the part maps by the
// diffused weights (LBS, articulation.h), separating tearing at part borders from
// placement.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/geometry/mesh.h"
#include "core/preprocess/normalize.h"
#include "core/skinning/articulation.h"
#include "core/skinning/rigid_fit.h"

namespace rigless {

// N×K one-hot weights: row i has a 1 in column parts[i]. Errors: InvalidArgument if
// num_parts < 1 or an id is outside [0, num_parts) (names the vertex).
absl::StatusOr<DenseWeights> OneHotWeights(absl::Span<const int32_t> parts, int num_parts);

// `steps` rounds of diffusion of N×K `weights` over the edges of `faces`: each round,
// row i becomes the mean of the rows of i and of its one-ring neighbours (the vertex
// graph of core/preprocess/graph.h, self-loop included), so rows stay on the simplex.
// Vertices in no face keep their row. steps = 0 returns the weights unchanged.
// Errors: InvalidArgument if steps < 0, or a face index is outside [0, N).
absl::StatusOr<DenseWeights> DiffuseWeights(const Faces& faces, DenseWeights weights, int steps);

// The number of distinct ids in `parts` (parts used by a character).
int CountPartsUsed(absl::Span<const int32_t> parts);

struct RigidPartMotionOptions {
  // Diffusion rounds of the target's one-hot parts before the blend; 0 (default): every
  // vertex moves with its own part only.
  int smooth_steps = 0;
};

// Everything of one (source rest, target rest, parts) triple that does not depend on a
// frame: built once per case or clip, then any number of frames. Immutable after Create;
// FitSource and PoseTarget may run from many threads at once.
class RigidPartMotion {
 public:
  // `source_parts` (N_s) and `target_parts` (N_t) are per-vertex part ids ≥ 0, in the rest
  // meshes' vertex order. Errors: InvalidArgument if a parts vector's length differs
  // from its mesh, an id is negative, a rest mesh fails ComputeNormalization (no
  // vertices, non-finite, zero height), no part is non-empty in both meshes (nothing to
  // transfer), or smooth_steps < 0.
  static absl::StatusOr<RigidPartMotion> Create(const Mesh& source_rest,
                                                absl::Span<const int32_t> source_parts,
                                                const Mesh& target_rest,
                                                absl::Span<const int32_t> target_parts,
                                                const RigidPartMotionOptions& options = {});

  // The motion of every source part in a posed frame (N_s×3, the source's units and
  // vertex order), in the source's height-normalised frame: num_parts() transforms about
  // the source parts' rest centroids; parts without source vertices are the identity.
  // This is what a PartTransformFilter smooths between frames.
  // Errors: InvalidArgument if the frame has the wrong vertex count.
  absl::StatusOr<PartTransforms> FitSource(const Vertices& source_posed) const;

  // The target posed by source part motions (as FitSource returns them): N_t×3 in the
  // target's units and vertex order. Errors: InvalidArgument if the part count differs.
  absl::StatusOr<Vertices> PoseTarget(const PartTransforms& source_motion) const;

  // FitSource then PoseTarget: the target in the source's pose.
  absl::StatusOr<Vertices> Apply(const Vertices& source_posed) const;

  // K = 1 + the largest id of either mesh.
  int num_parts() const { return static_cast<int>(follows_.size()); }
  // Per part id: the source part whose motion the target part follows (itself, the
  // nearest shared part when the source lacks it), or −1 when the target has no vertex
  // of that part.
  const std::vector<int32_t>& follows() const { return follows_; }

 private:
  RigidPartMotion() = default;

  Normalization target_normalization_;
  Normalization source_normalization_;
  std::optional<PartRigidFitter> fitter_;  // source rest, one-hot source parts
  Vertices target_normalized_;             // N_t×3
  DenseWeights target_weights_;            // N_t×K, one-hot or diffused
  PartCentres target_centres_;             // K×3, centroids of the one-hot target parts
  std::vector<int32_t> follows_;           // K
};

}  // namespace rigless
