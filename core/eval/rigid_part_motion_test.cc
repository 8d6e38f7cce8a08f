#include "core/eval/rigid_part_motion.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <vector>

#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

// Two boxes stacked in Y: part 0 (bottom, y 0..1) and part 1 (top, y 1..2), 16 vertices.
Mesh TwoBoxes() {
  return testing::Concat({testing::Box({0, 0, 0}, {1, 1, 1}), testing::Box({0, 1, 0}, {1, 2, 1})});
}
std::vector<int32_t> TwoBoxParts() {
  std::vector<int32_t> parts(16, 0);
  std::fill(parts.begin() + 8, parts.end(), 1);
  return parts;
}

// Moves vertices [begin, end) rigidly: rotation about `centre`, then a translation.
void MoveRigidly(Vertices& v, int begin, int end, const Eigen::Matrix3f& r,
                 const Eigen::Vector3f& centre, const Eigen::Vector3f& t) {
  for (int i = begin; i < end; ++i) {
    const Eigen::Vector3f p = v.row(i).transpose();
    v.row(i) = (r * (p - centre) + centre + t).transpose();
  }
}

Eigen::Matrix3f RotationY(float angle) {
  return Eigen::AngleAxisf(angle, Eigen::Vector3f::UnitY()).toRotationMatrix();
}

TEST(OneHotWeightsTest, RowsAreUnitVectorsAndBadIdsAreNamed) {
  auto w = OneHotWeights(std::vector<int32_t>{2, 0}, 3);
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_EQ(w->rows(), 2);
  EXPECT_EQ((*w)(0, 2), 1.0f);
  EXPECT_EQ((*w)(1, 0), 1.0f);
  EXPECT_EQ(w->sum(), 2.0f);
  EXPECT_THAT(OneHotWeights(std::vector<int32_t>{0, 3}, 3).status().message(),
              HasSubstr("vertex 1 is 3"));
}

TEST(DiffuseWeightsTest, OneStepAveragesTheOneRingAndKeepsRowsOnTheSimplex) {
  // Triangle (0, 1, 2) plus an isolated vertex 3.
  Faces faces(1, 3);
  faces << 0, 1, 2;
  DenseWeights w = DenseWeights::Zero(4, 2);
  w(0, 0) = 1;
  w(1, 1) = 1;
  w(2, 1) = 1;
  w(3, 0) = 1;
  auto once = DiffuseWeights(faces, w, 1);
  ASSERT_TRUE(once.ok()) << once.status();
  // Every vertex of the triangle sees all three: (1/3, 2/3); the isolated one keeps its row.
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR((*once)(i, 0), 1.0 / 3, 1e-6) << i;
    EXPECT_NEAR((*once)(i, 1), 2.0 / 3, 1e-6) << i;
  }
  EXPECT_EQ((*once)(3, 0), 1.0f);
  auto none = DiffuseWeights(faces, w, 0);
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(*none, w);
  EXPECT_FALSE(DiffuseWeights(faces, w, -1).ok());
}

TEST(RigidPartMotionTest, ScaledTargetFollowsEachPartWithDisplacementScaledByHeight) {
  const Mesh source = TwoBoxes();
  Vertices posed = source.vertices;
  MoveRigidly(posed, 0, 8, RotationY(0.3f), {0.5f, 0.5f, 0.5f}, {0.1f, 0, 0});
  MoveRigidly(posed, 8, 16, RotationY(-0.7f), {0.5f, 1.5f, 0.5f}, {0.2f, 0.1f, -0.3f});
  // Target: the source scaled by 2 and moved; a part map commutes with that similarity.
  Mesh target = source;
  const Eigen::RowVector3f offset(5, -1, 2);
  target.vertices = (2.0f * source.vertices).rowwise() + offset;
  auto transfer = RigidPartMotion::Create(source, TwoBoxParts(), target, TwoBoxParts());
  ASSERT_TRUE(transfer.ok()) << transfer.status();
  EXPECT_THAT(transfer->follows(), ElementsAre(0, 1));
  auto out = transfer->Apply(posed);
  ASSERT_TRUE(out.ok()) << out.status();
  const Vertices expected = (2.0f * posed).rowwise() + offset;
  EXPECT_LT((*out - expected).cwiseAbs().maxCoeff(), 1e-5f);
}

TEST(RigidPartMotionTest, MirroredMotionStillFitsAProperRotation) {
  const Mesh source = TwoBoxes();
  Vertices mirrored = source.vertices;
  mirrored.col(0) *= -1.0f;  // a reflection: no rotation reaches it
  auto transfer = RigidPartMotion::Create(source, TwoBoxParts(), source, TwoBoxParts());
  ASSERT_TRUE(transfer.ok()) << transfer.status();
  auto motion = transfer->FitSource(mirrored);
  ASSERT_TRUE(motion.ok()) << motion.status();
  for (const Eigen::Matrix3f& r : motion->rotations) EXPECT_NEAR(r.determinant(), 1.0f, 1e-5f);
}

