#include "core/skinning/rigid_fit.h"

#include <Eigen/LU>
#include <Eigen/SVD>

#include "absl/strings/str_cat.h"
#include "core/base/matrix.h"
#include "core/base/status_macros.h"

namespace rigless {
namespace {

absl::Status CheckInputs(int n_rest, const DenseWeights& weights, const RigidFitOptions& options) {
  if (n_rest == 0) return absl::InvalidArgumentError("cannot fit part transforms without vertices");
  if (weights.rows() != n_rest) {
    return absl::InvalidArgumentError(absl::StrCat("skinning weights have ", weights.rows(),
                                                   " rows but the rest mesh has ", n_rest,
                                                   " vertices"));
  }
  if (weights.cols() == 0) return absl::InvalidArgumentError("skinning weights have no parts");
  if (options.min_vertices < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("RigidFitOptions.min_vertices must be >= 1, got ", options.min_vertices));
  }
  if (!(options.degenerate_ratio >= 0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "RigidFitOptions.degenerate_ratio must be >= 0, got ", options.degenerate_ratio));
  }
  return absl::OkStatus();
}

absl::Status CheckPosed(int n_rest, int n_posed) {
  if (n_posed != n_rest) {
    return absl::InvalidArgumentError(
        absl::StrCat("posed frame has ", n_posed, " vertices but its rest mesh has ", n_rest));
  }
  return absl::OkStatus();
}

// Largest weight of a row; ties go to the lower part index.
int ArgmaxPart(const float* row, int num_parts) {
  int best = 0;
  for (int p = 1; p < num_parts; ++p) {
    if (row[p] > row[best]) best = p;
  }
  return best;
}

}  // namespace

Eigen::Matrix3f KabschRotation(const Eigen::Matrix3d& cross_covariance, double degenerate_ratio) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cross_covariance,
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d& s = svd.singularValues();  // decreasing
  if (!(s[0] > kKabschMinSingularValue) || !(s[1] > degenerate_ratio * s[0])) {
    return Eigen::Matrix3f::Identity();
  }
  const Eigen::Matrix3d& u = svd.matrixU();
  const Eigen::Matrix3d& v = svd.matrixV();
  Eigen::Vector3d d(1, 1, (u * v.transpose()).determinant() < 0 ? -1 : 1);
  return (u * d.asDiagonal() * v.transpose()).cast<float>();
}

absl::StatusOr<PartTransforms> FitPartTransformsReference(const Vertices& rest,
                                                          const Vertices& posed,
                                                          const DenseWeights& weights,
                                                          const RigidFitOptions& options) {
  const int n = static_cast<int>(rest.rows());
  const int k = static_cast<int>(weights.cols());
  RIGLESS_RETURN_IF_ERROR(CheckInputs(n, weights, options));
  RIGLESS_RETURN_IF_ERROR(CheckPosed(n, static_cast<int>(posed.rows())));
  // ComputePartCentres is the straight-loop double sum; its float rounding is
  // far below the tolerances a reference is compared with.
  RIGLESS_ASSIGN_OR_RETURN(const PartCentres rest_centres_f, ComputePartCentres(rest, weights));
  RIGLESS_ASSIGN_OR_RETURN(const PartCentres posed_centres_f, ComputePartCentres(posed, weights));
  const RowMatrix<double, 3> rest_centres = rest_centres_f.cast<double>();
  const RowMatrix<double, 3> posed_centres = posed_centres_f.cast<double>();

  std::vector<Eigen::Matrix3d> covariance(k, Eigen::Matrix3d::Zero());
  std::vector<int> count(k, 0);
  for (int i = 0; i < n; ++i) {
    const float* row = weights.data() + static_cast<ptrdiff_t>(i) * k;
    const int label = ArgmaxPart(row, k);
    ++count[label];
    for (int p = 0; p < k; ++p) {
      double omega;
      if (options.weighting == RigidFitWeighting::kArgmax) {
        omega = p == label ? 1.0 : 0.0;
      } else {
        omega = row[p];
      }
      if (omega == 0) continue;
      const Eigen::Vector3d x = (rest.row(i).cast<double>() - rest_centres.row(p)).transpose();
      const Eigen::Vector3d y = (posed.row(i).cast<double>() - posed_centres.row(p)).transpose();
      covariance[p] += omega * y * x.transpose();
    }
  }

  PartTransforms out;
  out.rotations.resize(k);
  out.translations.resize(k);
  for (int p = 0; p < k; ++p) {
    out.translations[p] = (posed_centres.row(p) - rest_centres.row(p)).transpose().cast<float>();
    const bool too_few =
        options.weighting == RigidFitWeighting::kArgmax && count[p] < options.min_vertices;
    out.rotations[p] = too_few ? Eigen::Matrix3f::Identity()
                               : KabschRotation(covariance[p], options.degenerate_ratio);
  }
  return out;
}

