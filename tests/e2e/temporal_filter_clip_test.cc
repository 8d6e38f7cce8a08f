// Temporal smoothing on a real clip. Sources in production are captured or hand-keyed
// motion with frame-to-frame noise, and per-frame transfer passes that noise (and its own)
// straight through. Here: a real clip with small per-frame joint-rotation noise (σ = 0.02
// rad, like optical capture), transferred onto its own character with the shipped default
// model, so the clean clip is the ground truth. Smoothing must lower the jitter (vertex
// acceleration beyond the clean motion's own: what the eye sees as shaking) while the
// accuracy (mean vertex error against the clean clip) stays about the same. Prints both.
// A fixed weight cannot do both on this fast clip: it smooths but lags (error x1.40 at 0.6
// with the slot-trained default model). The speed-adaptive filter (TemporalFilterOptions::
// speed_scale, docs/service.md) follows fast motion and smooths the rest.
#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include "core/io/character.h"
#include "core/retarget/retargeter.h"
#include "core/skinning/rotation.h"
#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

struct SequenceQuality {
  // Mean ‖a[t] − a_truth[t]‖ over vertices and frames, / height, with a[t] = v[t+1] − 2 v[t]
  // + v[t−1]: acceleration the motion itself does not have, i.e. shaking.
  double jitter = 0;
  double error = 0;  // mean ‖v[t] − ground truth[t]‖, / height
};

TEST(TemporalFilterClipTest, SmoothingLowersJitterAtASmallAccuracyCost) {
  RIGLESS_REQUIRE_SHARED();
  const auto path = *testing::SharedDir() / "assets/assimp-rigged-misc/BCN_Epileptic.glb";
  absl::StatusOr<Character> character = LoadCharacter(path);
  ASSERT_TRUE(character.ok()) << character.status();
  const int clip = FindClip(*character, "Epileptisch");
  ASSERT_GE(clip, 0);
  auto network = PoseTransferNetwork::Load(testing::RepoDir() / "models/default/model.safetensors");
  ASSERT_TRUE(network.ok()) << network.status();
  auto retargeter =
      *Retargeter::Create(std::make_shared<const PoseTransferNetwork>(*std::move(network)));
  auto prepared = *retargeter->PrepareMesh(character->rest, "BCN_Epileptic");
  const AnimationClip& c = character->clips[clip];
  const int frames = 90;  // 3 s at 30 fps
  std::vector<Vertices> truth, noisy;
  std::mt19937 rng(11);
  std::normal_distribution<float> noise(0, 0.02f);
  for (int f = 0; f < frames; ++f) {
    const double t = c.start_s + c.duration_s * f / (frames - 1);
    std::vector<Eigen::Affine3f> local = SampleClipLocal(*character, clip, t);
    truth.push_back(SkinVertices(*character, WorldTransforms(character->skeleton, local)));
    for (Eigen::Affine3f& joint : local) {
      const Eigen::Vector3f axis_angle(noise(rng), noise(rng), noise(rng));
      joint.linear() = joint.linear() * RotationVectorToMatrix(axis_angle);
    }
    noisy.push_back(SkinVertices(*character, WorldTransforms(character->skeleton, local)));
  }
  const float height =
      character->rest.vertices.col(1).maxCoeff() - character->rest.vertices.col(1).minCoeff();

  auto run = [&](float smoothing, float speed_scale) {
    auto filter =
        *PartTransformFilter::Create({.smoothing = smoothing, .speed_scale = speed_scale});
    FrameOptions options;
    options.filter = &filter;
    std::vector<Vertices> out;
    for (const Vertices& posed : noisy)
      out.push_back(*retargeter->RetargetFrame(*prepared, posed, *prepared, options));
    SequenceQuality r;
    const double n = static_cast<double>(out[0].rows());
    for (int f = 0; f < frames; ++f) r.error += (out[f] - truth[f]).rowwise().norm().sum() / n;
    for (int f = 1; f + 1 < frames; ++f) {
      const Vertices acceleration = out[f + 1] - 2 * out[f] + out[f - 1];
      const Vertices true_acceleration = truth[f + 1] - 2 * truth[f] + truth[f - 1];
      r.jitter += (acceleration - true_acceleration).rowwise().norm().sum() / n;
    }
    r.error /= frames * height;
    r.jitter /= (frames - 2) * height;
    return r;
  };
  const SequenceQuality off = run(0, 0);
  const SequenceQuality fixed = run(0.6f, 0);
  const SequenceQuality adaptive = run(0.8f, 0.01f);
  std::printf(
      "BCN_Epileptic 'Epileptisch' + capture noise onto itself, %d frames: jitter %.5f, error "
      "%.4f of the height; fixed 0.6: jitter x%.2f, error x%.2f; adaptive 0.8 / 0.01: jitter "
      "x%.2f, error x%.2f\n",
      frames, off.jitter, off.error, fixed.jitter / off.jitter, fixed.error / off.error,
      adaptive.jitter / off.jitter, adaptive.error / off.error);
  EXPECT_LT(fixed.jitter, 0.5 * off.jitter);     // a fixed weight smooths ...
  EXPECT_LT(adaptive.jitter, 0.6 * off.jitter);  // ... and so does the adaptive filter,
  EXPECT_LT(adaptive.error, off.error);          // without losing accuracy (no lag)
}

}  // namespace
}  // namespace rigless