TEST(RigidPartMotionTest, TargetPartTheSourceLacksTakesTheNearestPartsTransformAboutItsOwnCentre) {
  // Source: two boxes (parts 0, 1). Target: three boxes, the third (part 2, at y 2..3) is
  // nearest to part 1 (y 1..2).
  const Mesh source = TwoBoxes();
  const Mesh target = testing::Concat({TwoBoxes(), testing::Box({0, 2, 0}, {1, 3, 1})});
  std::vector<int32_t> target_parts = TwoBoxParts();
  target_parts.resize(24, 2);
  auto transfer = RigidPartMotion::Create(source, TwoBoxParts(), target, target_parts);
  ASSERT_TRUE(transfer.ok()) << transfer.status();
  EXPECT_THAT(transfer->follows(), ElementsAre(0, 1, 1));

  // Part 1 turns about its centre: the target's part 2 turns the same way about ITS centre
  // and is displaced by part 1's (zero) displacement: it stays in place, rotated.
  Vertices posed = source.vertices;
  const Eigen::Matrix3f r = RotationY(0.5f);
  MoveRigidly(posed, 8, 16, r, {0.5f, 1.5f, 0.5f}, Eigen::Vector3f::Zero());
  auto out = transfer->Apply(posed);
  ASSERT_TRUE(out.ok()) << out.status();
  Vertices expected = target.vertices;
  MoveRigidly(expected, 8, 16, r, {0.5f, 1.5f, 0.5f}, Eigen::Vector3f::Zero());
  MoveRigidly(expected, 16, 24, r, {0.5f, 2.5f, 0.5f}, Eigen::Vector3f::Zero());
  EXPECT_LT((*out - expected).cwiseAbs().maxCoeff(), 1e-5f);
}

TEST(RigidPartMotionTest, SmoothingKeepsACommonRigidMotionAndBlendsAtPartBorders) {
  const Mesh source = testing::StickFigure(1);
  std::vector<int32_t> parts(source.num_vertices());
  for (int i = 0; i < source.num_vertices(); ++i) parts[i] = source.vertices(i, 1) > 0.9f ? 1 : 0;
  // One rigid motion for the whole figure: blending equal maps changes nothing.
  Vertices posed = source.vertices;
  MoveRigidly(posed, 0, source.num_vertices(), RotationY(0.4f), {0, 0.9f, 0}, {0.1f, 0, 0});
  auto smooth = RigidPartMotion::Create(source, parts, source, parts, {.smooth_steps = 10});
  ASSERT_TRUE(smooth.ok()) << smooth.status();
  auto out = smooth->Apply(posed);
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_LT((*out - posed).cwiseAbs().maxCoeff(), 1e-4f);

  // Different motions per part: the bend differs from hard parts only where weights mix.
  const Vertices bent = testing::BendUpperHalf(source, 0.8f);
  auto hard = RigidPartMotion::Create(source, parts, source, parts);
  ASSERT_TRUE(hard.ok()) << hard.status();
  auto hard_out = hard->Apply(bent);
  auto smooth_out = smooth->Apply(bent);
  ASSERT_TRUE(hard_out.ok() && smooth_out.ok());
  EXPECT_GT((*hard_out - *smooth_out).cwiseAbs().maxCoeff(), 1e-3f);
}

TEST(RigidPartMotionTest, BadInputsAreNamed) {
  const Mesh source = TwoBoxes();
  EXPECT_THAT(RigidPartMotion::Create(source, std::vector<int32_t>(3, 0), source, TwoBoxParts())
                  .status()
                  .message(),
              HasSubstr("source parts have 3 ids, the source rest mesh has 16 vertices"));
  std::vector<int32_t> other(16, 5);
  EXPECT_THAT(RigidPartMotion::Create(source, TwoBoxParts(), source, other).status().message(),
              HasSubstr("no part in common"));
  EXPECT_FALSE(
      RigidPartMotion::Create(source, TwoBoxParts(), source, TwoBoxParts(), {.smooth_steps = -1})
          .ok());
  auto transfer = RigidPartMotion::Create(source, TwoBoxParts(), source, TwoBoxParts());
  ASSERT_TRUE(transfer.ok());
  EXPECT_FALSE(transfer->Apply(source.vertices.topRows(3)).ok());
  EXPECT_FALSE(transfer->PoseTarget(PartTransforms::Identity(5)).ok());
  EXPECT_EQ(CountPartsUsed(std::vector<int32_t>{3, 3, 0, 7}), 3);
}

}  // namespace
}  // namespace rigless
