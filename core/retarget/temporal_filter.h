// Temporal smoothing of predicted part transforms across the frames of a stream.
//
// Per-frame pose transfer is memoryless, so small changes of the source give small but
// uncorrelated changes of T̂: the result jitters on sequences (the paper's own videos
// show it). Each part's transform is smoothed towards its previous smoothed value
// (translation lerp, rotation slerp) with a weight that adapts to how fast the part moves,
// the idea of the "1€ filter" (Casiez et al., CHI 2012): a part that holds still is smoothed
// hard (its changes are noise), a part that moves fast is followed closely (smoothing it
// would only make it lag). A fixed weight either shakes or lags; docs/evaluation.md
// measures both on clips. Off by default.
#pragma once

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "core/skinning/articulation.h"

namespace rigless {

struct TemporalFilterOptions {
  // Weight of the previous smoothed transform for a part at rest, 0 (off: output = input)
  // .. 0.95. Default 0. Larger is smoother.
  float smoothing = 0;
  // Speed at which a part's smoothing cutoff doubles, in units of the mesh height per
  // frame (a part's speed: its translation change plus 0.1 × its rotation change in
  // radians, i.e. a point a tenth of the height from its centre). The weight of the
  // previous value falls as the part speeds up, so fast motion does not lag. 0 = a fixed
  // weight (plain exponential smoothing). Default 0.
  float speed_scale = 0;
};

// State of one stream; not thread-safe (a stream's frames run one at a time).
class PartTransformFilter {
 public:
  // Errors: InvalidArgument if smoothing is outside [0, 0.95] or speed_scale is negative
  // or not finite (names the field).
  static absl::StatusOr<PartTransformFilter> Create(const TemporalFilterOptions& options);

  // Smoothed transforms of the next frame; the first frame passes unchanged.
  // Errors: InvalidArgument if the part count differs from the previous frame's.
  absl::StatusOr<PartTransforms> Apply(const PartTransforms& frame);

  // Forgets the history (e.g. a stream resumed after a gap).
  void Reset() {
    previous_.reset();
    speed_.clear();
  }

  // The weight of the previous value for a part moving at `speed` (height units per
  // frame): smoothing at rest, falling towards 0 as speed grows (exposed for tests).
  float KeepWeight(float speed) const;

 private:
  explicit PartTransformFilter(const TemporalFilterOptions& options) : options_(options) {}
  TemporalFilterOptions options_;
  std::optional<PartTransforms> previous_;
  std::vector<float> speed_;  // per part: smoothed speed estimate
};

}  // namespace rigless
