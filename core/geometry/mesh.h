// The triangle mesh every layer of rigless passes around.
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "core/base/matrix.h"

namespace rigless {

// A triangle mesh: plain value type, cheap to move, copied only on purpose.
// Invariants are not enforced by the type; core/geometry/validate.h checks them
// (finite coordinates, face indices in range, no degenerate faces).
struct Mesh {
  Vertices vertices;  // N×3, in the asset's units unless a function says otherwise
  Faces faces;        // M×3, indices into vertices

  int num_vertices() const { return static_cast<int>(vertices.rows()); }
  int num_faces() const { return static_cast<int>(faces.rows()); }
};

}  // namespace rigless
