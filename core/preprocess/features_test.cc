#include "core/preprocess/features.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>

#include "core/io/mesh_io.h"
#include "core/preprocess/graph.h"
#include "core/preprocess/normals.h"
#include "core/skinning/rotation.h"
#include "tests/testing/shared_assets.h"
#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

TEST(VertexFeaturesTest, PositionsThenNormals) {
  const Mesh m = testing::Octahedron();
  const Normalization n = *ComputeNormalization(m.vertices);
  const absl::StatusOr<VertexFeatureMatrix> f = VertexFeatures(m.vertices, m.faces, n);
  ASSERT_TRUE(f.ok()) << f.status();
  ASSERT_EQ(f->rows(), 6);
  EXPECT_TRUE(f->leftCols<3>().isApprox(Normalize(m.vertices, n)));
  EXPECT_TRUE(f->rightCols<3>().isApprox(*VertexNormals(m.vertices, m.faces)));
  EXPECT_FLOAT_EQ((*f)(2, 1), 0.5f);  // top vertex: half the height above the centre
}

TEST(VertexFeaturesTest, InvariantToTheAssetsUnitsAndPlacement) {
  const Mesh m = testing::Octahedron();
  const Vertices moved = (m.vertices * 37.5f).rowwise() + Eigen::RowVector3f(100, -20, 3);
  const VertexFeatureMatrix a =
      *VertexFeatures(m.vertices, m.faces, *ComputeNormalization(m.vertices));
  const VertexFeatureMatrix b = *VertexFeatures(moved, m.faces, *ComputeNormalization(moved));
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-6f);
}

TEST(VertexFeaturesTest, PosedFramesUseRestNormalisationAndTheirOwnNormals) {
  const Mesh m = testing::Octahedron();
  const Normalization rest = *ComputeNormalization(m.vertices);
  const Eigen::Matrix3f r = RotationVectorToMatrix(Eigen::Vector3f(0, 0, 0.5f));
  const Vertices posed = (m.vertices * r.transpose()).rowwise() + Eigen::RowVector3f(0, 2, 0);
  const VertexFeatureMatrix f = *VertexFeatures(posed, m.faces, rest);
  EXPECT_TRUE(f.leftCols<3>().isApprox(Normalize(posed, rest)));
  for (int i = 0; i < 6; ++i) {
    const Eigen::RowVector3f rotated_normal = m.vertices.row(i) * r.transpose();
    EXPECT_TRUE(f.row(i).tail<3>().isApprox(rotated_normal, 1e-5f)) << i;
  }
}

TEST(VertexFeaturesTest, RejectsInvalidScale) {
  const Mesh m = testing::Octahedron();
  Normalization n;
  n.scale = 0;
  EXPECT_FALSE(VertexFeatures(m.vertices, m.faces, n).ok());
  n.scale = NAN;
  EXPECT_FALSE(VertexFeatures(m.vertices, m.faces, n).ok());
}

// Real characters: every normal is unit or (rarely) zero, and the graph of a
// mesh of connected triangles is ~7 directed edges per vertex (6 + self).
TEST(VertexFeaturesTest, DevSetCharacters) {
  RIGLESS_REQUIRE_SHARED();
  const std::filesystem::path meshes = *testing::SharedDir() / "eval" / "dev" / "meshes";
  for (const char* name : {"kaykit__Knight.obj", "gltf__Fox.obj", "misc__BCN_Epileptic__v1.obj"}) {
    const absl::StatusOr<Mesh> read = ReadMesh(meshes / name);
    ASSERT_TRUE(read.ok()) << read.status();
    const Mesh& mesh = *read;
    using Clock = std::chrono::steady_clock;
    const auto t0 = Clock::now();
    const absl::StatusOr<Normalization> n = ComputeNormalization(mesh.vertices);
    ASSERT_TRUE(n.ok()) << name << ": " << n.status();
    const absl::StatusOr<VertexFeatureMatrix> f = VertexFeatures(mesh.vertices, mesh.faces, *n);
    ASSERT_TRUE(f.ok()) << name << ": " << f.status();
    const auto t1 = Clock::now();
    const absl::StatusOr<VertexGraph> g = BuildVertexGraph(mesh.num_vertices(), mesh.faces);
    ASSERT_TRUE(g.ok()) << name << ": " << g.status();
    const auto t2 = Clock::now();
    int zero = 0;
    for (int i = 0; i < f->rows(); ++i) {
      const float len = f->row(i).tail<3>().norm();
      if (len == 0) {
        ++zero;
      } else {
        EXPECT_NEAR(len, 1.0f, 1e-5f) << name << " vertex " << i;
      }
    }
    const Eigen::RowVector3f lo = f->leftCols<3>().colwise().minCoeff();
    const Eigen::RowVector3f hi = f->leftCols<3>().colwise().maxCoeff();
    EXPECT_NEAR(hi.y() - lo.y(), 1.0f, 1e-6f) << name;
    EXPECT_LT((hi + lo).cwiseAbs().maxCoeff(), 1e-6f) << name;
    EXPECT_LT(zero, f->rows() / 100) << name;
    const double per_vertex = static_cast<double>(g->num_edges()) / g->num_vertices();
    EXPECT_GT(per_vertex, 4.0) << name;
    EXPECT_LT(per_vertex, 10.0) << name;
    std::printf(
        "%s: %d vertices, %d faces, %d zero normals, %.2f edges/vertex; features %.2f ms, "
        "graph %.2f ms\n",
        name, mesh.num_vertices(), mesh.num_faces(), zero, per_vertex,
        std::chrono::duration<double, std::milli>(t1 - t0).count(),
        std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
}

}  // namespace
}  // namespace rigless
