#include "core/retarget/refine.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/skinning/rotation.h"

namespace rigless {
namespace {

// Rotation vector of R (angle in [0, π]).
Eigen::Vector3d RotationLog(const Eigen::Matrix3f& r) {
  const Eigen::AngleAxisd angle_axis(r.cast<double>());
  return angle_axis.angle() * angle_axis.axis();
}

absl::Status CheckOptions(const RefineOptions& options) {
  if (options.iterations < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("RefineOptions.iterations is ", options.iterations, "; allowed 0 or more"));
  }
  if (!std::isfinite(options.edge_weight) || options.edge_weight < 0) {
    return absl::InvalidArgumentError(absl::StrCat("RefineOptions.edge_weight is ",
                                                   options.edge_weight, "; allowed finite >= 0"));
  }
  if (!std::isfinite(options.prior_weight) || options.prior_weight < 0) {
    return absl::InvalidArgumentError(absl::StrCat("RefineOptions.prior_weight is ",
                                                   options.prior_weight, "; allowed finite >= 0"));
  }
  if (options.hessian_influences < 1 || options.hessian_influences > kMaxInfluences) {
    return absl::InvalidArgumentError(absl::StrCat("RefineOptions.hessian_influences is ",
                                                   options.hessian_influences, "; allowed 1..",
                                                   kMaxInfluences));
  }
  if (!std::isfinite(options.damping) || options.damping <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("RefineOptions.damping is ", options.damping, "; allowed finite > 0"));
  }
  return absl::OkStatus();
}

// Prior term Σ_k |t_k − t̂_k|² + |Log(R_k R̂_kᵀ)|² (unweighted); adds
// 2·weight·[Δt_k, φ_k] to `gradient` when non-null. With R_k = Exp(δ) Exp(φ_k) R̂_k,
// ∂|Log(Exp(δ) Exp(φ))|²/∂δ at 0 is 2 J_l⁻¹(φ)ᵀ φ = 2φ exactly.
double Prior(const PartTransforms& current, const PartTransforms& initial, double weight,
             Eigen::VectorXd* gradient) {
  double sum = 0;
  for (int k = 0; k < current.num_parts(); ++k) {
    const Eigen::Vector3d dt = (current.translations[k] - initial.translations[k]).cast<double>();
    const Eigen::Vector3d phi =
        RotationLog(current.rotations[k] * initial.rotations[k].transpose());
    sum += dt.squaredNorm() + phi.squaredNorm();
    if (gradient != nullptr) {
      gradient->segment<3>(6 * k) += 2 * weight * dt;
      gradient->segment<3>(6 * k + 3) += 2 * weight * phi;
    }
  }
  return sum;
}

PartTransforms Step(const PartTransforms& current, const Eigen::VectorXd& delta) {
  PartTransforms next = current;
  for (int k = 0; k < current.num_parts(); ++k) {
    next.translations[k] += delta.segment<3>(6 * k).cast<float>();
    next.rotations[k] =
        RotationVectorToMatrix(delta.segment<3>(6 * k + 3).cast<float>()) * current.rotations[k];
  }
  return next;
}

}  // namespace

