#include "core/retarget/attached_pieces.h"

#include <gtest/gtest.h>

#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

// A body (a big sphere, part 0 on -X, part 1 on +X) with an eye on its +X side and a
// second body-sized sphere far away: the eye takes the weights of the body surface under it.
TEST(AttachLoosePiecesTest, AnEyeTakesTheWeightsOfTheSurfaceItSitsOn) {
  const Mesh body = testing::Icosphere(4, Eigen::Vector3f(0, 0.5f, 0), 0.5f);
  const Mesh eye = testing::Icosphere(1, Eigen::Vector3f(0.52f, 0.6f, 0), 0.03f);
  const Mesh other = testing::Icosphere(4, Eigen::Vector3f(3, 0.5f, 0), 0.5f);
  const Mesh mesh = testing::Concat({body, eye, other});
  DenseWeights w = DenseWeights::Zero(mesh.num_vertices(), 3);
  const int nb = body.num_vertices(), ne = eye.num_vertices();
  for (int v = 0; v < mesh.num_vertices(); ++v) w(v, mesh.vertices(v, 0) > 0 ? 1 : 0) = 1;
  for (int v = nb; v < nb + ne; ++v) w.row(v) << 0, 0, 1;  // the network's wrong answer
  const DenseWeights before = w;
  EXPECT_EQ(AttachLoosePieces(mesh, &w), ne);
  for (int v = nb; v < nb + ne; ++v) {
    EXPECT_NEAR(w(v, 1), 1.0f, 1e-5f) << "eye vertex " << v;
    EXPECT_NEAR(w.row(v).sum(), 1.0f, 1e-5f);
  }
  // Body components are untouched.
  EXPECT_TRUE(w.topRows(nb) == before.topRows(nb));
  EXPECT_TRUE(w.bottomRows(other.num_vertices()) == before.bottomRows(other.num_vertices()));
}

TEST(AttachLoosePiecesTest, NothingChangesWithoutABodyOrWithoutPieces) {
  // Two equal spheres: both are body.
  const Mesh two = testing::Concat({testing::Icosphere(2, Eigen::Vector3f(0, 0.5f, 0), 0.5f),
                                    testing::Icosphere(2, Eigen::Vector3f(2, 0.5f, 0), 0.5f)});
  DenseWeights w = DenseWeights::Constant(two.num_vertices(), 2, 0.5f);
  EXPECT_EQ(AttachLoosePieces(two, &w), 0);
  // Many tiny pieces and no body (a character made of small blocks): left alone.
  std::vector<Mesh> blocks;
  for (int i = 0; i < 60; ++i) {
    blocks.push_back(
        testing::Box(Eigen::Vector3f(0.1f * i, 0, 0), Eigen::Vector3f(0.1f * i + 0.05f, 3, 0.05f)));
  }
  const Mesh many = testing::Concat(blocks);
  DenseWeights wb = DenseWeights::Constant(many.num_vertices(), 2, 0.5f);
  EXPECT_EQ(AttachLoosePieces(many, &wb), 0);
}

}  // namespace
}  // namespace rigless
