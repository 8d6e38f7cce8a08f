// Recovering per-part rigid transforms from vertices that linear blend skinning produced.
//
// The service returns posed vertices v_i = Σ_k W_ik (R_k (v̄_i − C_k) + C_k + t_k) with
// known top-k weights W (GetSkinning) but, until the transforms travel on the wire, not
// the (R_k, t_k) themselves. Each part's map is affine in the unknowns, so one frame is a
// linear least-squares problem in the K affine maps A_k = [L_k | τ_k] (12K unknowns, 3N
// equations) whose normal matrix depends only on the rest mesh and W: it is factored once
// (LbsFitter) and every frame costs one solve. The affine solution is then projected on
// rotations (nearest orthonormal L, det +1), the translations re-solved with those
// rotations fixed, and a few damped Gauss-Newton steps on the rigid parameters (6K) finish
// the fit, so the result is rigid. Data that really is LBS of rigid transforms
// with these weights is recovered exactly where the parts are well determined (up to the
// data's own rounding); parts that W barely constrains (tiny total weight, all their
// vertices coplanar) are pulled towards a prior (the previous frame's fit, or the
// identity) by a small ridge term instead of taking arbitrary values.
//
// Everything is in the units of the rest mesh given (asset units for the CLI).
// Thread safety: a constructed LbsFitter is immutable; Fit may run concurrently.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <memory>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "core/skinning/articulation.h"

namespace rigless {

struct LbsFitOptions {
  // Ridge weight towards the prior, relative to the largest diagonal entry of the normal
  // matrix. Default 1e-7: negligible for parts carried by a few vertices at full weight,
  // decisive only for parts with (almost) no weight.
  double ridge = 1e-7;
  // Gauss-Newton (damped) iterations on the rigid parameters after the projection; each
  // step is kept only if it lowers the squared error. 0 = the projection alone.
  int iterations = 10;
};

class LbsFitter {
 public:
  // `rest` (N×3) and `weights` (N rows, K = weights.num_parts) define the skinning;
  // `centres` (K×3) are the rotation centres the transforms are expressed about (any
  // point per part works: the rigid map does not depend on it; see PartWeightedCentres).
  // Errors: InvalidArgument if the shapes disagree, a part index is outside [0, K), or
  // a coordinate or weight is not finite.
  static absl::StatusOr<std::unique_ptr<LbsFitter>> Create(const Vertices& rest,
                                                           const SparseWeights& weights,
                                                           const PartCentres& centres,
                                                           const LbsFitOptions& options = {});

  // The rigid transforms whose LBS best reproduces `posed` (N×3, rest's vertex order),
  // about the centres given to Create. `prior` (K transforms, e.g. the previous frame's
  // fit) anchors the parts W does not determine; nullptr = identity.
  // Errors: InvalidArgument for a wrong row count or a non-finite coordinate (names the
  // vertex), or a prior with the wrong K.
  absl::StatusOr<PartTransforms> Fit(const Vertices& posed,
                                     const PartTransforms* prior = nullptr) const;

  int num_parts() const { return num_parts_; }

 private:
  LbsFitter() = default;
  LbsFitOptions options_;
  int num_parts_ = 0;
  double scale_ = 1;  // the rest mesh's height (Y extent, else largest extent): unknowns in it
  Vertices rest_;
  SparseWeights weights_;
  PartCentres centres_;
  double ridge_affine_ = 0, ridge_translation_ = 0;
  Eigen::LDLT<Eigen::MatrixXd> affine_;       // 4K×4K normal matrix + ridge
  Eigen::LDLT<Eigen::MatrixXd> translation_;  // K×K normal matrix + ridge
};

// Centre of each part: Σ_i w_ik v̄_i / Σ_i w_ik over the sparse weights (a part without
// weight: the mesh's bounding-box centre). Errors: InvalidArgument on shape mismatch.
absl::StatusOr<PartCentres> PartWeightedCentres(const Vertices& rest, const SparseWeights& weights);

// Keeps the `k` largest of each row's influences (1 <= k <= weights.influences()),
// renormalised to sum to 1, the order kept (largest first). Errors: InvalidArgument for
// k out of range or a row whose kept weights sum to zero (names the vertex).
absl::StatusOr<SparseWeights> KeepTopInfluences(const SparseWeights& weights, int k);

}  // namespace rigless
