#include "core/skinning/articulation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <random>

#include "core/simd/simd_kernels.h"
#include "core/skinning/rotation.h"
#include "core/skinning/test_util.h"

namespace rigless {
namespace {

using skinning_testing::RandomPoints;
using skinning_testing::RandomTransforms;
using skinning_testing::RealisticWeights;

float MaxRowDistance(const Vertices& a, const Vertices& b) {
  return (a - b).rowwise().norm().maxCoeff();
}

TEST(PartCentresTest, WeightedMeanOfVertices) {
  Vertices v(3, 3);
  v << 0, 0, 0,  //
      2, 0, 0,   //
      0, 4, 0;
  DenseWeights w(3, 2);
  w << 1, 0,   //
      1, 0.5,  //
      0, 1.5;
  const absl::StatusOr<PartCentres> c = ComputePartCentres(v, w);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(c->row(0).isApprox(Eigen::RowVector3f(1, 0, 0), 1e-5f)) << c->row(0);
  // (0.5 * (2,0,0) + 1.5 * (0,4,0)) / 2
  EXPECT_TRUE(c->row(1).isApprox(Eigen::RowVector3f(0.5f, 3, 0), 1e-5f)) << c->row(1);
}

TEST(PartCentresTest, EmptyPartSitsAtTheOriginAsInTheNetworksPooling) {
  Vertices v(4, 3);
  v << 2, 0, 0,  //
      6, 0, 0,   //
      2, 8, 0,   //
      2, 0, 12;
  DenseWeights w = DenseWeights::Zero(4, 3);
  w.col(0).setOnes();
  w(0, 1) = 1e-12f;  // numerically empty, as a softmax underflow leaves it
  const absl::StatusOr<PartCentres> c = ComputePartCentres(v, w);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(c->row(0).isApprox(Eigen::RowVector3f(3, 2, 3), 1e-6f)) << c->row(0);
  EXPECT_TRUE(c->row(2).isZero()) << c->row(2);
  EXPECT_TRUE(c->allFinite());
  // Continuity: a vanishing part is scaled towards the origin by M/(M+ε), never
  // jumps: here M = 1e-12 ≪ ε, so it is already there.
  EXPECT_LT(c->row(1).norm(), 1e-3f) << c->row(1);
  // Equal to Hᵀ v̄ with H = W / (Σ W + ε), the network's part pooling.
  const double h = 1.0 / (4.0 + kPartWeightEpsilon);
  EXPECT_NEAR(c->coeff(0, 0), h * 12.0, 1e-6);
}

TEST(PartCentresTest, RejectsMismatchedShapes) {
  const Vertices v = Vertices::Zero(5, 3);
  const absl::StatusOr<PartCentres> c = ComputePartCentres(v, DenseWeights::Ones(4, 2));
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(c.status().message().find("4 rows"), std::string::npos) << c.status();
  EXPECT_FALSE(ComputePartCentres(Vertices(0, 3), DenseWeights(0, 2)).ok());
}

TEST(LbsReferenceTest, IdentityTransformsReturnRest) {
  std::mt19937 rng(1);
  const Vertices v = RandomPoints(200, rng);
  const DenseWeights w = RealisticWeights(v, 6, 0.1f, rng);
  const PartCentres c = *ComputePartCentres(v, w);
  const absl::StatusOr<Vertices> posed = LbsReference(v, w, c, PartTransforms::Identity(6));
  ASSERT_TRUE(posed.ok()) << posed.status();
  EXPECT_LT(MaxRowDistance(*posed, v), 1e-6f);
}

TEST(LbsReferenceTest, SinglePartIsRigidAboutItsCentre) {
  std::mt19937 rng(2);
  const Vertices v = RandomPoints(50, rng);
  const DenseWeights w = DenseWeights::Ones(50, 1);
  const PartCentres c = *ComputePartCentres(v, w);
  PartTransforms t = PartTransforms::Identity(1);
  t.rotations[0] = RotationVectorToMatrix(Eigen::Vector3f(0.3f, -1.0f, 0.5f));
  t.translations[0] = Eigen::Vector3f(1, 2, 3);
  const Vertices posed = *LbsReference(v, w, c, t);
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3f x = v.row(i).transpose() - c.row(0).transpose();
    const Eigen::Vector3f expected = t.rotations[0] * x + c.row(0).transpose() + t.translations[0];
    EXPECT_TRUE(posed.row(i).transpose().isApprox(expected, 1e-6f)) << i;
  }
}

TEST(LbsReferenceTest, RejectsPartCountMismatch) {
  const Vertices v = Vertices::Zero(3, 3);
  const DenseWeights w = DenseWeights::Ones(3, 2);
  const PartCentres c = PartCentres::Zero(2, 3);
  const absl::StatusOr<Vertices> r = LbsReference(v, w, c, PartTransforms::Identity(3));
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("3 rotations"), std::string::npos) << r.status();
  EXPECT_FALSE(LbsReference(v, w, PartCentres::Zero(4, 3), PartTransforms::Identity(2)).ok());
}

