// Temporal smoothing of predicted part transforms across the frames of a stream.
//
// Per-frame pose transfer is memoryless, so small changes of the source give small but
// uncorrelated changes of T̂: the result jitters on sequences (the paper's own videos
// show it). Exponential smoothing of each part's transform — translation lerp, rotation
// slerp towards the previous smoothed value — removes most of that jitter for a lag of
// about α/(1−α) frames. Off by default; docs/service.md measures the trade-off.
#pragma once

#include <optional>

#include "absl/status/statusor.h"
#include "core/skinning/articulation.h"

namespace rigless {

struct TemporalFilterOptions {
  // Weight of the previous smoothed transform, 0 (off: output = input) .. 0.95.
  // Default 0. Larger is smoother and lags more.
  float smoothing = 0;
};

// State of one stream; not thread-safe (a stream's frames run one at a time).
class PartTransformFilter {
 public:
  // Errors: InvalidArgument if smoothing is outside [0, 0.95] (names the field).
  static absl::StatusOr<PartTransformFilter> Create(const TemporalFilterOptions& options);

  // Smoothed transforms of the next frame; the first frame passes unchanged.
  // Errors: InvalidArgument if the part count differs from the previous frame's.
  absl::StatusOr<PartTransforms> Apply(const PartTransforms& frame);

  // Forgets the history (e.g. a stream resumed after a gap).
  void Reset() { previous_.reset(); }

 private:
  explicit PartTransformFilter(float smoothing) : smoothing_(smoothing) {}
  float smoothing_;
  std::optional<PartTransforms> previous_;
};

}  // namespace rigless