absl::StatusOr<RefineProblem> RefineProblem::Create(const Vertices& rest, const Faces& faces,
                                                    const SparseWeights& weights,
                                                    const PartCentres& centres) {
  const int n = static_cast<int>(rest.rows());
  if (weights.num_vertices() != n || weights.weights.rows() != n ||
      weights.weights.cols() != weights.influences()) {
    return absl::InvalidArgumentError(
        absl::StrCat("refinement weights are ", weights.parts.rows(), "x", weights.parts.cols(),
                     " indices and ", weights.weights.rows(), "x", weights.weights.cols(),
                     " weights but the mesh has ", n, " vertices"));
  }
  if (weights.num_parts != centres.rows()) {
    return absl::InvalidArgumentError(absl::StrCat("refinement weights have ", weights.num_parts,
                                                   " parts but there are ", centres.rows(),
                                                   " part centres"));
  }
  if (weights.parts.size() > 0 &&
      (weights.parts.minCoeff() < 0 || weights.parts.maxCoeff() >= weights.num_parts)) {
    return absl::InvalidArgumentError(
        absl::StrCat("refinement weights reference parts outside [0, ", weights.num_parts, ")"));
  }
  RefineProblem problem;
  problem.edges_.reserve(static_cast<size_t>(faces.rows()) * 3);
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int32_t a = faces(f, c);
      const int32_t b = faces(f, (c + 1) % 3);
      if (a < 0 || a >= n || b < 0 || b >= n) {
        return absl::InvalidArgumentError(
            absl::StrCat("refinement mesh face ", f, " has a vertex index outside [0, ", n, ")"));
      }
      if (a != b) problem.edges_.push_back({std::min(a, b), std::max(a, b)});
    }
  }
  std::sort(problem.edges_.begin(), problem.edges_.end());
  problem.edges_.erase(std::unique(problem.edges_.begin(), problem.edges_.end()),
                       problem.edges_.end());
  problem.rest_squared_.reserve(problem.edges_.size());
  double sum = 0;
  for (const auto& [i, j] : problem.edges_) {
    const float squared = (rest.row(i) - rest.row(j)).squaredNorm();
    problem.rest_squared_.push_back(squared);
    sum += squared;
  }
  // A mesh whose edges all have zero length has no shape to preserve; any
  // positive scale then gives r_e = 0 at the rest pose.
  const double mean =
      problem.edges_.empty() ? 0.0 : sum / static_cast<double>(problem.edges_.size());
  problem.inverse_scale_ = mean > 0 ? 1.0 / mean : 1.0;
  problem.rest_ = rest;
  problem.weights_ = weights;
  problem.centres_ = centres;
  return problem;
}

double RefineProblem::EdgeResiduals(const Vertices& posed, std::vector<double>* residuals) const {
  residuals->resize(edges_.size());
  double sum = 0;
  for (size_t e = 0; e < edges_.size(); ++e) {
    const auto [i, j] = edges_[e];
    const double squared = (posed.row(i) - posed.row(j)).cast<double>().squaredNorm();
    const double r = (squared - rest_squared_[e]) * inverse_scale_;
    (*residuals)[e] = r;
    sum += r * r;
  }
  return edges_.empty() ? 0.0 : sum / static_cast<double>(edges_.size());
}

double RefineProblem::Objective(const PartTransforms& current, const PartTransforms& initial,
                                const RefineOptions& options, Eigen::VectorXd* gradient,
                                double* edge_term) const {
  const int num_parts = this->num_parts();
  Vertices posed;
  // Shapes were checked by Create and the preconditions; LbsTopK cannot fail.
  LbsTopK(rest_, weights_, centres_, current, &posed).IgnoreError();
  std::vector<double> residuals;
  const double edges = EdgeResiduals(posed, &residuals);
  if (edge_term != nullptr) *edge_term = edges;
  if (gradient != nullptr) gradient->setZero(6 * num_parts);

  if (gradient != nullptr && !edges_.empty()) {
    // ∂E/∂v_i per vertex, then through LBS to each part's (t_k, δ_k).
    const double factor =
        options.edge_weight * 2.0 / static_cast<double>(edges_.size()) * 2.0 * inverse_scale_;
    Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> per_vertex =
        Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>::Zero(rest_.rows(), 3);
    for (size_t e = 0; e < edges_.size(); ++e) {
      const auto [i, j] = edges_[e];
      const Eigen::RowVector3d d = (posed.row(i) - posed.row(j)).cast<double>();
      per_vertex.row(i) += factor * residuals[e] * d;
      per_vertex.row(j) -= factor * residuals[e] * d;
    }
    for (Eigen::Index i = 0; i < rest_.rows(); ++i) {
      const Eigen::Vector3d g = per_vertex.row(i).transpose();
      for (int j = 0; j < weights_.influences(); ++j) {
        const int p = weights_.parts(i, j);
        const double w = weights_.weights(i, j);
        const Eigen::Vector3d a =
            (current.rotations[p] * (rest_.row(i) - centres_.row(p)).transpose()).cast<double>();
        gradient->segment<3>(6 * p) += w * g;
        gradient->segment<3>(6 * p + 3) += w * a.cross(g);
      }
    }
  }
  const double prior = Prior(current, initial, options.prior_weight, gradient);
  return options.edge_weight * edges + options.prior_weight * prior;
}

