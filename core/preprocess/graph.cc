#include "core/preprocess/graph.h"

#include <algorithm>
#include <cstdint>
#include <utility>

#include "absl/strings/str_cat.h"

namespace rigless {

EdgeList VertexGraph::ToEdgeList() const {
  EdgeList edges(num_edges(), 2);
  for (int i = 0; i < num_vertices(); ++i) {
    for (int e = row_offsets[i]; e < row_offsets[i + 1]; ++e) {
      edges(e, 0) = neighbours[e];
      edges(e, 1) = i;
    }
  }
  return edges;
}

absl::StatusOr<VertexGraph> BuildVertexGraph(int num_vertices, const Faces& faces) {
  if (num_vertices < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("vertex graph needs num_vertices >= 0, got ", num_vertices));
  }
  const int m = static_cast<int>(faces.rows());
  // Pass 1: an upper bound on each row (self-loop + 2 per incident face).
  std::vector<int64_t> capacity(static_cast<size_t>(num_vertices) + 1, 0);
  for (int f = 0; f < m; ++f) {
    for (int c = 0; c < 3; ++c) {
      const int32_t v = faces(f, c);
      if (v < 0 || v >= num_vertices) {
        return absl::InvalidArgumentError(
            absl::StrCat("face ", f, " has vertex index ", v, " outside [0, ", num_vertices, ")"));
      }
      capacity[v + 1] += 2;
    }
  }
  for (int i = 0; i < num_vertices; ++i) capacity[i + 1] += capacity[i] + 1;
  if (capacity[num_vertices] > INT32_MAX) {
    return absl::InvalidArgumentError(
        absl::StrCat("mesh with ", m, " faces has too many edges for 32-bit graph offsets"));
  }
  // Pass 2: scatter every candidate neighbour, then sort and deduplicate rows
  // in place, compacting towards the front.
  std::vector<int32_t> scratch(static_cast<size_t>(capacity[num_vertices]));
  std::vector<int64_t> fill(capacity.begin(), capacity.end() - 1);
  for (int i = 0; i < num_vertices; ++i) scratch[fill[i]++] = i;
  for (int f = 0; f < m; ++f) {
    const int32_t a = faces(f, 0), b = faces(f, 1), c = faces(f, 2);
    scratch[fill[a]++] = b;
    scratch[fill[a]++] = c;
    scratch[fill[b]++] = a;
    scratch[fill[b]++] = c;
    scratch[fill[c]++] = a;
    scratch[fill[c]++] = b;
  }
  VertexGraph graph;
  graph.row_offsets.resize(static_cast<size_t>(num_vertices) + 1);
  graph.row_offsets[0] = 0;
  size_t out = 0;
  for (int i = 0; i < num_vertices; ++i) {
    const auto begin = scratch.begin() + capacity[i];
    auto end = scratch.begin() + capacity[i + 1];
    std::sort(begin, end);
    end = std::unique(begin, end);
    // Rows only move towards the front, so this never overwrites unread data.
    for (auto it = begin; it != end; ++it) scratch[out++] = *it;
    graph.row_offsets[i + 1] = static_cast<int32_t>(out);
  }
  scratch.resize(out);
  scratch.shrink_to_fit();
  graph.neighbours = std::move(scratch);
  return graph;
}

}  // namespace rigless
