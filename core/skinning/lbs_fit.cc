#include "core/skinning/lbs_fit.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace rigless {
namespace {

absl::Status CheckShapes(const Vertices& rest, const SparseWeights& weights) {
  if (rest.rows() == 0) return absl::InvalidArgumentError("LBS fit: the rest mesh has no vertices");
  if (weights.num_vertices() != rest.rows()) {
    return absl::InvalidArgumentError(absl::StrCat("LBS fit: weights have ", weights.num_vertices(),
                                                   " rows; the rest mesh has ", rest.rows(),
                                                   " vertices"));
  }
  if (weights.num_parts <= 0) return absl::InvalidArgumentError("LBS fit: no parts");
  for (int i = 0; i < weights.num_vertices(); ++i) {
    if (!rest.row(i).allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("LBS fit: rest vertex ", i, " has a non-finite coordinate"));
    }
    for (int j = 0; j < weights.influences(); ++j) {
      const int p = weights.parts(i, j);
      if (p < 0 || p >= weights.num_parts || !std::isfinite(weights.weights(i, j))) {
        return absl::InvalidArgumentError(absl::StrCat("LBS fit: vertex ", i, " influence ", j,
                                                       " has part ", p, " (K = ", weights.num_parts,
                                                       ") and weight ", weights.weights(i, j)));
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<PartCentres> PartWeightedCentres(const Vertices& rest,
                                                const SparseWeights& weights) {
  if (absl::Status s = CheckShapes(rest, weights); !s.ok()) return s;
  const int num_parts = weights.num_parts;
  Eigen::MatrixX3d sum = Eigen::MatrixX3d::Zero(num_parts, 3);
  Eigen::VectorXd mass = Eigen::VectorXd::Zero(num_parts);
  for (int i = 0; i < weights.num_vertices(); ++i) {
    for (int j = 0; j < weights.influences(); ++j) {
      const double w = weights.weights(i, j);
      sum.row(weights.parts(i, j)) += w * rest.row(i).cast<double>();
      mass[weights.parts(i, j)] += w;
    }
  }
  const Eigen::RowVector3f centre = 0.5f * (rest.colwise().minCoeff() + rest.colwise().maxCoeff());
  PartCentres centres(num_parts, 3);
  for (int k = 0; k < num_parts; ++k) {
    centres.row(k) = mass[k] > 0 ? (sum.row(k) / mass[k]).cast<float>().eval() : centre;
  }
  return centres;
}

absl::StatusOr<SparseWeights> KeepTopInfluences(const SparseWeights& weights, int k) {
  if (k < 1 || k > weights.influences()) {
    return absl::InvalidArgumentError(absl::StrCat("keeping ", k, " influences of ",
                                                   weights.influences(), ": must be 1..",
                                                   weights.influences()));
  }
  SparseWeights out;
  out.num_parts = weights.num_parts;
  out.parts = weights.parts.leftCols(k);
  out.weights = weights.weights.leftCols(k);
  for (int i = 0; i < out.num_vertices(); ++i) {
    const float sum = out.weights.row(i).sum();
    if (!(sum > 0)) {
      return absl::InvalidArgumentError(
          absl::StrCat("vertex ", i, ": its ", k, " largest weights sum to ", sum));
    }
    out.weights.row(i) /= sum;
  }
  return out;
}

absl::StatusOr<std::unique_ptr<LbsFitter>> LbsFitter::Create(const Vertices& rest,
                                                             const SparseWeights& weights,
                                                             const PartCentres& centres,
                                                             const LbsFitOptions& options) {
  if (absl::Status s = CheckShapes(rest, weights); !s.ok()) return s;
  const int num_parts = weights.num_parts;
  if (centres.rows() != num_parts || !centres.allFinite()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "LBS fit: ", centres.rows(), " centres (must be finite) for ", num_parts, " parts"));
  }
  std::unique_ptr<LbsFitter> fitter(new LbsFitter());
  fitter->num_parts_ = num_parts;
  fitter->options_ = options;
  fitter->rest_ = rest;
  fitter->weights_ = weights;
  fitter->centres_ = centres;
  const Eigen::RowVector3f extent = rest.colwise().maxCoeff() - rest.colwise().minCoeff();
  fitter->scale_ = extent.y() > 0 ? extent.y() : std::max(extent.maxCoeff(), 1e-30f);

  Eigen::MatrixXd affine = Eigen::MatrixXd::Zero(4 * num_parts, 4 * num_parts);
  Eigen::MatrixXd translation = Eigen::MatrixXd::Zero(num_parts, num_parts);
  const int influences = weights.influences();
  std::vector<Eigen::Vector4d> phi(influences);
  for (int i = 0; i < weights.num_vertices(); ++i) {
    for (int j = 0; j < influences; ++j) {
      const int p = weights.parts(i, j);
      const double w = weights.weights(i, j);
      phi[j].head<3>() =
          w * (rest.row(i) - centres.row(p)).transpose().cast<double>() / fitter->scale_;
      phi[j][3] = w;
    }
    for (int j = 0; j < influences; ++j) {
      for (int l = 0; l < influences; ++l) {
        const int pj = weights.parts(i, j), pl = weights.parts(i, l);
        affine.block<4, 4>(4 * pj, 4 * pl) += phi[j] * phi[l].transpose();
        translation(pj, pl) += phi[j][3] * phi[l][3];
      }
    }
  }
  fitter->ridge_affine_ = options.ridge * std::max(affine.diagonal().maxCoeff(), 1e-30);
  fitter->ridge_translation_ = options.ridge * std::max(translation.diagonal().maxCoeff(), 1e-30);
  affine.diagonal().array() += fitter->ridge_affine_;
  translation.diagonal().array() += fitter->ridge_translation_;
  fitter->affine_.compute(affine);
  fitter->translation_.compute(translation);
  return fitter;
}

absl::StatusOr<PartTransforms> LbsFitter::Fit(const Vertices& posed,
                                              const PartTransforms* prior) const {
  const int num_parts = num_parts_;
  if (posed.rows() != rest_.rows()) {
    return absl::InvalidArgumentError(absl::StrCat("LBS fit: the posed frame has ", posed.rows(),
                                                   " vertices; the rest mesh has ", rest_.rows()));
  }
  if (prior != nullptr && prior->num_parts() != num_parts) {
    return absl::InvalidArgumentError(
        absl::StrCat("LBS fit: prior has ", prior->num_parts(), " parts, not ", num_parts));
  }
  const PartTransforms identity = PartTransforms::Identity(num_parts);
  const PartTransforms& anchor = prior != nullptr ? *prior : identity;
  const double h = scale_;
  const int influences = weights_.influences();

  // Affine least squares: rows of Θ_k (4×3) = [L_kᵀ; τ_kᵀ / h], unknowns in heights.
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(4 * num_parts, 3);
  for (int k = 0; k < num_parts; ++k) {
    const Eigen::Vector3d tau =
        (centres_.row(k).transpose() + anchor.translations[k]).cast<double>() / h;
    rhs.block<3, 3>(4 * k, 0) = ridge_affine_ * anchor.rotations[k].transpose().cast<double>();
    rhs.block<1, 3>(4 * k + 3, 0) = ridge_affine_ * tau.transpose();
  }
  for (int i = 0; i < posed.rows(); ++i) {
    if (!posed.row(i).allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("LBS fit: posed vertex ", i, " has a non-finite coordinate"));
    }
    const Eigen::RowVector3d y = posed.row(i).cast<double>() / h;
    for (int j = 0; j < influences; ++j) {
      const int p = weights_.parts(i, j);
      const double w = weights_.weights(i, j);
      Eigen::Vector4d phi;
      phi.head<3>() = w * (rest_.row(i) - centres_.row(p)).transpose().cast<double>() / h;
      phi[3] = w;
      rhs.block<4, 3>(4 * p, 0) += phi * y;
    }
  }
  const Eigen::MatrixXd theta = affine_.solve(rhs);

  // Nearest rotations.
  std::vector<Eigen::Matrix3d> rotations(num_parts);
  for (int k = 0; k < num_parts; ++k) {
    const Eigen::Matrix3d linear = theta.block<3, 3>(4 * k, 0).transpose();
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(linear, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
    d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
    rotations[k] = svd.matrixU() * d * svd.matrixV().transpose();
    if (!rotations[k].allFinite()) rotations[k] = anchor.rotations[k].cast<double>();
  }

  // Translations with the rotations fixed: Σ_k w_ik τ_k = y_i − Σ_k w_ik R_k (v̄_i − C_k).
  Eigen::MatrixXd trhs = Eigen::MatrixXd::Zero(num_parts, 3);
  for (int k = 0; k < num_parts; ++k) {
    trhs.row(k) = ridge_translation_ *
                  (centres_.row(k) + anchor.translations[k].transpose()).cast<double>() / h;
  }
  for (int i = 0; i < posed.rows(); ++i) {
    Eigen::RowVector3d residual = posed.row(i).cast<double>() / h;
    for (int j = 0; j < influences; ++j) {
      const int p = weights_.parts(i, j);
      const Eigen::Vector3d u = (rest_.row(i) - centres_.row(p)).transpose().cast<double>() / h;
      residual -= weights_.weights(i, j) * (rotations[p] * u).transpose();
    }
    for (int j = 0; j < influences; ++j) {
      trhs.row(weights_.parts(i, j)) += weights_.weights(i, j) * residual;
    }
  }
  Eigen::MatrixXd tau = translation_.solve(trhs);

  // Gauss-Newton on the rigid parameters (left rotation increments δ_k and τ_k): the
  // projection above is exact only where the affine fit was; this removes what it lost.
  const int n6 = 6 * num_parts;
  auto residuals = [&](const std::vector<Eigen::Matrix3d>& r, const Eigen::MatrixXd& t,
                       double* energy) {
    *energy = 0;
    for (int i = 0; i < posed.rows(); ++i) {
      Eigen::Vector3d v = -posed.row(i).transpose().cast<double>() / h;
      for (int j = 0; j < influences; ++j) {
        const int p = weights_.parts(i, j);
        const Eigen::Vector3d u = (rest_.row(i) - centres_.row(p)).transpose().cast<double>() / h;
        v += weights_.weights(i, j) * (r[p] * u + t.row(p).transpose());
      }
      *energy += v.squaredNorm();
    }
  };
  double energy = 0;
  residuals(rotations, tau, &energy);
  double damping = 1e-6;
  for (int iteration = 0; iteration < options_.iterations; ++iteration) {
    Eigen::MatrixXd jtj = Eigen::MatrixXd::Zero(n6, n6);
    Eigen::VectorXd jtr = Eigen::VectorXd::Zero(n6);
    std::vector<Eigen::Matrix<double, 3, 6>> blocks(influences);
    for (int i = 0; i < posed.rows(); ++i) {
      Eigen::Vector3d r = -posed.row(i).transpose().cast<double>() / h;
      for (int j = 0; j < influences; ++j) {
        const int p = weights_.parts(i, j);
        const double w = weights_.weights(i, j);
        const Eigen::Vector3d u = (rest_.row(i) - centres_.row(p)).transpose().cast<double>() / h;
        const Eigen::Vector3d ru = rotations[p] * u;
        r += w * (ru + tau.row(p).transpose());
        Eigen::Matrix3d cross;
        cross << 0, -ru.z(), ru.y(), ru.z(), 0, -ru.x(), -ru.y(), ru.x(), 0;
        blocks[j].leftCols<3>() = -w * cross;
        blocks[j].rightCols<3>() = w * Eigen::Matrix3d::Identity();
      }
      for (int j = 0; j < influences; ++j) {
        const int pj = weights_.parts(i, j);
        jtr.segment<6>(6 * pj) += blocks[j].transpose() * r;
        for (int l = 0; l < influences; ++l) {
          jtj.block<6, 6>(6 * pj, 6 * weights_.parts(i, l)) += blocks[j].transpose() * blocks[l];
        }
      }
    }
    const double scale = std::max(jtj.diagonal().maxCoeff(), 1e-30);
    bool improved = false;
    for (int attempt = 0; attempt < 8 && !improved; ++attempt) {
      Eigen::MatrixXd system = jtj;
      system.diagonal().array() += damping * scale;
      const Eigen::VectorXd step = -system.ldlt().solve(jtr);
      std::vector<Eigen::Matrix3d> r2 = rotations;
      Eigen::MatrixXd t2 = tau;
      for (int k = 0; k < num_parts; ++k) {
        const Eigen::Vector3d delta = step.segment<3>(6 * k);
        const double angle = delta.norm();
        if (angle > 0) r2[k] = Eigen::AngleAxisd(angle, delta / angle).toRotationMatrix() * r2[k];
        t2.row(k) += step.segment<3>(6 * k + 3).transpose();
      }
      double e2 = 0;
      residuals(r2, t2, &e2);
      if (e2 < energy) {
        improved = true;
        const double gain = energy - e2;
        rotations = std::move(r2);
        tau = std::move(t2);
        energy = e2;
        damping = std::max(damping / 4, 1e-12);
        if (gain < 1e-14 * posed.rows()) iteration = options_.iterations;
      } else {
        damping *= 16;
      }
    }
    if (!improved) break;
  }

  PartTransforms out;
  out.rotations.resize(num_parts);
  out.translations.resize(num_parts);
  for (int k = 0; k < num_parts; ++k) {
    out.rotations[k] = rotations[k].cast<float>();
    out.translations[k] = (h * tau.row(k).transpose()).cast<float>() - centres_.row(k).transpose();
  }
  return out;
}

}  // namespace rigless