void RefineProblem::EdgeNormalEquations(const PartTransforms& current, const Vertices& posed,
                                        double scale, int influences, Eigen::MatrixXf* h) const {
  const int k = weights_.influences();
  // Rotated rest offsets a_ij = R_p (v̄_i − C_p) of every influence, once.
  std::vector<Eigen::Vector3f> offsets(static_cast<size_t>(rest_.rows()) * k);
  for (Eigen::Index i = 0; i < rest_.rows(); ++i) {
    for (int j = 0; j < k; ++j) {
      const int p = weights_.parts(i, j);
      offsets[i * k + j] = current.rotations[p] * (rest_.row(i) - centres_.row(p)).transpose();
    }
  }
  // Row of the Jacobian of r_e for part p: 2/L² [c_p d, A_p × d] with
  // c_p = Σ ±w and A_p = Σ ±w a over the influences of p at the edge's two ends.
  std::vector<int> parts;
  std::vector<double> coefficient;
  // Part reached through one of the first `influences` influences of an end:
  // only pairs of those get cross blocks, every part its diagonal block, so
  // that every direction keeps its own curvature.
  std::vector<char> major;
  std::vector<Eigen::Vector3d> moment;
  std::vector<Eigen::Matrix<float, 6, 1>> rows, scaled_rows;
  for (size_t e = 0; e < edges_.size(); ++e) {
    const auto [i0, i1] = edges_[e];
    parts.clear();
    major.clear();
    coefficient.clear();
    moment.clear();
    for (int end = 0; end < 2; ++end) {
      const int32_t i = end == 0 ? i0 : i1;
      const double sign = end == 0 ? 1.0 : -1.0;
      for (int j = 0; j < k; ++j) {
        const int p = weights_.parts(i, j);
        const double w = sign * weights_.weights(i, j);
        if (w == 0) continue;
        const auto it = std::find(parts.begin(), parts.end(), p);
        const size_t slot = static_cast<size_t>(it - parts.begin());
        if (it == parts.end()) {
          parts.push_back(p);
          coefficient.push_back(0);
          major.push_back(false);
          moment.emplace_back(Eigen::Vector3d::Zero());
        }
        if (j < influences) major[slot] = true;
        coefficient[slot] += w;
        moment[slot] += w * offsets[i * k + j].cast<double>();
      }
    }
    const Eigen::Vector3d d = (posed.row(i0) - posed.row(i1)).cast<double>().transpose();
    const size_t m = parts.size();
    rows.resize(m);
    scaled_rows.resize(m);
    for (size_t u = 0; u < m; ++u) {
      Eigen::Matrix<double, 6, 1> row;
      row.head<3>() = 2 * inverse_scale_ * coefficient[u] * d;
      row.tail<3>() = 2 * inverse_scale_ * moment[u].cross(d);
      rows[u] = row.cast<float>();
      scaled_rows[u] = (scale * row).cast<float>();
    }
    for (size_t u = 0; u < m; ++u) {
      for (size_t v = 0; v < m; ++v) {
        // Lower triangle only (block row ≥ block column); the diagonal block in full.
        if (parts[u] < parts[v] || (u != v && !(major[u] && major[v]))) continue;
        h->block<6, 6>(6 * parts[u], 6 * parts[v]).noalias() +=
            scaled_rows[u] * rows[v].transpose();
      }
    }
  }
}

