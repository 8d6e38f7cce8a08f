#include "core/skinning/rigid_fit.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>

#include "core/skinning/articulation.h"
#include "core/skinning/rotation.h"
#include "core/skinning/test_util.h"

namespace rigless {
namespace {

using skinning_testing::RandomPoints;
using skinning_testing::RandomRotation;
using skinning_testing::RandomTransforms;
using skinning_testing::RealisticWeights;

// One-hot weights: vertex i belongs to part i % k.
DenseWeights HardWeights(int n, int k) {
  DenseWeights w = DenseWeights::Zero(n, k);
  for (int i = 0; i < n; ++i) w(i, i % k) = 1;
  return w;
}

// Both implementations, so that every behaviour is checked on each.
std::vector<PartTransforms> FitBoth(const Vertices& rest, const Vertices& posed,
                                    const DenseWeights& w, const RigidFitOptions& options = {}) {
  std::vector<PartTransforms> out;
  absl::StatusOr<PartTransforms> reference = FitPartTransformsReference(rest, posed, w, options);
  EXPECT_TRUE(reference.ok()) << reference.status();
  absl::StatusOr<PartRigidFitter> fitter = PartRigidFitter::Create(rest, w, options);
  EXPECT_TRUE(fitter.ok()) << fitter.status();
  absl::StatusOr<PartTransforms> fast = fitter->Fit(posed);
  EXPECT_TRUE(fast.ok()) << fast.status();
  out.push_back(*std::move(reference));
  out.push_back(*std::move(fast));
  return out;
}

TEST(KabschRotationTest, NeverReturnsAReflection) {
  // M = diag(1, 1, -1): the best orthogonal matrix is a reflection; the best
  // rotation flips the axis with the smallest singular value.
  Eigen::Matrix3d m = Eigen::Vector3d(3, 2, -1).asDiagonal();
  const Eigen::Matrix3f r = KabschRotation(m, 1e-6);
  EXPECT_NEAR(r.determinant(), 1.0f, 1e-6f);
  EXPECT_TRUE(r.isApprox(Eigen::Matrix3f(Eigen::Vector3f(1, 1, 1).asDiagonal()), 1e-6f)) << r;
  EXPECT_TRUE(KabschRotation(Eigen::Matrix3d::Zero(), 1e-6).isIdentity(0.0f));
}

TEST(RigidFitTest, RecoversKnownRotationsAndTranslations) {
  std::mt19937 rng(1);
  const int n = 600, k = 6;
  const Vertices rest = RandomPoints(n, rng);
  const DenseWeights w = HardWeights(n, k);
  const PartCentres c = *ComputePartCentres(rest, w);
  const PartTransforms truth = RandomTransforms(k, 1.2f, 0.3f, rng);
  const Vertices posed = *LbsReference(rest, w, c, truth);
  for (const PartTransforms& fit : FitBoth(rest, posed, w)) {
    ASSERT_EQ(fit.num_parts(), k);
    for (int p = 0; p < k; ++p) {
      EXPECT_LT((fit.rotations[p] - truth.rotations[p]).cwiseAbs().maxCoeff(), 1e-5f) << p;
      EXPECT_LT((fit.translations[p] - truth.translations[p]).cwiseAbs().maxCoeff(), 1e-5f) << p;
    }
  }
}

TEST(RigidFitTest, TinyPartGetsIdentityRotationNotFloatNoise) {
  // Four vertices 2e-7 apart (far below float resolution of a unit-height mesh),
  // rotated by 0.7 rad: their cross-covariance is noise, so the identity.
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  const Eigen::Matrix3d r = RotationVectorToMatrix(Eigen::Vector3f(0, 0, 0.7f)).cast<double>();
  const double e = 2e-7;
  const Eigen::Vector3d x[4] = {{e, 0, 0}, {0, e, 0}, {0, 0, e}, {-e, -e, -e}};
  for (const Eigen::Vector3d& p : x) m += (r * p) * p.transpose();
  EXPECT_TRUE(KabschRotation(m, 1e-6).isIdentity(0.0f));
  // The same shape at a visible size is fitted.
  EXPECT_LT((KabschRotation(m * 1e12, 1e-6).cast<double>() - r).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(RigidFitTest, PlanarPartIsStillDetermined) {
  std::mt19937 rng(2);
  Vertices rest = RandomPoints(40, rng);
  rest.col(2).setConstant(0.05f);  // all in one plane: rank-2 covariance
  const DenseWeights w = DenseWeights::Ones(40, 1);
  const PartCentres c = *ComputePartCentres(rest, w);
  PartTransforms truth = PartTransforms::Identity(1);
  truth.rotations[0] = RandomRotation(rng, 1.0f);
  const Vertices posed = *LbsReference(rest, w, c, truth);
  for (const PartTransforms& fit : FitBoth(rest, posed, w)) {
    EXPECT_LT((fit.rotations[0] - truth.rotations[0]).cwiseAbs().maxCoeff(), 1e-5f);
  }
}

TEST(RigidFitTest, MirroredFrameGivesProperRotations) {
  std::mt19937 rng(3);
  const int n = 300, k = 3;
  const Vertices rest = RandomPoints(n, rng);
  Vertices posed = rest;
  posed.col(0) *= -1.0f;  // a reflection: the best orthogonal fit has det −1
  for (const PartTransforms& fit : FitBoth(rest, posed, HardWeights(n, k))) {
    for (int p = 0; p < k; ++p) {
      EXPECT_NEAR(fit.rotations[p].determinant(), 1.0f, 1e-5f) << p;
      EXPECT_TRUE((fit.rotations[p] * fit.rotations[p].transpose()).isIdentity(1e-5f));
    }
  }
}

TEST(RigidFitTest, DegeneratePartsGetIdentityRotationButTheirTranslation) {
  // Part 0: a full point cloud, rotated. Part 1: two vertices (too few).
  // Part 2: collinear vertices (rotation about the line undetermined).
  // Part 3: no vertices at all (its centre stays at the origin: no translation).
  std::mt19937 rng(4);
  const Vertices cloud = RandomPoints(30, rng);
  Vertices rest(30 + 2 + 5, 3);
  rest.topRows(30) = cloud;
  rest.row(30) << 0.5f, 0.5f, 0.5f;
  rest.row(31) << 0.6f, 0.5f, 0.5f;
  for (int j = 0; j < 5; ++j) rest.row(32 + j) << 1.0f, 0.1f * j, 0.0f;
  DenseWeights w = DenseWeights::Zero(rest.rows(), 4);
  w.col(0).head(30).setOnes();
  w.col(1).segment(30, 2).setOnes();
  w.col(2).tail(5).setOnes();
  const PartCentres c = *ComputePartCentres(rest, w);
  PartTransforms truth = PartTransforms::Identity(4);
  for (int p = 0; p < 3; ++p) {
    truth.rotations[p] = RotationVectorToMatrix(Eigen::Vector3f(0.4f, 0.2f, -0.3f));
    truth.translations[p] = Eigen::Vector3f(0.1f * p, 0.2f, -0.1f);
  }
  const Vertices posed = *LbsReference(rest, w, c, truth);
  for (const PartTransforms& fit : FitBoth(rest, posed, w)) {
    EXPECT_LT((fit.rotations[0] - truth.rotations[0]).cwiseAbs().maxCoeff(), 1e-5f);
    EXPECT_TRUE(fit.rotations[1].isIdentity(0.0f));
    EXPECT_TRUE(fit.rotations[2].isIdentity(0.0f));
    EXPECT_TRUE(fit.rotations[3].isIdentity(0.0f));
    for (int p = 0; p < 3; ++p) {
      EXPECT_LT((fit.translations[p] - truth.translations[p]).norm(), 1e-5f) << p;
    }
    EXPECT_LT(fit.translations[3].norm(), 1e-6f);
  }
  // With min_vertices = 2 the two-vertex part is fitted; a pair is collinear,
  // so the covariance test still returns the identity.
  RigidFitOptions two;
  two.min_vertices = 2;
  for (const PartTransforms& fit : FitBoth(rest, posed, w, two)) {
    EXPECT_TRUE(fit.rotations[1].isIdentity(0.0f));
  }
}

TEST(RigidFitTest, FastPathMatchesReferenceOnRealisticWeights) {
  std::mt19937 rng(5);
  const int n = 3000, k = 40;
  const Vertices rest = RandomPoints(n, rng);
  const DenseWeights w = RealisticWeights(rest, k, 0.05f, rng);
  const PartCentres c = *ComputePartCentres(rest, w);
  const Vertices posed = *LbsReference(rest, w, c, RandomTransforms(k, 0.5f, 0.05f, rng));
  for (const RigidFitWeighting weighting : {RigidFitWeighting::kArgmax, RigidFitWeighting::kSoft}) {
    RigidFitOptions options;
    options.weighting = weighting;
    const std::vector<PartTransforms> fits = FitBoth(rest, posed, w, options);
    for (int p = 0; p < k; ++p) {
      EXPECT_LT((fits[0].rotations[p] - fits[1].rotations[p]).cwiseAbs().maxCoeff(), 1e-4f) << p;
      EXPECT_LT((fits[0].translations[p] - fits[1].translations[p]).norm(), 1e-5f) << p;
      EXPECT_NEAR(fits[1].rotations[p].determinant(), 1.0f, 1e-5f);
    }
    const PartRigidFitter fitter = *PartRigidFitter::Create(rest, w, options);
    EXPECT_LT((fitter.rest_centres() - c).cwiseAbs().maxCoeff(), 1e-5f);
  }
}

TEST(RigidFitTest, SoftRotationIsInvariantToPerPartWeightScale) {
  // Why H and W weightings are one option: scaling a column of W by a positive
  // factor (W → H is such a scaling) changes neither centres nor rotations.
  std::mt19937 rng(6);
  const int n = 800, k = 5;
  const Vertices rest = RandomPoints(n, rng);
  const DenseWeights w = RealisticWeights(rest, k, 0.15f, rng);
  const Vertices posed =
      *LbsReference(rest, w, *ComputePartCentres(rest, w), RandomTransforms(k, 0.7f, 0.1f, rng));
  DenseWeights h = w;
  for (int p = 0; p < k; ++p) h.col(p) /= w.col(p).sum();
  RigidFitOptions soft;
  soft.weighting = RigidFitWeighting::kSoft;
  const PartTransforms by_w = *FitPartTransformsReference(rest, posed, w, soft);
  const PartTransforms by_h = *FitPartTransformsReference(rest, posed, h, soft);
  for (int p = 0; p < k; ++p) {
    EXPECT_LT((by_w.rotations[p] - by_h.rotations[p]).cwiseAbs().maxCoeff(), 1e-5f) << p;
    EXPECT_LT((by_w.translations[p] - by_h.translations[p]).norm(), 1e-5f) << p;
  }
}

TEST(RigidFitTest, AnalyticTransformsReproduceAnLbsPoseWithHardParts) {
  // The "analytic" baseline's premise: T^s of a frame posed by LBS with one-hot
  // parts, applied with LBS, gives the frame back.
  std::mt19937 rng(7);
  const int n = 1000, k = 10;
  const Vertices rest = RandomPoints(n, rng);
  const DenseWeights w = HardWeights(n, k);
  const PartCentres c = *ComputePartCentres(rest, w);
  const Vertices posed = *LbsReference(rest, w, c, RandomTransforms(k, 0.8f, 0.2f, rng));
  const PartRigidFitter fitter = *PartRigidFitter::Create(rest, w);
  const PartTransforms fit = *fitter.Fit(posed);
  const Vertices again = *LbsTopK(rest, *TopK(w, 1), fitter.rest_centres(), fit);
  EXPECT_LT((again - posed).rowwise().norm().maxCoeff(), 1e-5f);
}

// Prints timings (no timing asserts: machines differ) at a proxy size and at a
// full-resolution size, and checks the fast path on the timed data.
TEST(RigidFitTimingTest, ProxyAndFullResolution) {
  std::mt19937 rng(8);
  const int k = 40;
  for (const int n : {2500, 100000}) {
    const Vertices rest = RandomPoints(n, rng);
    const DenseWeights w = RealisticWeights(rest, k, 0.05f, rng);
    const Vertices posed =
        *LbsReference(rest, w, *ComputePartCentres(rest, w), RandomTransforms(k, 0.5f, 0.05f, rng));
    using Clock = std::chrono::steady_clock;
    const auto t0 = Clock::now();
    const PartRigidFitter fitter = *PartRigidFitter::Create(rest, w);
    const double create_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    double fit_ms = 1e30;
    PartTransforms fast;
    for (int rep = 0; rep < 10; ++rep) {
      const auto start = Clock::now();
      fast = *fitter.Fit(posed);
      fit_ms =
          std::min(fit_ms, std::chrono::duration<double, std::milli>(Clock::now() - start).count());
    }
    const auto r0 = Clock::now();
    const PartTransforms reference = *FitPartTransformsReference(rest, posed, w);
    const double ref_ms = std::chrono::duration<double, std::milli>(Clock::now() - r0).count();
    std::printf(
        "K=%d, %d vertices: PartRigidFitter::Create %.2f ms, Fit %.3f ms (best of 10), "
        "reference %.2f ms\n",
        k, n, create_ms, fit_ms, ref_ms);
    for (int p = 0; p < k; ++p) {
      EXPECT_LT((fast.rotations[p] - reference.rotations[p]).cwiseAbs().maxCoeff(), 1e-4f) << p;
      EXPECT_LT((fast.translations[p] - reference.translations[p]).norm(), 1e-5f) << p;
    }
  }
}

TEST(RigidFitTest, RejectsBadInput) {
  const Vertices rest = Vertices::Zero(4, 3);
  const DenseWeights w = DenseWeights::Ones(4, 2);
  const absl::StatusOr<PartTransforms> mismatch =
      FitPartTransformsReference(rest, Vertices::Zero(5, 3), w);
  EXPECT_EQ(mismatch.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(mismatch.status().message().find("5 vertices"), std::string::npos) << mismatch.status();
  EXPECT_FALSE(PartRigidFitter::Create(rest, DenseWeights::Ones(3, 2)).ok());
  EXPECT_FALSE(PartRigidFitter::Create(rest, DenseWeights(4, 0)).ok());
  RigidFitOptions bad;
  bad.min_vertices = 0;
  EXPECT_FALSE(PartRigidFitter::Create(rest, w, bad).ok());
  const PartRigidFitter fitter = *PartRigidFitter::Create(rest, w);
  EXPECT_FALSE(fitter.Fit(Vertices::Zero(3, 3)).ok());
}

}  // namespace
}  // namespace rigless
