#include "core/preprocess/normals.h"

#include <gtest/gtest.h>

#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

TEST(VertexNormalsTest, TriangleFollowsCounterClockwiseWinding) {
  Vertices v(3, 3);
  v << 0, 0, 0,  //
      1, 0, 0,   //
      0, 1, 0;
  Faces f(1, 3);
  f << 0, 1, 2;
  const absl::StatusOr<Vertices> n = VertexNormals(v, f);
  ASSERT_TRUE(n.ok()) << n.status();
  for (int i = 0; i < 3; ++i) EXPECT_EQ(n->row(i), Eigen::RowVector3f(0, 0, 1));
  f << 0, 2, 1;
  EXPECT_EQ(VertexNormals(v, f)->row(0), Eigen::RowVector3f(0, 0, -1));
}

TEST(VertexNormalsTest, OctahedronNormalsPointOutwards) {
  const Mesh m = testing::Octahedron();
  const Vertices n = *VertexNormals(m.vertices, m.faces);
  for (int i = 0; i < 6; ++i) {
    EXPECT_TRUE(n.row(i).isApprox(m.vertices.row(i), 1e-6f)) << i << ": " << n.row(i);
  }
}

TEST(VertexNormalsTest, UnweightedByArea) {
  // Vertex 0 joins a large face facing +Z and a tiny one facing +X: unit face
  // normals count equally, so the result is halfway, not (almost) +Z.
  Vertices v(5, 3);
  v << 0, 0, 0,      //
      10, 0, 0,      //
      0, 10, 0,      //
      0, 0, -0.01f,  //
      0, 0.01f, 0;
  Faces f(2, 3);
  f << 0, 1, 2,  //
      0, 3, 4;
  const Vertices n = *VertexNormals(v, f);
  EXPECT_TRUE(n.row(0).isApprox(Eigen::RowVector3f(1, 0, 1) / std::sqrt(2.0f), 1e-6f)) << n.row(0);
}

TEST(VertexNormalsTest, IsolatedDegenerateAndCancellingVerticesAreZero) {
  Vertices v(8, 3);
  v << 0, 0, 0,  //
      1, 0, 0,   //
      0, 1, 0,   //
      2, 0, 0,   // 3: only in a collinear face
      3, 0, 0,   //
      4, 0, 0,   //
      9, 9, 9,   // 6: isolated
      1, 1, 0;   // 7: back-to-back pair with 1 and 2
  Faces f(5, 3);
  f << 0, 1, 2,  //
      3, 4, 5,   // zero area
      1, 1, 0,   // repeated index: zero area
      1, 7, 2,   //
      1, 2, 7;   // the same triangle reversed: normals cancel at 1, 2 and 7
  const Vertices n = *VertexNormals(v, f);
  EXPECT_EQ(n.row(0), Eigen::RowVector3f(0, 0, 1));  // degenerate faces add nothing
  EXPECT_EQ(n.row(1), Eigen::RowVector3f(0, 0, 1));  // +Z, +Z... and a cancelling pair
  for (const int i : {3, 4, 5, 6, 7}) EXPECT_EQ(n.row(i), Eigen::RowVector3f::Zero()) << i;
}

TEST(VertexNormalsTest, RejectsOutOfRangeIndex) {
  const Mesh m = testing::Octahedron();
  Faces f = m.faces;
  f(5, 2) = 6;
  const absl::StatusOr<Vertices> n = VertexNormals(m.vertices, f);
  EXPECT_EQ(n.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(n.status().message().find("face 5"), std::string::npos) << n.status();
  f(5, 2) = -1;
  EXPECT_FALSE(VertexNormals(m.vertices, f).ok());
}

}  // namespace
}  // namespace rigless