absl::StatusOr<PartTransforms> RefineProblem::Refine(const PartTransforms& initial,
                                                     const RefineOptions& options,
                                                     RefineReport* report) const {
  RIGLESS_RETURN_IF_ERROR(CheckOptions(options));
  const int num_parts = this->num_parts();
  if (initial.num_parts() != num_parts ||
      static_cast<int>(initial.translations.size()) != num_parts) {
    return absl::InvalidArgumentError(absl::StrCat("refinement got ", initial.num_parts(),
                                                   " part transforms for ", num_parts, " parts"));
  }
  RefineReport local_report;
  RefineReport& out = report != nullptr ? *report : local_report;
  out = RefineReport{};

  PartTransforms current = initial;
  double edge_term = 0;
  double objective = Objective(current, initial, options, nullptr, &edge_term);
  out.initial_objective = out.final_objective = objective;
  out.initial_edge_term = out.final_edge_term = edge_term;

  const int unknowns = 6 * num_parts;
  const double edge_scale =
      edges_.empty() ? 0.0 : options.edge_weight * 2.0 / static_cast<double>(edges_.size());
  double damping = options.damping;
  Eigen::MatrixXf h(unknowns, unknowns);
  Eigen::VectorXd gradient(unknowns);
  Eigen::VectorXf diagonal(unknowns);
  // Single precision for the 6K×6K system: half the memory traffic of double
  // (it dominates the cost), and a slightly inexact step is still checked
  // against E before it is taken.
  Eigen::MatrixXf damped(unknowns, unknowns);
  Eigen::LLT<Eigen::MatrixXf, Eigen::Lower> llt(unknowns);
  bool linearised = false;  // h and gradient describe `current`
  for (int iteration = 0; iteration < options.iterations; ++iteration) {
    if (!linearised) {
      Vertices posed;
      LbsTopK(rest_, weights_, centres_, current, &posed).IgnoreError();
      Objective(current, initial, options, &gradient);
      h.setZero();
      EdgeNormalEquations(current, posed, edge_scale, options.hessian_influences, &h);
      h.diagonal().array() += 2.0f * options.prior_weight;
      // Parts no vertex uses have zero rows without a prior; the floor keeps
      // the damped matrix positive definite.
      const float floor = std::max(1e-12f, 1e-7f * h.diagonal().maxCoeff());
      diagonal = h.diagonal().cwiseMax(floor);
      linearised = true;
    }
    ++out.iterations;
    damped = h;
    damped.diagonal() += static_cast<float>(damping) * diagonal;
    llt.compute(damped);
    if (llt.info() != Eigen::Success) {
      damping *= 4;
      continue;
    }
    const Eigen::VectorXd delta = -llt.solve(gradient.cast<float>()).cast<double>();
    // The model decrease −gᵀΔ − ½ΔᵀHΔ ≥ −½gᵀΔ; below round-off of E there is
    // nothing left to gain.
    const double predicted = -0.5 * gradient.dot(delta);
    if (!(predicted > 1e-12 * std::max(1.0, objective))) break;
    PartTransforms trial = Step(current, delta);
    double trial_edge_term = 0;
    const double trial_objective = Objective(trial, initial, options, nullptr, &trial_edge_term);
    if (trial_objective < objective) {
      current = std::move(trial);
      objective = trial_objective;
      edge_term = trial_edge_term;
      ++out.accepted_steps;
      damping /= 3;
      linearised = false;
    } else {
      damping *= 4;
    }
  }
  out.final_objective = objective;
  out.final_edge_term = edge_term;
  return current;
}

absl::StatusOr<PartTransforms> RefinePartTransforms(const Vertices& rest, const Faces& faces,
                                                    const SparseWeights& weights,
                                                    const PartCentres& centres,
                                                    const PartTransforms& initial,
                                                    const RefineOptions& options,
                                                    RefineReport* report) {
  RIGLESS_ASSIGN_OR_RETURN(RefineProblem problem,
                           RefineProblem::Create(rest, faces, weights, centres));
  return problem.Refine(initial, options, report);
}

}  // namespace rigless
