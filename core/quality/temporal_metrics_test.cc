#include "core/quality/temporal_metrics.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <vector>

namespace rigless {
namespace {

using ::testing::HasSubstr;

// Two vertices; vertex 0 at x = f(t), vertex 1 fixed at (0, 1, 0).
Vertices Frame(float x) {
  Vertices v(2, 3);
  v << x, 0, 0,  //
      0, 1, 0;
  return v;
}

TEST(ClipMotionTest, HandComputedAccelerationErrorAndJitter) {
  // Truth: x = t² (second difference 2 for vertex 0, 0 for vertex 1).
  // Prediction: x = t² + (−1)^t (second difference 2 ± 4).
  std::vector<Vertices> truth, predicted;
  for (int t = 0; t < 4; ++t) {
    truth.push_back(Frame(static_cast<float>(t * t)));
    predicted.push_back(Frame(static_cast<float>(t * t + (t % 2 == 0 ? 1 : -1))));
  }
  // Predicted x = 1, 0, 5, 8: a_pred = 5 − 0 + 1 = 6 at t = 1 and 8 − 10 + 0 = −2 at t = 2.
  // |a_pred − a_truth| = 4 at both t for vertex 0, 0 for vertex 1: mean 2 over 4 samples.
  // h = 2: error ×100 = 2 / 2 × 100 = 100. Jitter = (6 + 2) / (2 + 2) = 2.
  auto m = EvaluateClipMotion(predicted, truth, 2.0);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->frames, 4);
  EXPECT_EQ(m->samples, 4);
  EXPECT_NEAR(m->acceleration_error_percent, 100.0, 1e-9);
  ASSERT_TRUE(m->jitter_ratio.has_value());
  EXPECT_NEAR(*m->jitter_ratio, 2.0, 1e-9);
  EXPECT_NEAR(m->mean_truth_acceleration, 1.0 / 2.0, 1e-9);  // mean |a| = 1, / h
}

TEST(ClipMotionTest, PerfectPredictionScoresZeroAndOne) {
  std::vector<Vertices> truth;
  for (int t = 0; t < 5; ++t) truth.push_back(Frame(0.1f * static_cast<float>(t * t)));
  auto m = EvaluateClipMotion(truth, truth, 1.0);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->acceleration_error_percent, 0.0);
  EXPECT_NEAR(*m->jitter_ratio, 1.0, 1e-12);
}

TEST(ClipMotionTest, ConstantVelocityHasNoAccelerationAndStaticTruthNoRatio) {
  std::vector<Vertices> truth(3, Frame(0)), predicted;
  for (int t = 0; t < 3; ++t) predicted.push_back(Frame(static_cast<float>(t)));
  auto m = EvaluateClipMotion(predicted, truth, 1.0);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->acceleration_error_percent, 0.0);  // a straight line at constant speed
  EXPECT_FALSE(m->jitter_ratio.has_value());      // the truth never moves: 0/0
}

TEST(ClipMotionTest, TooShortClipsHaveNoSamples) {
  std::vector<Vertices> two(2, Frame(0));
  auto m = EvaluateClipMotion(two, two, 1.0);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->samples, 0);
  EXPECT_FALSE(m->jitter_ratio.has_value());
}

TEST(ClipMotionTest, MismatchedFramesAreNamed) {
  ClipMotionAccumulator accumulator;
  ASSERT_TRUE(accumulator.AddFrame(Frame(0), Frame(0)).ok());
  const absl::Status status = accumulator.AddFrame(Frame(0).topRows(1), Frame(0).topRows(1));
  EXPECT_THAT(status.message(), HasSubstr("frame 1 has 1 vertices, frame 0 has 2"));
  EXPECT_THAT(accumulator.AddFrame(Frame(0), Frame(0).topRows(1)).message(),
              HasSubstr("prediction has 2 vertices, truth has 1"));
  EXPECT_FALSE(accumulator.Result(0.0).ok());
  std::vector<Vertices> one(1, Frame(0));
  EXPECT_FALSE(EvaluateClipMotion(one, {}, 1.0).ok());
}

}  // namespace
}  // namespace rigless