absl::StatusOr<PartRigidFitter> PartRigidFitter::Create(const Vertices& rest,
                                                        const DenseWeights& weights,
                                                        const RigidFitOptions& options) {
  const int n = static_cast<int>(rest.rows());
  const int k = static_cast<int>(weights.cols());
  RIGLESS_RETURN_IF_ERROR(CheckInputs(n, weights, options));
  PartRigidFitter f;
  f.options_ = options;
  Eigen::VectorXd mass = Eigen::VectorXd::Zero(k);
  for (int i = 0; i < n; ++i) {
    for (int p = 0; p < k; ++p) mass[p] += weights(i, p);
  }
  f.centre_weights_ = weights;
  f.mass_ratio_.resize(k);
  for (int p = 0; p < k; ++p) {
    f.centre_weights_.col(p) *= static_cast<float>(1.0 / (mass[p] + kPartWeightEpsilon));
    f.mass_ratio_[p] = static_cast<float>(mass[p] / (mass[p] + kPartWeightEpsilon));
  }
  // C = Σ_i W_ik (v_i − m) / (M_k + ε) + m M_k / (M_k + ε) is the centre with the
  // sum taken over centred coordinates, which keeps a float GEMM accurate.
  f.rest_centres_ = f.CentresOf(rest);

  if (options.weighting == RigidFitWeighting::kArgmax) {
    std::vector<int32_t> label(n);
    f.part_offsets_.assign(k + 1, 0);
    for (int i = 0; i < n; ++i) {
      label[i] = ArgmaxPart(weights.data() + static_cast<ptrdiff_t>(i) * k, k);
      ++f.part_offsets_[label[i] + 1];
    }
    for (int p = 0; p < k; ++p) f.part_offsets_[p + 1] += f.part_offsets_[p];
    f.part_vertices_.resize(n);
    f.part_rest_vectors_.resize(n, 3);
    std::vector<int32_t> next(f.part_offsets_.begin(), f.part_offsets_.end() - 1);
    for (int i = 0; i < n; ++i) {
      const int slot = next[label[i]]++;
      f.part_vertices_[slot] = i;
      f.part_rest_vectors_.row(slot) = rest.row(i) - f.rest_centres_.row(label[i]);
    }
  } else {
    f.rest_ = rest;
    f.weights_ = weights;
  }
  return f;
}

PartCentres PartRigidFitter::CentresOf(const Vertices& vertices) const {
  const Eigen::RowVector3f mean = vertices.cast<double>().colwise().mean().cast<float>();
  const Eigen::Matrix<float, Eigen::Dynamic, 3> centred = vertices.rowwise() - mean;
  return centre_weights_.transpose() * centred + mass_ratio_ * mean;
}

absl::StatusOr<PartTransforms> PartRigidFitter::Fit(const Vertices& posed) const {
  const int n = num_vertices();
  const int k = num_parts();
  RIGLESS_RETURN_IF_ERROR(CheckPosed(n, static_cast<int>(posed.rows())));
  const PartCentres posed_centres = CentresOf(posed);

  std::vector<Eigen::Matrix3d> covariance(k, Eigen::Matrix3d::Zero());
  if (options_.weighting == RigidFitWeighting::kArgmax) {
    for (int p = 0; p < k; ++p) {
      const Eigen::Vector3d c = posed_centres.row(p).transpose().cast<double>();
      Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
      for (int s = part_offsets_[p]; s < part_offsets_[p + 1]; ++s) {
        const Eigen::Vector3d y = posed.row(part_vertices_[s]).transpose().cast<double>() - c;
        m.noalias() += y * part_rest_vectors_.row(s).cast<double>();
      }
      covariance[p] = m;
    }
  } else {
    for (int i = 0; i < n; ++i) {
      const Eigen::RowVector3d vi = posed.row(i).cast<double>();
      const Eigen::RowVector3d ri = rest_.row(i).cast<double>();
      for (int p = 0; p < k; ++p) {
        const double w = weights_(i, p);
        if (w == 0) continue;
        const Eigen::Vector3d y = (vi - posed_centres.row(p).cast<double>()).transpose();
        covariance[p].noalias() += (w * y) * (ri - rest_centres_.row(p).cast<double>());
      }
    }
  }

  PartTransforms out;
  out.rotations.resize(k);
  out.translations.resize(k);
  for (int p = 0; p < k; ++p) {
    out.translations[p] = (posed_centres.row(p) - rest_centres_.row(p)).transpose();
    const bool too_few = options_.weighting == RigidFitWeighting::kArgmax &&
                         part_offsets_[p + 1] - part_offsets_[p] < options_.min_vertices;
    out.rotations[p] = too_few ? Eigen::Matrix3f::Identity()
                               : KabschRotation(covariance[p], options_.degenerate_ratio);
  }
  return out;
}

}  // namespace rigless