TEST(TopKTest, KeepsLargestInOrderAndRenormalises) {
  DenseWeights w(2, 4);
  w << 0.1f, 0.4f, 0.2f, 0.3f,  //
      0.25f, 0.25f, 0.5f, 0.0f;
  const absl::StatusOr<SparseWeights> s = TopK(w, 2);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->num_parts, 4);
  EXPECT_EQ(s->influences(), 2);
  EXPECT_EQ(s->parts(0, 0), 1);
  EXPECT_EQ(s->parts(0, 1), 3);
  EXPECT_NEAR(s->weights(0, 0), 0.4f / 0.7f, 1e-6f);
  EXPECT_NEAR(s->weights(0, 1), 0.3f / 0.7f, 1e-6f);
  // Tie between parts 0 and 1: the lower index wins.
  EXPECT_EQ(s->parts(1, 0), 2);
  EXPECT_EQ(s->parts(1, 1), 0);
  EXPECT_NEAR(s->weights(1, 0), 2.0f / 3.0f, 1e-6f);
}

TEST(TopKTest, MatchesAStableSortIncludingTies) {
  std::mt19937 rng(7);
  // Weights from a handful of values, so rows are full of ties.
  std::uniform_int_distribution<int> level(0, 5);
  DenseWeights w(300, 40);
  for (int i = 0; i < w.rows(); ++i) {
    for (int p = 0; p < w.cols(); ++p) w(i, p) = 0.1f * level(rng);
    w(i, i % 40) += 0.05f;
  }
  for (const int k : {1, 3, 8}) {
    const SparseWeights s = *TopK(w, k);
    for (int i = 0; i < w.rows(); ++i) {
      std::vector<int> order(40);
      std::iota(order.begin(), order.end(), 0);
      std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return w(i, a) > w(i, b); });
      float sum = 0;
      for (int j = 0; j < k; ++j) sum += w(i, order[j]);
      for (int j = 0; j < k; ++j) {
        ASSERT_EQ(s.parts(i, j), order[j]) << "vertex " << i << " k " << k;
        EXPECT_NEAR(s.weights(i, j), w(i, order[j]) / sum, 1e-6f);
      }
    }
  }
}

TEST(TopKTest, ClampsKToPartCount) {
  const DenseWeights w = DenseWeights::Constant(3, 2, 0.5f);
  const absl::StatusOr<SparseWeights> s = TopK(w, 8);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->influences(), 2);
}

TEST(TopKTest, RejectsInvalidInput) {
  const DenseWeights w = DenseWeights::Constant(3, 4, 0.25f);
  EXPECT_FALSE(TopK(w, 0).ok());
  EXPECT_FALSE(TopK(w, kMaxInfluences + 1).ok());
  EXPECT_FALSE(TopK(DenseWeights(3, 0), 2).ok());
  DenseWeights negative = w;
  negative(1, 2) = -0.1f;
  absl::StatusOr<SparseWeights> s = TopK(negative, 2);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("vertex 1 part 2"), std::string::npos) << s.status();
  DenseWeights nan = w;
  nan(2, 0) = NAN;
  EXPECT_FALSE(TopK(nan, 2).ok());
  DenseWeights zero = w;
  zero.row(2).setZero();
  s = TopK(zero, 2);
  EXPECT_NE(s.status().message().find("vertex 2"), std::string::npos) << s.status();
}

