#include "core/quality/temporal_metrics.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"

namespace rigless {

absl::Status ClipMotionAccumulator::AddFrame(const Vertices& predicted, const Vertices& truth) {
  if (predicted.rows() != truth.rows()) {
    return absl::InvalidArgumentError(absl::StrCat("frame ", frames_, ": prediction has ",
                                                   predicted.rows(), " vertices, truth has ",
                                                   truth.rows()));
  }
  if (truth.rows() == 0) {
    return absl::InvalidArgumentError(absl::StrCat("frame ", frames_, " has no vertices"));
  }
  if (frames_ > 0 && truth.rows() != truth_[0].rows()) {
    return absl::InvalidArgumentError(absl::StrCat("frame ", frames_, " has ", truth.rows(),
                                                   " vertices, frame 0 has ", truth_[0].rows()));
  }
  if (frames_ >= 2) {
    // Slot (frames_ − 1) % 2 holds frame t = frames_ − 1, the other slot t − 1.
    const Vertices& p_mid = predicted_[(frames_ - 1) % 2];
    const Vertices& p_old = predicted_[frames_ % 2];
    const Vertices& g_mid = truth_[(frames_ - 1) % 2];
    const Vertices& g_old = truth_[frames_ % 2];
    for (Eigen::Index i = 0; i < truth.rows(); ++i) {
      const Eigen::RowVector3d a_pred = predicted.row(i).cast<double>() -
                                        2.0 * p_mid.row(i).cast<double>() +
                                        p_old.row(i).cast<double>();
      const Eigen::RowVector3d a_truth = truth.row(i).cast<double>() -
                                         2.0 * g_mid.row(i).cast<double>() +
                                         g_old.row(i).cast<double>();
      error_sum_ += (a_pred - a_truth).norm();
      predicted_sum_ += a_pred.norm();
      truth_sum_ += a_truth.norm();
    }
    samples_ += truth.rows();
  }
  predicted_[frames_ % 2] = predicted;
  truth_[frames_ % 2] = truth;
  ++frames_;
  return absl::OkStatus();
}

absl::StatusOr<ClipMotionMetrics> ClipMotionAccumulator::Result(double height) const {
  if (!(height > 0.0) || !std::isfinite(height)) {
    return absl::InvalidArgumentError(
        absl::StrCat("reference height must be finite and > 0, got ", height));
  }
  ClipMotionMetrics m;
  m.frames = frames_;
  m.samples = samples_;
  if (samples_ == 0) return m;
  const double n = static_cast<double>(samples_);
  m.acceleration_error_percent = 100.0 * error_sum_ / (n * height);
  m.mean_truth_acceleration = truth_sum_ / (n * height);
  if (truth_sum_ > 0.0) m.jitter_ratio = predicted_sum_ / truth_sum_;
  return m;
}

absl::StatusOr<ClipMotionMetrics> EvaluateClipMotion(absl::Span<const Vertices> predicted,
                                                     absl::Span<const Vertices> truth,
                                                     double height) {
  if (predicted.size() != truth.size()) {
    return absl::InvalidArgumentError(absl::StrCat("clip has ", predicted.size(),
                                                   " predicted frames and ", truth.size(),
                                                   " ground-truth frames"));
  }
  ClipMotionAccumulator accumulator;
  for (size_t t = 0; t < truth.size(); ++t) {
    RIGLESS_RETURN_IF_ERROR(accumulator.AddFrame(predicted[t], truth[t]));
  }
  return accumulator.Result(height);
}

}  // namespace rigless
