// Temporal-stability metrics of a predicted clip against its ground truth
// (docs/evaluation.md, "Clip sequences"): acceleration error and jitter ratio,
// from the second differences a[t] = p[t+1] − 2 p[t] + p[t−1], t = 1..n−2.
//
//   acceleration error ×100 = mean over t and vertices of ‖a_pred − a_truth‖₂ / h × 100
//   jitter ratio            = mean ‖a_pred‖₂ / mean ‖a_truth‖₂   (1: as smooth as the truth)
//
// h is the case's reference height (Y extent of the target rest mesh,
// ReferenceHeight in pose_metrics.h). Sums in double precision.
#pragma once

#include <cstdint>
#include <optional>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/geometry/mesh.h"

namespace rigless {

struct ClipMotionMetrics {
  int frames = 0;                           // frames added
  int64_t samples = 0;                      // (n − 2) × N second differences averaged
  double acceleration_error_percent = 0.0;  // ×100 of the height; 0 when samples = 0
  // nullopt when the ground truth never accelerates (its mean ‖a‖ is 0) or samples = 0.
  std::optional<double> jitter_ratio;
  double mean_truth_acceleration = 0.0;  // mean ‖a_truth‖ / h (×1), for context
};

// Streams a clip frame by frame, keeping only the last two frames of each
// side: memory is O(N), not O(frames × N). Not thread-safe.
class ClipMotionAccumulator {
 public:
  // Adds frame t (N×3 each, same units as the height given to Result). Every
  // frame must have the vertex count of the first. Errors: InvalidArgument if
  // predicted and truth differ in rows, a frame has no vertices or a different
  // count from the first frame (the message gives the frame index and counts).
  absl::Status AddFrame(const Vertices& predicted, const Vertices& truth);

  // The metrics over the frames added so far. Errors: InvalidArgument if
  // height is not finite and > 0.
  absl::StatusOr<ClipMotionMetrics> Result(double height) const;

 private:
  int frames_ = 0;
  Vertices predicted_[2];  // frames t−2 and t−1 (ring of two, by frames_ parity)
  Vertices truth_[2];
  int64_t samples_ = 0;
  double error_sum_ = 0.0;      // Σ ‖a_pred − a_truth‖
  double predicted_sum_ = 0.0;  // Σ ‖a_pred‖
  double truth_sum_ = 0.0;      // Σ ‖a_truth‖
};

// The whole clip at once (frames in order); the same numbers as feeding the
// accumulator frame by frame. Errors: as AddFrame and Result, and InvalidArgument
// if the two spans differ in length.
absl::StatusOr<ClipMotionMetrics> EvaluateClipMotion(absl::Span<const Vertices> predicted,
                                                     absl::Span<const Vertices> truth,
                                                     double height);

}  // namespace rigless
