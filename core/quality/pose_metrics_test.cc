#include "core/quality/pose_metrics.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

namespace rigless {
namespace {

using ::testing::HasSubstr;

// A 1×2 rectangle in the XY plane made of two triangles: h = 2 and the unique
// undirected edges are 01, 12, 02, 23, 03 (five; the diagonal 02 is shared).
Mesh Rectangle() {
  Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << 0, 0, 0,  //
      1, 0, 0,               //
      1, 2, 0,               //
      0, 2, 0;
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 1, 2,  //
      0, 2, 3;
  return mesh;
}

TEST(PoseMetricsTest, IdenticalPredictionScoresZero) {
  const Mesh rest = Rectangle();
  auto m = EvaluatePose(rest, rest.vertices, rest.vertices, "same");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_DOUBLE_EQ(m->height, 2.0);
  EXPECT_DOUBLE_EQ(m->mve_percent, 0.0);
  EXPECT_DOUBLE_EQ(m->pmd_milli, 0.0);
  EXPECT_DOUBLE_EQ(m->edge.mean_relative_error, 0.0);
  EXPECT_EQ(m->edge.edges_used, 5);
  EXPECT_EQ(m->edge.zero_length_edges_skipped, 0);
}

TEST(PoseMetricsTest, TranslationCountsInMveButNotInPmdOrEdges) {
  const Mesh rest = Rectangle();
  Vertices predicted = rest.vertices;
  predicted.col(0).array() += 0.5f;
  auto m = EvaluatePose(rest, predicted, rest.vertices, "shifted");
  ASSERT_TRUE(m.ok()) << m.status();
  // Every vertex is 0.5 off, h = 2: MVE = 0.5 / 2 × 100 = 25.
  EXPECT_NEAR(m->mve_percent, 25.0, 1e-9);
  // PMD centres both meshes on their box centres first, which removes the shift.
  EXPECT_NEAR(m->pmd_milli, 0.0, 1e-9);
  EXPECT_NEAR(m->edge.mean_relative_error, 0.0, 1e-9);
}

TEST(PoseMetricsTest, OneMovedVertexMatchesHandComputedValues) {
  const Mesh rest = Rectangle();
  Vertices predicted = rest.vertices;
  // Vertex 1 moves from (1, 0, 0) to (0.5, 0, 0); vertex 2 = (1, 2, 0) keeps the
  // bounding box (and so its centre) unchanged.
  predicted(1, 0) = 0.5f;
  auto m = EvaluatePose(rest, predicted, rest.vertices, "moved");
  ASSERT_TRUE(m.ok()) << m.status();
  // MVE: errors (0, 0.5, 0, 0) / h = 2, mean 0.0625 → ×100 = 6.25.
  EXPECT_NEAR(m->mve_percent, 6.25, 1e-9);
  // PMD: squared errors (0, 0.25, 0, 0) / h² = 4 → mean 0.015625 → ×1000 = 15.625.
  EXPECT_NEAR(m->pmd_milli, 15.625, 1e-9);
  // Edges: 01 goes 1 → 0.5 (0.5); 12 goes 2 → √4.25 = 2.0615528 (0.0307764); the
  // other three are unchanged. Mean over 5 = 0.5307764 / 5 = 0.10615528.
  EXPECT_NEAR(m->edge.mean_relative_error, (0.5 + (std::sqrt(4.25) - 2.0) / 2.0) / 5.0, 1e-7);
  EXPECT_EQ(m->edge.edges_used, 5);
}

TEST(PoseMetricsTest, ZeroLengthGroundTruthEdgesAreSkippedAndCounted) {
  Mesh rest = Rectangle();
  Vertices truth = rest.vertices;
  truth.row(3) = truth.row(0);  // edge 03 has length 0 in the ground truth
  Vertices predicted = truth;
  predicted(3, 2) = 1.0f;  // which the prediction tears apart: undefined ratio
  auto edge = EdgeLengthError(rest.faces, predicted, truth);
  ASSERT_TRUE(edge.ok()) << edge.status();
  EXPECT_EQ(edge->edges_used, 4);
  EXPECT_EQ(edge->zero_length_edges_skipped, 1);
  EXPECT_TRUE(std::isfinite(edge->mean_relative_error));
  // Vertex 3 now sits on vertex 0, so edge 23 runs from (1, 2, 0) to (0, 0, 0): √5 in
  // the ground truth, √6 to the prediction's (0, 0, 1). It is the only change among the
  // 4 used edges (01, 02, 12, 23).
  EXPECT_NEAR(edge->mean_relative_error, (std::sqrt(6.0) - std::sqrt(5.0)) / std::sqrt(5.0) / 4.0,
              1e-7);
}

TEST(PoseMetricsTest, UniqueEdgesDeduplicatesSharedEdges) {
  auto edges = UniqueEdges(Rectangle().faces, 4);
  ASSERT_TRUE(edges.ok()) << edges.status();
  const std::vector<std::pair<int32_t, int32_t>> expected = {
      {0, 1}, {0, 2}, {0, 3}, {1, 2}, {2, 3}};
  EXPECT_EQ(*edges, expected);
}

TEST(PoseMetricsTest, VertexCountMismatchNamesTheCaseAndBothCounts) {
  const Mesh rest = Rectangle();
  Vertices predicted = rest.vertices.topRows(3);
  auto m = EvaluatePose(rest, predicted, rest.vertices, "kaykit/a-b/walk");
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(m.status().message(),
              HasSubstr("case kaykit/a-b/walk: prediction has 3 vertices, target has 4"));
}

TEST(PoseMetricsTest, GroundTruthMustMatchTargetRest) {
  const Mesh rest = Rectangle();
  Vertices truth = rest.vertices.topRows(3);
  auto m = EvaluatePose(rest, truth, truth, "c");
  ASSERT_FALSE(m.ok());
  EXPECT_THAT(m.status().message(), HasSubstr("ground truth has 3 vertices, target rest has 4"));
}

TEST(PoseMetricsTest, FlatTargetIsRejected) {
  Mesh rest = Rectangle();
  rest.vertices.col(1).setZero();
  auto m = EvaluatePose(rest, rest.vertices, rest.vertices, "flat");
  ASSERT_FALSE(m.ok());
  EXPECT_THAT(m.status().message(), HasSubstr("zero Y extent"));
}

TEST(PoseMetricsTest, NonFinitePredictionIsRejected) {
  const Mesh rest = Rectangle();
  Vertices predicted = rest.vertices;
  predicted(2, 1) = std::nanf("");
  auto m = EvaluatePose(rest, predicted, rest.vertices, "nan");
  ASSERT_FALSE(m.ok());
  EXPECT_THAT(m.status().message(), HasSubstr("case nan: prediction has a non-finite"));
}

TEST(PoseMetricsTest, FaceIndexOutOfRangeIsNamed) {
  Mesh rest = Rectangle();
  rest.faces(1, 2) = 7;
  auto edge = EdgeLengthError(rest.faces, rest.vertices, rest.vertices);
  ASSERT_FALSE(edge.ok());
  EXPECT_THAT(edge.status().message(), HasSubstr("face 1 has vertex index 7, mesh has 4"));
}

}  // namespace
}  // namespace rigless
