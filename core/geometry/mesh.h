// The triangle mesh every layer of rigless passes around.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace rigless {

// N×3 vertex positions, row-major so that a row is one vertex (x, y, z) and the
// buffer is the interleaved layout the wire formats and file formats use.
using Vertices = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;
// M×3 vertex indices of triangles, counter-clockwise seen from outside.
using Faces = Eigen::Matrix<int32_t, Eigen::Dynamic, 3, Eigen::RowMajor>;

// A triangle mesh: plain value type, cheap to move, copied only on purpose.
// Invariants are not enforced by the type; core/io/validate.h checks them
// (finite coordinates, face indices in range, no degenerate faces).
struct Mesh {
  Vertices vertices;  // N×3, in the asset's units unless a function says otherwise
  Faces faces;        // M×3, indices into vertices

  int num_vertices() const { return static_cast<int>(vertices.rows()); }
  int num_faces() const { return static_cast<int>(faces.rows()); }
};

}  // namespace rigless
