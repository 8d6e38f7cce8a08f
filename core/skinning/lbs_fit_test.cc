#include "core/skinning/lbs_fit.h"

#include <gtest/gtest.h>

#include <random>

#include "core/skinning/test_util.h"

namespace rigless {
namespace {

using skinning_testing::RandomPoints;
using skinning_testing::RealisticWeights;

PartTransforms RandomTransforms(int k, std::mt19937& rng, float angle) {
  std::normal_distribution<float> n(0.0f, 1.0f);
  PartTransforms t = PartTransforms::Identity(k);
  for (int p = 0; p < k; ++p) {
    t.rotations[p] = RotationVectorToMatrix(angle * Eigen::Vector3f(n(rng), n(rng), n(rng)));
    t.translations[p] = 0.1f * Eigen::Vector3f(n(rng), n(rng), n(rng));
  }
  return t;
}

// The CLI's use: the service's vertex stream is LbsTopK of rigid transforms with the top-8
// weights it reports; the fit must give transforms whose LBS reproduces that stream.
TEST(LbsFitTest, RecoversRigidTransformsOfAnLbsStream) {
  std::mt19937 rng(7);
  const int num_parts = 40;
  const Vertices rest = RandomPoints(3000, rng);
  const absl::StatusOr<SparseWeights> sparse =
      TopK(RealisticWeights(rest, num_parts, 0.08f, rng), 8);
  ASSERT_TRUE(sparse.ok()) << sparse.status();
  const absl::StatusOr<PartCentres> centres = PartWeightedCentres(rest, *sparse);
  ASSERT_TRUE(centres.ok());
  const absl::StatusOr<std::unique_ptr<LbsFitter>> fitter =
      LbsFitter::Create(rest, *sparse, *centres);
  ASSERT_TRUE(fitter.ok()) << fitter.status();
  PartTransforms previous = PartTransforms::Identity(num_parts);
  for (int frame = 0; frame < 3; ++frame) {
    const PartTransforms truth = RandomTransforms(num_parts, rng, 0.3f);
    const absl::StatusOr<Vertices> posed = LbsTopK(rest, *sparse, *centres, truth);
    ASSERT_TRUE(posed.ok());
    const absl::StatusOr<PartTransforms> fit = (*fitter)->Fit(*posed, &previous);
    ASSERT_TRUE(fit.ok()) << fit.status();
    const absl::StatusOr<Vertices> replay = LbsTopK(rest, *sparse, *centres, *fit);
    ASSERT_TRUE(replay.ok());
    const float error = (*replay - *posed).rowwise().norm().maxCoeff();
    EXPECT_LT(error, 1e-4f) << "frame " << frame;  // the box is 1 high
    float worst_rotation = 0;
    for (int k = 0; k < num_parts; ++k) {
      EXPECT_NEAR(fit->rotations[k].determinant(), 1.0f, 1e-5f);
      worst_rotation =
          std::max(worst_rotation, (fit->rotations[k] - truth.rotations[k]).cwiseAbs().maxCoeff());
    }
    EXPECT_LT(worst_rotation, 1e-2f) << "frame " << frame;
    previous = *fit;
  }
}

// A part no vertex carries stays at the prior instead of taking arbitrary values.
TEST(LbsFitTest, UnweightedPartKeepsThePrior) {
  std::mt19937 rng(3);
  const Vertices rest = RandomPoints(500, rng);
  DenseWeights dense = RealisticWeights(rest, 4, 0.2f, rng);
  dense.conservativeResize(Eigen::NoChange, 5);
  dense.col(4).setZero();
  const absl::StatusOr<SparseWeights> sparse = TopK(dense, 4);
  ASSERT_TRUE(sparse.ok());
  const PartCentres centres = *PartWeightedCentres(rest, *sparse);
  const std::unique_ptr<LbsFitter> fitter = *LbsFitter::Create(rest, *sparse, centres);
  PartTransforms truth = RandomTransforms(5, rng, 0.2f);
  const Vertices posed = *LbsTopK(rest, *sparse, centres, truth);
  PartTransforms prior = PartTransforms::Identity(5);
  prior.translations[4] = Eigen::Vector3f(1, 2, 3);
  const PartTransforms fit = *fitter->Fit(posed, &prior);
  EXPECT_LT((fit.translations[4] - prior.translations[4]).norm(), 1e-4f);
  EXPECT_LT((fit.rotations[4] - Eigen::Matrix3f::Identity()).norm(), 1e-4f);
}

TEST(LbsFitTest, ErrorsNameTheVertex) {
  std::mt19937 rng(1);
  const Vertices rest = RandomPoints(50, rng);
  const SparseWeights sparse = *TopK(RealisticWeights(rest, 3, 0.2f, rng), 2);
  const std::unique_ptr<LbsFitter> fitter =
      *LbsFitter::Create(rest, sparse, *PartWeightedCentres(rest, sparse));
  Vertices bad = rest;
  bad(17, 1) = std::nanf("");
  EXPECT_EQ(fitter->Fit(bad).status().message(),
            "LBS fit: posed vertex 17 has a non-finite coordinate");
  EXPECT_FALSE(fitter->Fit(rest.topRows(10)).ok());
}

TEST(LbsFitTest, KeepTopInfluencesRenormalises) {
  SparseWeights w;
  w.num_parts = 4;
  w.parts.resize(1, 3);
  w.parts << 2, 0, 1;
  w.weights.resize(1, 3);
  w.weights << 0.5f, 0.3f, 0.2f;
  const SparseWeights two = *KeepTopInfluences(w, 2);
  EXPECT_EQ(two.influences(), 2);
  EXPECT_FLOAT_EQ(two.weights(0, 0), 0.625f);
  EXPECT_FLOAT_EQ(two.weights(0, 1), 0.375f);
  EXPECT_FALSE(KeepTopInfluences(w, 4).ok());
}

}  // namespace
}  // namespace rigless
