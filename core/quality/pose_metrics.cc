#include "core/quality/pose_metrics.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"

namespace rigless {
namespace {

absl::Status CheckPair(const Vertices& predicted, const Vertices& truth, double height) {
  if (predicted.rows() != truth.rows()) {
    return absl::InvalidArgumentError(
        absl::StrCat("prediction has ", predicted.rows(), " vertices, target has ", truth.rows()));
  }
  if (truth.rows() == 0) return absl::InvalidArgumentError("target has no vertices");
  if (!(height > 0.0) || !std::isfinite(height)) {
    return absl::InvalidArgumentError(
        absl::StrCat("reference height must be finite and > 0, got ", height));
  }
  return absl::OkStatus();
}

Eigen::Vector3d BoxCentre(const Vertices& v) {
  const Eigen::Vector3d lo = v.colwise().minCoeff().cast<double>().transpose();
  const Eigen::Vector3d hi = v.colwise().maxCoeff().cast<double>().transpose();
  return 0.5 * (lo + hi);
}

}  // namespace

absl::StatusOr<double> ReferenceHeight(const Vertices& target_rest) {
  if (target_rest.rows() == 0)
    return absl::InvalidArgumentError("target rest mesh has no vertices");
  if (!target_rest.allFinite()) {
    return absl::InvalidArgumentError("target rest mesh has a non-finite coordinate");
  }
  const double height = static_cast<double>(target_rest.col(1).maxCoeff()) -
                        static_cast<double>(target_rest.col(1).minCoeff());
  if (!(height > 0.0)) {
    return absl::InvalidArgumentError(
        "target rest mesh has zero Y extent: the metrics are normalised by its height");
  }
  return height;
}

absl::StatusOr<double> MeanVertexErrorPercent(const Vertices& predicted, const Vertices& truth,
                                              double height) {
  RIGLESS_RETURN_IF_ERROR(CheckPair(predicted, truth, height));
  double sum = 0.0;
  for (Eigen::Index i = 0; i < truth.rows(); ++i) {
    sum += (predicted.row(i).cast<double>() - truth.row(i).cast<double>()).norm();
  }
  return 100.0 * sum / (static_cast<double>(truth.rows()) * height);
}

absl::StatusOr<double> PointMeshDistanceMilli(const Vertices& predicted, const Vertices& truth,
                                              double height) {
  RIGLESS_RETURN_IF_ERROR(CheckPair(predicted, truth, height));
  // Subtracting the box centres once is the same as centring both meshes.
  const Eigen::RowVector3d shift = (BoxCentre(predicted) - BoxCentre(truth)).transpose();
  double sum = 0.0;
  for (Eigen::Index i = 0; i < truth.rows(); ++i) {
    sum += (predicted.row(i).cast<double>() - truth.row(i).cast<double>() - shift).squaredNorm();
  }
  return 1000.0 * sum / (static_cast<double>(truth.rows()) * height * height);
}

absl::StatusOr<std::vector<std::pair<int32_t, int32_t>>> UniqueEdges(const Faces& faces,
                                                                     int num_vertices) {
  std::vector<std::pair<int32_t, int32_t>> edges;
  edges.reserve(static_cast<size_t>(faces.rows()) * 3);
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int32_t a = faces(f, c);
      if (a < 0 || a >= num_vertices) {
        return absl::InvalidArgumentError(absl::StrCat("face ", f, " has vertex index ", a,
                                                       ", mesh has ", num_vertices, " vertices"));
      }
      const int32_t b = faces(f, (c + 1) % 3);
      if (a != b) edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  return edges;
}

absl::StatusOr<EdgeErrorResult> EdgeLengthError(const Faces& faces, const Vertices& predicted,
                                                const Vertices& truth) {
  if (predicted.rows() != truth.rows()) {
    return absl::InvalidArgumentError(
        absl::StrCat("prediction has ", predicted.rows(), " vertices, target has ", truth.rows()));
  }
  RIGLESS_ASSIGN_OR_RETURN(const auto edges, UniqueEdges(faces, static_cast<int>(truth.rows())));
  EdgeErrorResult result;
  double sum = 0.0;
  for (const auto& [a, b] : edges) {
    const double gt = (truth.row(a).cast<double>() - truth.row(b).cast<double>()).norm();
    if (gt == 0.0) {
      ++result.zero_length_edges_skipped;
      continue;
    }
    const double pred = (predicted.row(a).cast<double>() - predicted.row(b).cast<double>()).norm();
    sum += std::abs(pred - gt) / gt;
    ++result.edges_used;
  }
  if (result.edges_used > 0) result.mean_relative_error = sum / result.edges_used;
  return result;
}

absl::StatusOr<PoseMetrics> EvaluatePose(const Mesh& target_rest, const Vertices& predicted,
                                         const Vertices& truth, std::string_view case_id) {
  const auto with_case = [&](const absl::Status& status) {
    return absl::Status(status.code(),
                        absl::StrCat("case ", absl::string_view(case_id.data(), case_id.size()),
                                     ": ", status.message()));
  };
  if (truth.rows() != target_rest.vertices.rows()) {
    return with_case(absl::InvalidArgumentError(absl::StrCat("ground truth has ", truth.rows(),
                                                             " vertices, target rest has ",
                                                             target_rest.vertices.rows())));
  }
  if (!predicted.allFinite()) {
    return with_case(absl::InvalidArgumentError("prediction has a non-finite coordinate"));
  }
  PoseMetrics metrics;
  absl::StatusOr<double> height = ReferenceHeight(target_rest.vertices);
  if (!height.ok()) return with_case(height.status());
  metrics.height = *height;
  absl::StatusOr<double> mve = MeanVertexErrorPercent(predicted, truth, metrics.height);
  if (!mve.ok()) return with_case(mve.status());
  metrics.mve_percent = *mve;
  absl::StatusOr<double> pmd = PointMeshDistanceMilli(predicted, truth, metrics.height);
  if (!pmd.ok()) return with_case(pmd.status());
  metrics.pmd_milli = *pmd;
  absl::StatusOr<EdgeErrorResult> edge = EdgeLengthError(target_rest.faces, predicted, truth);
  if (!edge.ok()) return with_case(edge.status());
  metrics.edge = *edge;
  return metrics;
}

}  // namespace rigless
