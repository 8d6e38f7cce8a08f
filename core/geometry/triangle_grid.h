// Nearest-triangle queries: which triangle of a mesh is closest to a point, and
// where on it (barycentric coordinates). Used to map the vertices of a full
// mesh onto its decimated proxy (core/preprocess/proxy.h).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "core/geometry/mesh.h"

namespace rigless {

struct ClosestPoint {
  int32_t triangle = -1;  // index into the Faces the query ran on; -1 = none
  // Weights of the triangle's corners (faces row order), each ≥ 0, summing to 1.
  Eigen::Vector3f barycentric = Eigen::Vector3f::Zero();
  float squared_distance = 0;  // from the query point to the closest point
};

// Closest point to `p` on triangle (a, b, c), as barycentric weights of a, b, c.
// Degenerate triangles (collinear or coincident corners) give the closest point
// on their edges. `triangle` of the result is left at -1.
ClosestPoint ClosestPointOnTriangle(const Eigen::Vector3f& p, const Eigen::Vector3f& a,
                                    const Eigen::Vector3f& b, const Eigen::Vector3f& c);

// Reference implementation: tests every triangle in `triangles` (indices into
// `faces`; all of them when empty). Ties go to the earliest triangle.
ClosestPoint NearestTriangleBruteForce(const Vertices& vertices, const Faces& faces,
                                       std::span<const int32_t> triangles,
                                       const Eigen::Vector3f& p);

// A uniform grid over a set of triangles, for fast exact nearest-triangle
// queries (same answer as NearestTriangleBruteForce up to ties between
// triangles at equal distance).
//
// Cells are about the size of the triangles, each triangle is listed in every
// cell its bounding box overlaps, and a query searches shells of cells outward
// from the point until no unsearched cell can hold a closer triangle, so points
// far from the mesh are answered correctly too (just more slowly).
//
// Thread safety: immutable after construction; Nearest may run concurrently.
class TriangleGrid {
 public:
  // Indexes `triangles` (indices into `faces`; all faces when empty). The grid
  // copies the corner positions it needs and keeps no reference to the inputs.
  // Preconditions: face indices are in range; coordinates are finite.
  TriangleGrid(const Vertices& vertices, const Faces& faces, std::span<const int32_t> triangles);

  bool empty() const { return triangle_ids_.empty(); }
  int num_triangles() const { return static_cast<int>(triangle_ids_.size()); }

  // The triangle nearest to `p`, with `triangle` as an index into the faces
  // given to the constructor. Returns triangle = -1 only when the grid is empty.
  ClosestPoint Nearest(const Eigen::Vector3f& p) const;

 private:
  int CellIndex(int x, int y, int z) const { return (z * dims_[1] + y) * dims_[0] + x; }
  void VisitCell(int cell, const Eigen::Vector3f& p, ClosestPoint& best) const;

  std::vector<int32_t> triangle_ids_;  // local triangle → index into the faces
  std::vector<float> corners_;         // 9 floats per local triangle: a, b, c
  Eigen::Vector3f origin_ = Eigen::Vector3f::Zero();
  float cell_size_ = 1;
  int dims_[3] = {1, 1, 1};
  std::vector<int32_t> cell_start_;  // CSR: cells' triangle lists, size cells + 1
  std::vector<int32_t> cell_items_;  // local triangle indices
};

}  // namespace rigless
