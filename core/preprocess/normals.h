// Per-vertex unit normals as the network's input feature (docs/network.md):
// the normalised sum of the UNIT normals of the faces incident to a vertex
// (unweighted by area or angle, so that tessellation density of a part does
// not tilt it). Face normals follow the counter-clockwise winding of Faces.
//
// Pure function; thread-safe.
#pragma once

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"

namespace rigless {

// N×3 vertex normals, each of unit length or exactly zero:
// - a degenerate face contributes nothing: zero area, or so thin that
//   |e1 × e2| ≤ 1e-12 |e1| |e2| for its edges e1, e2 from the first corner
//   (its normal direction would be rounding noise);
// - a vertex with no non-degenerate incident face (isolated vertex), or whose
//   unit face normals cancel (sum shorter than 1e-6, e.g. two faces glued
//   back to back) gets (0, 0, 0). Zero, not an arbitrary axis: the feature
//   then says "no orientation" rather than a wrong one.
// A face listing one vertex twice counts for that vertex once per listing
// (and is degenerate anyway).
// Errors: InvalidArgument naming the first face with an index outside [0, N).
absl::StatusOr<Vertices> VertexNormals(const Vertices& vertices, const Faces& faces);

}  // namespace rigless