// A random skinned point set with k parts, every part kept (top k of k).
struct LbsCase {
  Vertices v;
  DenseWeights w;
  PartCentres c;
  PartTransforms t;
  SparseWeights s;
};
LbsCase RandomLbsCase(unsigned seed, int k, int n) {
  std::mt19937 rng(seed);
  LbsCase x;
  x.v = RandomPoints(n, rng);
  x.w = RealisticWeights(x.v, k, 0.1f, rng);
  x.c = *ComputePartCentres(x.v, x.w);
  x.t = RandomTransforms(k, 0.8f, 0.1f, rng);
  x.s = *TopK(x.w, k);
  return x;
}

TEST(LbsTopKTest, ExactWhenKeepingAllParts) {
  const int k = 7;
  const auto [v, w, c, t, s] = RandomLbsCase(3, k, 500);
  const absl::StatusOr<Vertices> fast = LbsTopK(v, s, c, t);
  ASSERT_TRUE(fast.ok()) << fast.status();
  const Vertices reference = *LbsReference(v, w, c, t);
  EXPECT_LT(MaxRowDistance(*fast, reference), 2e-6f);
}

// `then` (the retargeter's denormalisation) is the same as applying it afterwards.
TEST(LbsTopKTest, ThenIsAppliedToEveryResult) {
  const int k = 5;
  const auto [v, w, c, t, s] = RandomLbsCase(6, k, 300);
  const Eigen::Affine3f then = Eigen::Translation3f(3, -2, 7) * Eigen::Scaling(1.8f);
  Vertices direct;
  ASSERT_TRUE(LbsTopK(v, s, c, t, &direct, then).ok());
  const Vertices plain = *LbsTopK(v, s, c, t);
  const Vertices expected = (plain * 1.8f).rowwise() + Eigen::RowVector3f(3, -2, 7);
  EXPECT_LT(MaxRowDistance(direct, expected), 1e-5f);
}

// LbsTopK runs the widest SIMD copy of the blend; every copy the CPU can run must agree
// with the dense reference (the copies differ only in float rounding).
TEST(LbsTopKTest, EverySupportedKernelCopyMatchesTheReference) {
  const int k = 6;
  const auto [v, w, c, t, s] = RandomLbsCase(5, k, 700);
  const Vertices reference = *LbsReference(v, w, c, t);
  std::vector<float> affines(16 * k, 0.0f);
  for (int p = 0; p < k; ++p) {
    Eigen::Map<Eigen::Matrix4f> a(&affines[16 * p]);
    const Eigen::Vector3f centre = c.row(p).transpose();
    a.topLeftCorner<3, 3>() = t.rotations[p];
    a.block<3, 1>(0, 3) = centre + t.translations[p] - t.rotations[p] * centre;
  }
  for (const simd::KernelTable* table : simd::SupportedKernels()) {
    Vertices out(v.rows(), 3);
    table->blend_affines({.vertices = static_cast<int>(v.rows()),
                          .influences = k,
                          .rest = v.data(),
                          .parts = s.parts.data(),
                          .weights = s.weights.data(),
                          .affines = affines.data(),
                          .out = out.data()});
    EXPECT_LT(MaxRowDistance(out, reference), 2e-6f) << table->isa;
  }
}

// With k = 8 of K = 40 the discarded tail mass τ_i bounds the error:
// v_full − v_topk = τ (mean of tail positions − mean of kept positions), so
// |error_i| ≤ τ_i · max_{j,l} |A_j v̄_i − A_l v̄_i|.
TEST(LbsTopKTest, TopEightErrorIsBoundedByDiscardedMass) {
  std::mt19937 rng(4);
  const int k = 40;
  const Vertices v = RandomPoints(5000, rng);
  const DenseWeights w = RealisticWeights(v, k, 0.05f, rng);
  const PartCentres c = *ComputePartCentres(v, w);
  const PartTransforms t = RandomTransforms(k, 0.5f, 0.05f, rng);
  const SparseWeights s = *TopK(w, 8);
  const Vertices fast = *LbsTopK(v, s, c, t);
  const Vertices reference = *LbsReference(v, w, c, t);
  double sum_error = 0, max_error = 0, sum_tail = 0;
  for (int i = 0; i < v.rows(); ++i) {
    float kept = 0;
    for (int j = 0; j < 8; ++j) kept += w(i, s.parts(i, j));
    const float tail = 1.0f - kept;
    float spread = 0;
    for (int a = 0; a < k; ++a) {
      for (int b = a + 1; b < k; ++b) {
        const Eigen::Vector3f pa = t.rotations[a] * (v.row(i) - c.row(a)).transpose() +
                                   c.row(a).transpose() + t.translations[a];
        const Eigen::Vector3f pb = t.rotations[b] * (v.row(i) - c.row(b)).transpose() +
                                   c.row(b).transpose() + t.translations[b];
        spread = std::max(spread, (pa - pb).norm());
      }
    }
    const float error = (fast.row(i) - reference.row(i)).norm();
    EXPECT_LE(error, tail * spread + 1e-6f) << "vertex " << i;
    sum_error += error;
    sum_tail += tail;
    max_error = std::max<double>(max_error, error);
  }
  const double mean_error = sum_error / v.rows();
  std::printf(
      "top-8 of 40 parts: mean tail mass %.2e, mean error %.2e, max error %.2e (height 1)\n",
      sum_tail / v.rows(), mean_error, max_error);
  // On these weights the truncation is far below the 1e-3 (0.1% of height)
  // a user could see.
  EXPECT_LT(mean_error, 1e-3);
}

