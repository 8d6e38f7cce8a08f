#include "core/retarget/temporal_filter.h"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace rigless {
namespace {

// A rotation change of θ radians counts as the motion of a point 0.1 height units from the
// part's centre: parts are about that size on a normalised (height 1) character.
constexpr float kRotationRadius = 0.1f;
// Weight of the newest raw speed in the smoothed speed estimate: a speed estimate that
// itself jitters would make the smoothing weight jitter.
constexpr float kSpeedWeight = 0.5f;

// The weight of the previous value of a first-order low-pass filter with cutoff `cutoff`
// (cycles per frame), sampled once per frame: α = 1 / (1 + 1 / (2π·cutoff)), keep = 1 − α.
float KeepForCutoff(float cutoff) {
  const float alpha = 1.0f / (1.0f + 1.0f / (2.0f * std::numbers::pi_v<float> * cutoff));
  return 1.0f - alpha;
}

// Inverse of KeepForCutoff.
float CutoffForKeep(float keep) {
  return (1.0f - keep) / (2.0f * std::numbers::pi_v<float> * keep);
}

}  // namespace

absl::StatusOr<PartTransformFilter> PartTransformFilter::Create(
    const TemporalFilterOptions& options) {
  if (!(options.smoothing >= 0 && options.smoothing <= 0.95f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("temporal smoothing is ", options.smoothing, "; it must be in [0, 0.95]"));
  }
  if (!(options.speed_scale >= 0 && std::isfinite(options.speed_scale))) {
    return absl::InvalidArgumentError(
        absl::StrCat("temporal filter speed_scale is ", options.speed_scale, "; it must be >= 0"));
  }
  return PartTransformFilter(options);
}

float PartTransformFilter::KeepWeight(float speed) const {
  if (options_.smoothing == 0) return 0;
  if (options_.speed_scale == 0) return options_.smoothing;
  // The cutoff grows linearly with speed from its value at rest: 1€ filter.
  const float cutoff = CutoffForKeep(options_.smoothing) * (1.0f + speed / options_.speed_scale);
  return KeepForCutoff(cutoff);
}

absl::StatusOr<PartTransforms> PartTransformFilter::Apply(const PartTransforms& frame) {
  if (options_.smoothing == 0) return frame;
  if (!previous_.has_value()) {
    previous_ = frame;
    speed_.assign(frame.num_parts(), 0.0f);
    return frame;
  }
  if (previous_->num_parts() != frame.num_parts()) {
    return absl::InvalidArgumentError(absl::StrCat("temporal filter: frame has ", frame.num_parts(),
                                                   " parts, the previous had ",
                                                   previous_->num_parts()));
  }
  PartTransforms& out = *previous_;
  for (int k = 0; k < frame.num_parts(); ++k) {
    const Eigen::Quaternionf previous(out.rotations[k]);
    const Eigen::Quaternionf current(frame.rotations[k]);
    const float raw_speed = (frame.translations[k] - out.translations[k]).norm() +
                            kRotationRadius * previous.angularDistance(current);
    speed_[k] = kSpeedWeight * raw_speed + (1 - kSpeedWeight) * speed_[k];
    const float keep = KeepWeight(speed_[k]);
    out.translations[k] = keep * out.translations[k] + (1 - keep) * frame.translations[k];
    // slerp takes the shorter arc, so the sign ambiguity of quaternions cannot flip a part.
    out.rotations[k] = previous.slerp(1 - keep, current).normalized().toRotationMatrix();
  }
  return out;
}

}  // namespace rigless
