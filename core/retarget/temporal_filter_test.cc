#include "core/retarget/temporal_filter.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <random>

#include "core/skinning/rotation.h"

namespace rigless {
namespace {

PartTransforms Pose(float angle, float shift, int parts = 3) {
  PartTransforms t = PartTransforms::Identity(parts);
  for (int k = 0; k < parts; ++k) {
    t.rotations[k] = RotationVectorToMatrix(Eigen::Vector3f(angle, 0.5f * angle, 0));
    t.translations[k] = Eigen::Vector3f(shift, -shift, 0.1f * k);
  }
  return t;
}

TEST(PartTransformFilterTest, RejectsSmoothingOutsideRange) {
  EXPECT_FALSE(PartTransformFilter::Create({.smoothing = -0.1f}).ok());
  EXPECT_FALSE(PartTransformFilter::Create({.smoothing = 0.96f}).ok());
  EXPECT_TRUE(PartTransformFilter::Create({.smoothing = 0.95f}).ok());
}

TEST(PartTransformFilterTest, OffAndFirstFramePassThrough) {
  auto off = *PartTransformFilter::Create({.smoothing = 0});
  auto on = *PartTransformFilter::Create({.smoothing = 0.8f});
  const PartTransforms a = Pose(0.3f, 0.2f);
  for (auto* filter : {&off, &on}) {
    const PartTransforms out = *filter->Apply(a);
    EXPECT_TRUE(out.rotations[1].isApprox(a.rotations[1]));
    EXPECT_TRUE(out.translations[2].isApprox(a.translations[2]));
  }
  EXPECT_TRUE(
      (*off.Apply(Pose(1.0f, 1.0f))).translations[0].isApprox(Pose(1.0f, 1.0f).translations[0]));
}

TEST(PartTransformFilterTest, ConvergesToAHeldPoseAndLowersJitter) {
  auto filter = *PartTransformFilter::Create({.smoothing = 0.7f, .speed_scale = 0});
  ASSERT_TRUE(filter.Apply(Pose(0, 0)).ok());
  PartTransforms out;
  for (int i = 0; i < 60; ++i) out = *filter.Apply(Pose(0.5f, 0.3f));
  EXPECT_TRUE(out.rotations[0].isApprox(Pose(0.5f, 0.3f).rotations[0], 1e-4f));
  EXPECT_NEAR(out.translations[0].x(), 0.3f, 1e-4f);

  // Noise around a held pose: the smoothed frame-to-frame change is much smaller.
  filter.Reset();
  std::mt19937 rng(7);
  std::normal_distribution<float> noise(0, 0.02f);
  double raw_jitter = 0, smooth_jitter = 0;
  PartTransforms previous_raw, previous_smooth;
  for (int i = 0; i < 200; ++i) {
    const PartTransforms raw = Pose(0.5f + noise(rng), 0.3f + noise(rng));
    const PartTransforms smooth = *filter.Apply(raw);
    if (i > 0) {
      raw_jitter += (raw.translations[0] - previous_raw.translations[0]).norm();
      smooth_jitter += (smooth.translations[0] - previous_smooth.translations[0]).norm();
    }
    previous_raw = raw;
    previous_smooth = smooth;
  }
  EXPECT_LT(smooth_jitter, 0.5 * raw_jitter);
}

TEST(PartTransformFilterTest, RotationsStayOrthonormal) {
  auto filter = *PartTransformFilter::Create({.smoothing = 0.5f});
  PartTransforms out;
  for (int i = 0; i < 20; ++i) out = *filter.Apply(Pose(0.2f * i, 0));
  const Eigen::Matrix3f r = out.rotations[0];
  EXPECT_TRUE((r * r.transpose()).isApprox(Eigen::Matrix3f::Identity(), 1e-5f));
  EXPECT_NEAR(r.determinant(), 1.0f, 1e-5f);
}

TEST(PartTransformFilterTest, RejectsAChangeOfPartCount) {
  auto filter = *PartTransformFilter::Create({.smoothing = 0.5f});
  ASSERT_TRUE(filter.Apply(Pose(0, 0, 3)).ok());
  EXPECT_FALSE(filter.Apply(Pose(0, 0, 4)).ok());
}

TEST(PartTransformFilterTest, FixedWeightWithoutSpeedScale) {
  auto filter = *PartTransformFilter::Create({.smoothing = 0.6f, .speed_scale = 0});
  EXPECT_FLOAT_EQ(filter.KeepWeight(0), 0.6f);
  EXPECT_FLOAT_EQ(filter.KeepWeight(10), 0.6f);
  ASSERT_TRUE(filter.Apply(Pose(0, 0)).ok());
  EXPECT_NEAR((*filter.Apply(Pose(0, 1.0f))).translations[0].x(), 0.4f, 1e-5f);
}

TEST(PartTransformFilterTest, RejectsABadSpeedScale) {
  EXPECT_FALSE(PartTransformFilter::Create({.smoothing = 0.5f, .speed_scale = -1}).ok());
  EXPECT_FALSE(PartTransformFilter::Create({.smoothing = 0.5f, .speed_scale = NAN}).ok());
}

// What the adaptive weight is for: at equal smoothing of a part at rest, a part in fast
// motion lags far less than under a fixed weight, while noise at rest is smoothed alike.
TEST(PartTransformFilterTest, AdaptiveWeightFollowsFastMotionWithLessLag) {
  auto adaptive = *PartTransformFilter::Create({.smoothing = 0.8f, .speed_scale = 0.004f});
  auto fixed = *PartTransformFilter::Create({.smoothing = 0.8f, .speed_scale = 0});
  EXPECT_FLOAT_EQ(adaptive.KeepWeight(0), 0.8f);
  EXPECT_LT(adaptive.KeepWeight(0.004f), 0.8f);
  EXPECT_LT(adaptive.KeepWeight(0.04f), 0.3f);
  // A ramp of 0.03 height units per frame (a limb swinging): lag after 30 frames.
  float adaptive_lag = 0, fixed_lag = 0;
  for (int i = 0; i <= 30; ++i) {
    const PartTransforms raw = Pose(0, 0.03f * i);
    adaptive_lag = 0.03f * i - (*adaptive.Apply(raw)).translations[0].x();
    fixed_lag = 0.03f * i - (*fixed.Apply(raw)).translations[0].x();
  }
  EXPECT_GT(fixed_lag, 0.1f);  // a fixed 0.8 lags ~4 frames
  EXPECT_LT(adaptive_lag, 0.3f * fixed_lag);

  // Noise well below the speed scale, about a held pose: smoothed almost as hard.
  adaptive.Reset();
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0, 0.0005f);
  double raw_jitter = 0, smooth_jitter = 0;
  PartTransforms previous_raw, previous_smooth;
  for (int i = 0; i < 200; ++i) {
    const PartTransforms raw = Pose(0.5f, 0.3f + noise(rng));
    const PartTransforms smooth = *adaptive.Apply(raw);
    if (i > 0) {
      raw_jitter += std::abs(raw.translations[0].x() - previous_raw.translations[0].x());
      smooth_jitter += std::abs(smooth.translations[0].x() - previous_smooth.translations[0].x());
    }
    previous_raw = raw;
    previous_smooth = smooth;
  }
  EXPECT_LT(smooth_jitter, 0.4 * raw_jitter);
}

}  // namespace
}  // namespace rigless
