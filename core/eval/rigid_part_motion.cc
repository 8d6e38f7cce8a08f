#include "core/eval/rigid_part_motion.h"

#include <limits>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/preprocess/graph.h"

namespace rigless {
namespace {

absl::Status CheckParts(absl::Span<const int32_t> parts, const Mesh& mesh, const char* which) {
  if (static_cast<int>(parts.size()) != mesh.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrCat(which, " parts have ", parts.size(),
                                                   " ids, the ", which, " rest mesh has ",
                                                   mesh.num_vertices(), " vertices"));
  }
  for (size_t i = 0; i < parts.size(); ++i) {
    if (parts[i] < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(which, " part id of vertex ", i, " is ", parts[i], "; ids are >= 0"));
    }
  }
  return absl::OkStatus();
}

int MaxId(absl::Span<const int32_t> parts) {
  int32_t largest = -1;
  for (const int32_t id : parts) largest = std::max(largest, id);
  return largest;
}

std::vector<int> VerticesPerPart(absl::Span<const int32_t> parts, int num_parts) {
  std::vector<int> count(num_parts, 0);
  for (const int32_t id : parts) ++count[id];
  return count;
}

}  // namespace

absl::StatusOr<DenseWeights> OneHotWeights(absl::Span<const int32_t> parts, int num_parts) {
  if (num_parts < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("one-hot weights need >= 1 part, got ", num_parts));
  }
  DenseWeights w = DenseWeights::Zero(static_cast<Eigen::Index>(parts.size()), num_parts);
  for (size_t i = 0; i < parts.size(); ++i) {
    if (parts[i] < 0 || parts[i] >= num_parts) {
      return absl::InvalidArgumentError(
          absl::StrCat("part id of vertex ", i, " is ", parts[i], "; allowed 0..", num_parts - 1));
    }
    w(static_cast<Eigen::Index>(i), parts[i]) = 1.0f;
  }
  return w;
}

absl::StatusOr<DenseWeights> DiffuseWeights(const Faces& faces, DenseWeights weights, int steps) {
  if (steps < 0) {
    return absl::InvalidArgumentError(absl::StrCat("diffusion steps must be >= 0, got ", steps));
  }
  if (steps == 0) return weights;
  RIGLESS_ASSIGN_OR_RETURN(const VertexGraph graph,
                           BuildVertexGraph(static_cast<int>(weights.rows()), faces));
  DenseWeights next(weights.rows(), weights.cols());
  for (int step = 0; step < steps; ++step) {
    for (int i = 0; i < graph.num_vertices(); ++i) {
      const auto row = graph.Neighbours(i);
      next.row(i).setZero();
      for (const int32_t j : row) next.row(i) += weights.row(j);
      next.row(i) /= static_cast<float>(row.size());
    }
    std::swap(weights, next);
  }
  return weights;
}

int CountPartsUsed(absl::Span<const int32_t> parts) {
  return static_cast<int>(std::set<int32_t>(parts.begin(), parts.end()).size());
}

absl::StatusOr<RigidPartMotion> RigidPartMotion::Create(const Mesh& source_rest,
                                                        absl::Span<const int32_t> source_parts,
                                                        const Mesh& target_rest,
                                                        absl::Span<const int32_t> target_parts,
                                                        const RigidPartMotionOptions& options) {
  if (options.smooth_steps < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "RigidPartMotionOptions.smooth_steps must be >= 0, got ", options.smooth_steps));
  }
  RIGLESS_RETURN_IF_ERROR(CheckParts(source_parts, source_rest, "source"));
  RIGLESS_RETURN_IF_ERROR(CheckParts(target_parts, target_rest, "target"));
  RigidPartMotion t;
  RIGLESS_ASSIGN_OR_RETURN(t.source_normalization_, ComputeNormalization(source_rest.vertices));
  RIGLESS_ASSIGN_OR_RETURN(t.target_normalization_, ComputeNormalization(target_rest.vertices));
  const int k = 1 + std::max(MaxId(source_parts), MaxId(target_parts));

  RIGLESS_ASSIGN_OR_RETURN(const DenseWeights source_weights, OneHotWeights(source_parts, k));
  RIGLESS_ASSIGN_OR_RETURN(
      PartRigidFitter fitter,
      PartRigidFitter::Create(Normalize(source_rest.vertices, t.source_normalization_),
                              source_weights));
  t.fitter_.emplace(std::move(fitter));

  t.target_normalized_ = Normalize(target_rest.vertices, t.target_normalization_);
  RIGLESS_ASSIGN_OR_RETURN(const DenseWeights target_one_hot, OneHotWeights(target_parts, k));
  RIGLESS_ASSIGN_OR_RETURN(t.target_centres_,
                           ComputePartCentres(t.target_normalized_, target_one_hot));
  RIGLESS_ASSIGN_OR_RETURN(t.target_weights_,
                           DiffuseWeights(target_rest.faces, target_one_hot, options.smooth_steps));

  const std::vector<int> in_source = VerticesPerPart(source_parts, k);
  const std::vector<int> in_target = VerticesPerPart(target_parts, k);
  t.follows_.assign(k, -1);
  std::vector<int32_t> shared;
  for (int p = 0; p < k; ++p) {
    if (in_source[p] > 0 && in_target[p] > 0) shared.push_back(p);
  }
  if (shared.empty()) {
    return absl::InvalidArgumentError(
        "source and target have no part in common: nothing to transfer");
  }
  for (int p = 0; p < k; ++p) {
    if (in_target[p] == 0) continue;
    if (in_source[p] > 0) {
      t.follows_[p] = p;
      continue;
    }
    float best = std::numeric_limits<float>::infinity();
    for (const int32_t q : shared) {  // ascending: ties keep the lower id
      const float d = (t.target_centres_.row(p) - t.target_centres_.row(q)).squaredNorm();
      if (d < best) {
        best = d;
        t.follows_[p] = q;
      }
    }
  }
  return t;
}

absl::StatusOr<PartTransforms> RigidPartMotion::FitSource(const Vertices& source_posed) const {
  return fitter_->Fit(Normalize(source_posed, source_normalization_));
}

absl::StatusOr<Vertices> RigidPartMotion::PoseTarget(const PartTransforms& source_motion) const {
  if (source_motion.num_parts() != num_parts()) {
    return absl::InvalidArgumentError(absl::StrCat("part motions have ", source_motion.num_parts(),
                                                   " parts, the transfer has ", num_parts()));
  }
  PartTransforms target_motion = PartTransforms::Identity(num_parts());
  for (int p = 0; p < num_parts(); ++p) {
    if (follows_[p] < 0) continue;
    target_motion.rotations[p] = source_motion.rotations[follows_[p]];
    target_motion.translations[p] = source_motion.translations[follows_[p]];
  }
  RIGLESS_ASSIGN_OR_RETURN(const Vertices posed, LbsReference(target_normalized_, target_weights_,
                                                              target_centres_, target_motion));
  return Denormalize(posed, target_normalization_);
}

absl::StatusOr<Vertices> RigidPartMotion::Apply(const Vertices& source_posed) const {
  RIGLESS_ASSIGN_OR_RETURN(const PartTransforms motion, FitSource(source_posed));
  return PoseTarget(motion);
}

}  // namespace rigless