TEST(LbsTopKTest, RejectsBadInput) {
  const Vertices v = Vertices::Zero(4, 3);
  const DenseWeights w = DenseWeights::Constant(4, 3, 1.0f / 3);
  const PartCentres c = PartCentres::Zero(3, 3);
  SparseWeights s = *TopK(w, 2);
  Vertices out;
  EXPECT_FALSE(LbsTopK(Vertices::Zero(5, 3), s, c, PartTransforms::Identity(3), &out).ok());
  EXPECT_FALSE(LbsTopK(v, s, PartCentres::Zero(2, 3), PartTransforms::Identity(3), &out).ok());
  EXPECT_FALSE(LbsTopK(v, s, c, PartTransforms::Identity(2), &out).ok());
  s.parts(3, 1) = 3;
  const absl::Status bad_index = LbsTopK(v, s, c, PartTransforms::Identity(3), &out);
  EXPECT_EQ(bad_index.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad_index.message().find("[0, 3)"), std::string::npos) << bad_index;
}

TEST(PartTransformVectorsTest, RoundTripsWithCanonicalQuaternions) {
  std::mt19937 rng(5);
  const PartTransforms t = RandomTransforms(40, 1.5f, 0.3f, rng);
  const PartTransformVectors e = EncodePartTransforms(t);
  ASSERT_EQ(e.rows(), 40);
  for (int p = 0; p < 40; ++p) {
    EXPECT_GE(e(p, 3), 0.0f);
    EXPECT_NEAR(e.row(p).tail<4>().norm(), 1.0f, 1e-6f);
    EXPECT_EQ(e.row(p).head<3>(), t.translations[p].transpose());
  }
  const absl::StatusOr<PartTransforms> d = DecodePartTransforms(e);
  ASSERT_TRUE(d.ok()) << d.status();
  for (int p = 0; p < 40; ++p) {
    EXPECT_TRUE(d->rotations[p].isApprox(t.rotations[p], 1e-5f)) << p;
    EXPECT_EQ(d->translations[p], t.translations[p]);
  }
}

TEST(PartTransformVectorsTest, DecodeNormalisesAndRejectsNonFinite) {
  PartTransformVectors e(2, 7);
  e << 1, 2, 3, 2, 0, 0, 0,  //
      0, 0, 0, 0, 0, 0, 0;
  const absl::StatusOr<PartTransforms> d = DecodePartTransforms(e);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_TRUE(d->rotations[0].isIdentity(1e-7f));
  EXPECT_TRUE(d->rotations[1].isIdentity(0.0f));  // zero quaternion
  e(1, 5) = INFINITY;
  const absl::StatusOr<PartTransforms> bad = DecodePartTransforms(e);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("part transform 1"), std::string::npos) << bad.status();
}

