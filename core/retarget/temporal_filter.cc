#include "core/retarget/temporal_filter.h"

#include <Eigen/Geometry>

#include "absl/strings/str_cat.h"

namespace rigless {

absl::StatusOr<PartTransformFilter> PartTransformFilter::Create(
    const TemporalFilterOptions& options) {
  if (!(options.smoothing >= 0 && options.smoothing <= 0.95f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("temporal smoothing is ", options.smoothing, "; it must be in [0, 0.95]"));
  }
  return PartTransformFilter(options.smoothing);
}

absl::StatusOr<PartTransforms> PartTransformFilter::Apply(const PartTransforms& frame) {
  if (smoothing_ == 0) return frame;
  if (!previous_.has_value()) {
    previous_ = frame;
    return frame;
  }
  if (previous_->num_parts() != frame.num_parts()) {
    return absl::InvalidArgumentError(absl::StrCat("temporal filter: frame has ", frame.num_parts(),
                                                   " parts, the previous had ",
                                                   previous_->num_parts()));
  }
  PartTransforms& out = *previous_;
  const float keep = smoothing_;
  for (int k = 0; k < frame.num_parts(); ++k) {
    out.translations[k] = keep * out.translations[k] + (1 - keep) * frame.translations[k];
    // slerp takes the shorter arc, so the sign ambiguity of quaternions cannot flip a part.
    const Eigen::Quaternionf previous(out.rotations[k]);
    const Eigen::Quaternionf current(frame.rotations[k]);
    out.rotations[k] = previous.slerp(1 - keep, current).normalized().toRotationMatrix();
  }
  return out;
}

}  // namespace rigless
