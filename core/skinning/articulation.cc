#include "core/skinning/articulation.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/simd/simd_kernels.h"
#include "core/skinning/rotation.h"

namespace rigless {
namespace {

absl::Status CheckPartCounts(int k_weights, const PartCentres& centres,
                             const PartTransforms& transforms) {
  if (centres.rows() != k_weights) {
    return absl::InvalidArgumentError(absl::StrCat(
        "skinning weights have ", k_weights, " parts but part centres have ", centres.rows()));
  }
  if (transforms.num_parts() != k_weights ||
      static_cast<int>(transforms.translations.size()) != k_weights) {
    return absl::InvalidArgumentError(
        absl::StrCat("skinning weights have ", k_weights, " parts but part transforms have ",
                     transforms.rotations.size(), " rotations and ", transforms.translations.size(),
                     " translations"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<PartCentres> ComputePartCentres(const Vertices& rest, const DenseWeights& weights) {
  const int n = static_cast<int>(rest.rows());
  const int k = static_cast<int>(weights.cols());
  if (n == 0)
    return absl::InvalidArgumentError("cannot compute part centres of a mesh with no vertices");
  if (weights.rows() != n) {
    return absl::InvalidArgumentError(absl::StrCat("skinning weights have ", weights.rows(),
                                                   " rows but the rest mesh has ", n, " vertices"));
  }
  // Double accumulators: a 100k-vertex float sum would lose ~1e-4 relative.
  Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> weighted_sum =
      Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>::Zero(k, 3);
  Eigen::VectorXd mass = Eigen::VectorXd::Zero(k);
  for (int i = 0; i < n; ++i) {
    const Eigen::RowVector3d v = rest.row(i).cast<double>();
    for (int p = 0; p < k; ++p) {
      const double w = weights(i, p);
      weighted_sum.row(p) += w * v;
      mass[p] += w;
    }
  }
  PartCentres centres(k, 3);
  for (int p = 0; p < k; ++p) {
    const Eigen::RowVector3d c = weighted_sum.row(p) / (mass[p] + kPartWeightEpsilon);
    centres.row(p) = c.cast<float>();
  }
  return centres;
}

PartTransforms PartTransforms::Identity(int num_parts) {
  PartTransforms t;
  t.rotations.assign(num_parts, Eigen::Matrix3f::Identity());
  t.translations.assign(num_parts, Eigen::Vector3f::Zero());
  return t;
}

PartTransformVectors EncodePartTransforms(const PartTransforms& transforms) {
  const int k = transforms.num_parts();
  PartTransformVectors out(k, 7);
  for (int p = 0; p < k; ++p) {
    out.row(p).head<3>() = transforms.translations[p].transpose();
    out.row(p).tail<4>() = MatrixToQuaternion(transforms.rotations[p]).transpose();
  }
  return out;
}

absl::StatusOr<PartTransforms> DecodePartTransforms(const PartTransformVectors& vectors) {
  const int k = static_cast<int>(vectors.rows());
  PartTransforms out;
  out.rotations.reserve(k);
  out.translations.reserve(k);
  for (int p = 0; p < k; ++p) {
    if (!vectors.row(p).allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("part transform ", p, " of ", k, " has a non-finite value"));
    }
    out.translations.push_back(vectors.row(p).head<3>().transpose());
    out.rotations.push_back(QuaternionToMatrix(vectors.row(p).tail<4>().transpose()));
  }
  return out;
}

absl::StatusOr<Vertices> LbsReference(const Vertices& rest, const DenseWeights& weights,
                                      const PartCentres& centres,
                                      const PartTransforms& transforms) {
  const int n = static_cast<int>(rest.rows());
  const int k = static_cast<int>(weights.cols());
  if (weights.rows() != n) {
    return absl::InvalidArgumentError(absl::StrCat("skinning weights have ", weights.rows(),
                                                   " rows but the rest mesh has ", n, " vertices"));
  }
  RIGLESS_RETURN_IF_ERROR(CheckPartCounts(k, centres, transforms));
  Vertices posed(n, 3);
  for (int i = 0; i < n; ++i) {
    double acc[3] = {0, 0, 0};
    for (int p = 0; p < k; ++p) {
      const double w = weights(i, p);
      const Eigen::Matrix3f& r = transforms.rotations[p];
      double d[3];
      for (int a = 0; a < 3; ++a) d[a] = double{rest(i, a)} - centres(p, a);
      for (int a = 0; a < 3; ++a) {
        double rotated = 0;
        for (int b = 0; b < 3; ++b) rotated += double{r(a, b)} * d[b];
        acc[a] += w * (rotated + centres(p, a) + transforms.translations[p][a]);
      }
    }
    for (int a = 0; a < 3; ++a) posed(i, a) = static_cast<float>(acc[a]);
  }
  return posed;
}

absl::StatusOr<SparseWeights> TopK(const DenseWeights& weights, int k) {
  const int n = static_cast<int>(weights.rows());
  const int num_parts = static_cast<int>(weights.cols());
  if (k < 1 || k > kMaxInfluences) {
    return absl::InvalidArgumentError(
        absl::StrCat("top-k influences per vertex must be in [1, ", kMaxInfluences, "], got ", k));
  }
  if (num_parts == 0) return absl::InvalidArgumentError("skinning weights have no parts");
  const int kept = std::min(k, num_parts);
  SparseWeights out;
  out.num_parts = num_parts;
  out.parts.resize(n, kept);
  out.weights.resize(n, kept);
  // Insertion into a sorted buffer of `kept` entries: one comparison for most
  // weights, as only a few of K displace the current k-th largest. Scanning
  // parts in increasing order with a strict comparison keeps ties in index order.
  int32_t best_part[kMaxInfluences];
  float best_weight[kMaxInfluences];
  for (int i = 0; i < n; ++i) {
    const float* row = weights.data() + static_cast<ptrdiff_t>(i) * num_parts;
    int filled = 0;
    for (int p = 0; p < num_parts; ++p) {
      const float x = row[p];
      if (!(x >= 0) || !std::isfinite(x)) {
        return absl::InvalidArgumentError(absl::StrCat("skinning weight of vertex ", i, " part ", p,
                                                       " is ", x,
                                                       "; weights must be finite and >= 0"));
      }
      if (filled == kept && !(x > best_weight[kept - 1])) continue;
      int slot = filled < kept ? filled++ : kept - 1;
      while (slot > 0 && x > best_weight[slot - 1]) {
        best_weight[slot] = best_weight[slot - 1];
        best_part[slot] = best_part[slot - 1];
        --slot;
      }
      best_weight[slot] = x;
      best_part[slot] = p;
    }
    double sum = 0;
    for (int j = 0; j < kept; ++j) sum += best_weight[j];
    if (!(sum > 0)) {
      return absl::InvalidArgumentError(absl::StrCat("skinning weights of vertex ", i,
                                                     " are all zero; every vertex needs weight"));
    }
    for (int j = 0; j < kept; ++j) {
      out.parts(i, j) = best_part[j];
      out.weights(i, j) = static_cast<float>(best_weight[j] / sum);
    }
  }
  return out;
}

absl::Status LbsTopK(const Vertices& rest, const SparseWeights& sparse, const PartCentres& centres,
                     const PartTransforms& transforms, Vertices* posed,
                     const Eigen::Affine3f& then) {
  const int n = static_cast<int>(rest.rows());
  const int num_parts = sparse.num_parts;
  const int k = sparse.influences();
  if (sparse.num_vertices() != n || sparse.weights.rows() != n || sparse.weights.cols() != k) {
    return absl::InvalidArgumentError(
        absl::StrCat("sparse weights are ", sparse.parts.rows(), "x", sparse.parts.cols(),
                     " indices and ", sparse.weights.rows(), "x", sparse.weights.cols(),
                     " weights but the rest mesh has ", n, " vertices"));
  }
  RIGLESS_RETURN_IF_ERROR(CheckPartCounts(num_parts, centres, transforms));
  if (n > 0 && k == 0) return absl::InvalidArgumentError("sparse weights have no influences");
  if (n > 0 && (sparse.parts.minCoeff() < 0 || sparse.parts.maxCoeff() >= num_parts)) {
    return absl::InvalidArgumentError(
        absl::StrCat("sparse weights reference parts outside [0, ", num_parts, ")"));
  }
  // A_k as 4×4 column-major affines (last row zero): blending 16 floats uses whole SIMD
  // registers with no shuffles. The blend runs in the widest SIMD copy the CPU has
  // (core/simd/simd_kernels.h): 100k vertices × 8 influences were 1.4 ms in portable
  // SSE2 code, a seventh of a 5k-proxy frame.
  std::vector<Eigen::Matrix4f, Eigen::aligned_allocator<Eigen::Matrix4f>> affine(num_parts);
  for (int p = 0; p < num_parts; ++p) {
    const Eigen::Matrix3f& r = transforms.rotations[p];
    const Eigen::Vector3f c = centres.row(p).transpose();
    Eigen::Matrix4f part = Eigen::Matrix4f::Identity();
    part.topLeftCorner<3, 3>() = r;
    part.block<3, 1>(0, 3) = c + transforms.translations[p] - r * c;
    affine[p] = then.matrix() * part;
    affine[p].row(3).setZero();
  }
  posed->resize(n, 3);
  if (n == 0) return absl::OkStatus();
  simd::ActiveKernels().blend_affines({.vertices = n,
                                       .influences = k,
                                       .rest = rest.data(),
                                       .parts = sparse.parts.data(),
                                       .weights = sparse.weights.data(),
                                       .affines = affine[0].data(),
                                       .out = posed->data()});
  return absl::OkStatus();
}

absl::StatusOr<Vertices> LbsTopK(const Vertices& rest, const SparseWeights& sparse,
                                 const PartCentres& centres, const PartTransforms& transforms) {
  Vertices posed;
  RIGLESS_RETURN_IF_ERROR(LbsTopK(rest, sparse, centres, transforms, &posed));
  return posed;
}

std::vector<bool> PresentParts(const DenseWeights& weights, int min_vertices) {
  std::vector<int> counts(weights.cols(), 0);
  for (Eigen::Index i = 0; i < weights.rows(); ++i) {
    Eigen::Index best = 0;
    weights.row(i).maxCoeff(&best);  // first maximum: the lower part index on ties
    ++counts[best];
  }
  std::vector<bool> present(counts.size());
  for (size_t k = 0; k < counts.size(); ++k) present[k] = counts[k] >= min_vertices;
  return present;
}

absl::StatusOr<PartTransforms> AttachAbsentParts(const PartTransforms& transforms,
                                                 const std::vector<bool>& present,
                                                 const std::vector<int>& parents,
                                                 const PartCentres& target_centres) {
  if (parents.empty()) return transforms;
  const int k_parts = transforms.num_parts();
  if (static_cast<int>(present.size()) != k_parts || static_cast<int>(parents.size()) != k_parts ||
      target_centres.rows() != k_parts) {
    return absl::InvalidArgumentError(absl::StrCat(
        "AttachAbsentParts: ", k_parts, " transforms, ", present.size(), " presence flags, ",
        parents.size(), " parents and ", target_centres.rows(), " centres must agree"));
  }
  PartTransforms out = transforms;
  for (int k = 0; k < k_parts; ++k) {
    if (present[k]) continue;
    int a = parents[k];
    for (int steps = 0; a >= 0 && !present[a]; ++steps) {
      if (a >= k_parts || steps > k_parts) {
        return absl::InvalidArgumentError(
            absl::StrCat("AttachAbsentParts: part template is not a forest at part ", k));
      }
      a = parents[a];
    }
    if (a < -1 || a >= k_parts) {
      return absl::InvalidArgumentError(absl::StrCat("AttachAbsentParts: parent ", a, " of part ",
                                                     k, " outside [-1, ", k_parts, ")"));
    }
    if (a < 0) continue;
    const Eigen::Vector3f c_k = target_centres.row(k).transpose();
    const Eigen::Vector3f c_a = target_centres.row(a).transpose();
    out.rotations[k] = transforms.rotations[a];
    out.translations[k] =
        transforms.rotations[a] * (c_k - c_a) + c_a + transforms.translations[a] - c_k;
  }
  return out;
}

}  // namespace rigless
