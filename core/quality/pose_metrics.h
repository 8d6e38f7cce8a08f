// Per-case pose-transfer metrics (docs/evaluation.md): MVE, PMD and edge error of a
// predicted posed target against its ground truth.
//
// All functions are pure, thread-safe and allocate only their result (EdgeLengthError
// also a temporary edge list). They compute in double precision.
#pragma once

#include <cstdint>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"

namespace rigless {

// The normalising height h of a case: the Y extent (max y − min y) of the target REST
// mesh, in its units. InvalidArgument if the mesh has no vertices, a non-finite
// coordinate or a zero Y extent (every metric would divide by zero).
absl::StatusOr<double> ReferenceHeight(const Vertices& target_rest);

// MVE ×100: mean over vertices of ‖predicted_i − truth_i‖₂ / height, in percent of
// the height. `predicted` and `truth` are N×3 in the same units as `height` (> 0).
// InvalidArgument if the row counts differ, N = 0 or height ≤ 0.
absl::StatusOr<double> MeanVertexErrorPercent(const Vertices& predicted, const Vertices& truth,
                                              double height);

// PMD ×1000: mean over vertices of ‖(predicted_i − b(predicted)) − (truth_i − b(truth))‖² /
// height², where b() is the bounding-box centre of a vertex set, so a global
// translation of the prediction costs nothing. Same shapes and errors as MVE.
absl::StatusOr<double> PointMeshDistanceMilli(const Vertices& predicted, const Vertices& truth,
                                              double height);

// The unique undirected edges of `faces`, each as (a, b) with a < b, sorted. Faces
// with repeated indices contribute only their distinct edges. InvalidArgument if an
// index is negative or ≥ num_vertices (names the face and the index).
absl::StatusOr<std::vector<std::pair<int32_t, int32_t>>> UniqueEdges(const Faces& faces,
                                                                     int num_vertices);

struct EdgeErrorResult {
  // Mean over used edges of | ‖ê‖ − ‖e‖ | / ‖e‖ (a fraction, not a percentage), where
  // e is the edge on the ground truth and ê the same edge on the prediction. 0 when no
  // edge is usable.
  double mean_relative_error = 0.0;
  int64_t edges_used = 0;
  // Edges whose ground-truth length is exactly 0 (coincident vertices) have no
  // relative error; they are skipped and counted here rather than dividing by zero.
  int64_t zero_length_edges_skipped = 0;
};

// Edge error over the unique undirected edges of `faces` (the target's faces; rest
// and posed meshes share them). InvalidArgument on mismatched row counts or bad
// face indices.
absl::StatusOr<EdgeErrorResult> EdgeLengthError(const Faces& faces, const Vertices& predicted,
                                                const Vertices& truth);

// All per-case metrics, in reporting units.
struct PoseMetrics {
  double height = 0.0;       // h: Y extent of the target rest mesh, asset units
  double mve_percent = 0.0;  // MVE ×100
  double pmd_milli = 0.0;    // PMD ×1000
  EdgeErrorResult edge;      // edge error (fraction)
};

// Evaluates one case. `target_rest` gives h and the faces; `predicted` and `truth` are
// the predicted and ground-truth posed target vertices. Every error message starts
// with "case <case_id>: " and names the offending counts, e.g. "case X: prediction has
// 5120 vertices, target has 5121".
absl::StatusOr<PoseMetrics> EvaluatePose(const Mesh& target_rest, const Vertices& predicted,
                                         const Vertices& truth, std::string_view case_id);

}  // namespace rigless
