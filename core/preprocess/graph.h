// The vertex graph the network's EdgeConv layers aggregate over
// (docs/network.md): one-ring mesh edges in both directions plus one self-loop
// per vertex.
//
// Stored as CSR: row i lists the neighbours j of vertex i (i itself
// included), sorted ascending and without duplicates. In EdgeConv terms row i
// lists the sources j of the messages j → i that vertex i max-aggregates.
// Immutable value type; safe to share between threads.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "absl/status/statusor.h"
#include "core/base/matrix.h"
#include "core/geometry/mesh.h"

namespace rigless {

struct VertexGraph {
  std::vector<int32_t> row_offsets;  // N+1, row_offsets[0] = 0, row_offsets[N] = E
  std::vector<int32_t> neighbours;   // E, row i = [row_offsets[i], row_offsets[i+1])

  int num_vertices() const { return static_cast<int>(row_offsets.size()) - 1; }
  // Directed edges including the N self-loops.
  int num_edges() const { return static_cast<int>(neighbours.size()); }
  std::span<const int32_t> Neighbours(int i) const {
    return {neighbours.data() + row_offsets[i],
            static_cast<size_t>(row_offsets[i + 1] - row_offsets[i])};
  }
  // The same edges as (src = neighbour j, dst = i) rows, ordered by dst then
  // src: the CSR order, for index-based scatter-max in PyTorch (index = dst).
  EdgeList ToEdgeList() const;
};

// The graph of a mesh with `num_vertices` vertices: j is a neighbour of i iff
// i == j or some face contains both. Any face soup works: non-manifold edges,
// several components, faces listing a vertex twice (that pair adds nothing
// beyond the self-loop). Vertices in no face have only their self-loop.
// Errors: InvalidArgument if num_vertices < 0, or naming the first face with
// an index outside [0, num_vertices).
absl::StatusOr<VertexGraph> BuildVertexGraph(int num_vertices, const Faces& faces);

}  // namespace rigless