// Prints timings (no timing asserts: machines differ) and checks the two paths
// agree on the timed data.
TEST(LbsTimingTest, TopKOn100kAndReferenceOn10k) {
  std::mt19937 rng(6);
  const int k = 40;
  const Vertices v = RandomPoints(100000, rng);
  const DenseWeights w = RealisticWeights(v, k, 0.05f, rng);
  const PartCentres c = *ComputePartCentres(v, w);
  const PartTransforms t = RandomTransforms(k, 0.5f, 0.05f, rng);
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  const SparseWeights s = *TopK(w, 8);
  const double topk_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  Vertices posed;
  double best_ms = 1e30;
  for (int rep = 0; rep < 20; ++rep) {
    const auto start = Clock::now();
    ASSERT_TRUE(LbsTopK(v, s, c, t, &posed).ok());
    best_ms =
        std::min(best_ms, std::chrono::duration<double, std::milli>(Clock::now() - start).count());
  }
  const int n_ref = 10000;
  const Vertices v_ref = v.topRows(n_ref);
  const DenseWeights w_ref = w.topRows(n_ref);
  const auto r0 = Clock::now();
  const Vertices reference = *LbsReference(v_ref, w_ref, c, t);
  const double ref_ms = std::chrono::duration<double, std::milli>(Clock::now() - r0).count();
  std::printf("TopK(k=8, K=40) on 100k vertices: %.1f ms (once per mesh)\n", topk_ms);
  std::printf("LbsTopK(k=8, K=40) on 100k vertices: %.3f ms (best of 20), %.1f Mvertices/s\n",
              best_ms, 100000 / best_ms / 1e3);
  std::printf("LbsReference(K=40) on 10k vertices: %.2f ms\n", ref_ms);
  EXPECT_LT(MaxRowDistance(posed.topRows(n_ref), reference), 1e-2f);
}

TEST(PresentPartsTest, CountsArgmaxRows) {
  DenseWeights w(5, 3);
  w << 0.8f, 0.1f, 0.1f, 0.7f, 0.2f, 0.1f, 0.6f, 0.3f, 0.1f, 0.2f, 0.7f, 0.1f, 0.4f, 0.4f, 0.2f;
  // Part 0 is the argmax of 4 rows (the tie goes to the lower index), part 1 of one.
  EXPECT_EQ(PresentParts(w, 3), (std::vector<bool>{true, false, false}));
  EXPECT_EQ(PresentParts(w, 1), (std::vector<bool>{true, true, false}));
}

// A source without a tail drives a target's tail: it follows the pelvis rigidly.
TEST(AttachAbsentPartsTest, AbsentPartsMoveRigidlyWithTheirNearestPresentAncestor) {
  PartTransforms t = PartTransforms::Identity(4);  // 0 pelvis, 1 tail_1, 2 tail_2, 3 head
  t.rotations[0] = Eigen::AngleAxisf(0.5f, Eigen::Vector3f::UnitY()).toRotationMatrix();
  t.translations[0] = {0.1f, 0.0f, 0.2f};
  t.translations[2] = {9.0f, 9.0f, 9.0f};  // garbage from a part the source cannot see
  PartCentres centres(4, 3);
  centres << 0, 0.5f, 0, 0, 0.5f, -0.3f, 0, 0.4f, -0.6f, 0, 0.9f, 0.2f;
  const std::vector<int> parents = {-1, 0, 1, 0};
  absl::StatusOr<PartTransforms> out =
      AttachAbsentParts(t, {true, false, false, true}, parents, centres);
  ASSERT_TRUE(out.ok()) << out.status();
  // Each tail point lands where the pelvis's transform takes it.
  for (int k : {1, 2}) {
    const Eigen::Vector3f p = centres.row(k).transpose() + Eigen::Vector3f(0.05f, 0.02f, -0.1f);
    const Eigen::Vector3f c_k = centres.row(k).transpose(), c_0 = centres.row(0).transpose();
    const Eigen::Vector3f by_part = out->rotations[k] * (p - c_k) + c_k + out->translations[k];
    const Eigen::Vector3f by_pelvis = t.rotations[0] * (p - c_0) + c_0 + t.translations[0];
    EXPECT_LT((by_part - by_pelvis).norm(), 1e-6f) << "part " << k;
  }
  EXPECT_EQ(out->translations[3], t.translations[3]);  // present parts keep theirs
  // No template, no change; a template of the wrong size is an error.
  absl::StatusOr<PartTransforms> same =
      AttachAbsentParts(t, {true, false, false, true}, {}, centres);
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(same->translations[2], t.translations[2]);
  EXPECT_FALSE(AttachAbsentParts(t, {true, false, false, true}, {-1, 0}, centres).ok());
}

}  // namespace
}  // namespace rigless
