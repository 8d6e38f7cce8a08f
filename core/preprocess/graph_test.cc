#include "core/preprocess/graph.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <utility>
#include <vector>

#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

std::vector<int32_t> Row(const VertexGraph& g, int i) {
  const std::span<const int32_t> r = g.Neighbours(i);
  return {r.begin(), r.end()};
}

TEST(VertexGraphTest, QuadHasOneRingPlusSelfLoops) {
  Faces f(2, 3);
  f << 0, 1, 2,  //
      0, 2, 3;
  const absl::StatusOr<VertexGraph> g = BuildVertexGraph(4, f);
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_EQ(g->num_vertices(), 4);
  EXPECT_EQ(Row(*g, 0), (std::vector<int32_t>{0, 1, 2, 3}));
  EXPECT_EQ(Row(*g, 1), (std::vector<int32_t>{0, 1, 2}));
  EXPECT_EQ(Row(*g, 2), (std::vector<int32_t>{0, 1, 2, 3}));
  EXPECT_EQ(Row(*g, 3), (std::vector<int32_t>{0, 2, 3}));
  // 5 undirected edges both ways + 4 self-loops.
  EXPECT_EQ(g->num_edges(), 14);
}

TEST(VertexGraphTest, ClosedManifoldHasThreeMPlusNEdges) {
  // Directed one-ring edges of a closed triangle mesh: 2 · (3M / 2) + N.
  const Mesh m = testing::Octahedron();
  const VertexGraph g = *BuildVertexGraph(6, m.faces);
  EXPECT_EQ(g.num_edges(), 3 * 8 + 6);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(g.Neighbours(i).size(), 5u);  // 4 + self
}

TEST(VertexGraphTest, NonManifoldSoupsComponentsAndIsolatedVertices) {
  Faces f(5, 3);
  f << 0, 1, 2,                                   //
      0, 1, 3,                                    // edge 0-1 shared by three faces (non-manifold)
      1, 0, 4,                                    //
      5, 6, 7,                                    // a second component
      6, 6, 5;                                    // a face listing vertex 6 twice
  const VertexGraph g = *BuildVertexGraph(9, f);  // vertex 8 in no face
  EXPECT_EQ(Row(g, 0), (std::vector<int32_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(Row(g, 1), (std::vector<int32_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(Row(g, 6), (std::vector<int32_t>{5, 6, 7}));
  EXPECT_EQ(Row(g, 8), (std::vector<int32_t>{8}));
  // Symmetric, sorted, unique, self-loop in every row.
  std::set<std::pair<int, int>> edges;
  for (int i = 0; i < g.num_vertices(); ++i) {
    const std::vector<int32_t> r = Row(g, i);
    EXPECT_TRUE(std::is_sorted(r.begin(), r.end()));
    EXPECT_EQ(std::adjacent_find(r.begin(), r.end()), r.end());
    EXPECT_TRUE(std::binary_search(r.begin(), r.end(), i));
    for (const int32_t j : r) edges.insert({j, i});
  }
  for (const auto& [a, b] : edges) EXPECT_TRUE(edges.count({b, a})) << a << "->" << b;
}

TEST(VertexGraphTest, EdgeListIsCsrOrderSrcThenDst) {
  Faces f(1, 3);
  f << 2, 0, 1;
  const VertexGraph g = *BuildVertexGraph(3, f);
  const EdgeList e = g.ToEdgeList();
  ASSERT_EQ(e.rows(), 9);
  for (int row = 0; row < 9; ++row) {
    EXPECT_EQ(e(row, 1), row / 3) << row;  // dst
    EXPECT_EQ(e(row, 0), row % 3) << row;  // src
  }
}

TEST(VertexGraphTest, EmptyMeshAndErrors) {
  const VertexGraph empty = *BuildVertexGraph(0, Faces(0, 3));
  EXPECT_EQ(empty.num_vertices(), 0);
  EXPECT_EQ(empty.num_edges(), 0);
  Faces f(2, 3);
  f << 0, 1, 2,  //
      0, 1, 3;
  const absl::StatusOr<VertexGraph> g = BuildVertexGraph(3, f);
  EXPECT_EQ(g.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(g.status().message().find("face 1"), std::string::npos) << g.status();
  EXPECT_FALSE(BuildVertexGraph(-1, Faces(0, 3)).ok());
}

}  // namespace
}  // namespace rigless
