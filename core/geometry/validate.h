// Checking a mesh from an untrusted source (upload, file) before any maths sees it.
#pragma once

#include <string_view>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"

namespace rigless {

// Upper bounds on the size of one mesh. The defaults are about 300 times the
// largest character in shared/assets (7.5k vertices) and keep one mesh under
// ~72 MB of positions and faces, so a replica can hold a few dozen.
struct MeshLimits {
  // Most vertices accepted. Default 2'000'000.
  int max_vertices = 2'000'000;
  // Most triangles accepted (before degenerate ones are dropped). Default 4'000'000.
  int max_faces = 4'000'000;
  // Largest |coordinate| accepted. Default 1e8: 100 km in metres, beyond any character in
  // any unit, and small enough that every squared distance and squared cross product of
  // edges the geometry code forms stays finite in float32 (FLT_MAX is 3.4e38). Past it,
  // nearest-triangle searches saw only infinite distances (found by fuzz/draco_fuzzer).
  float max_abs_coordinate = 1e8f;
};

// A face with distinct corners counts as zero-area when its area is below this
// fraction of the squared bounding-box diagonal. That catches exactly collinear
// corners (area 0 up to double rounding) and triangles whose sides are ~1e-7 of
// the mesh size, i.e. at float resolution, whose normals are noise; thin but
// real slivers are kept, since dropping them would open holes in the surface.
inline constexpr double kZeroAreaRelativeTolerance = 1e-14;

// What ValidateMesh changed in a mesh it accepted.
struct ValidationReport {
  // Faces dropped because two or three corners are the same vertex index.
  int degenerate_faces_dropped = 0;
  // Faces dropped because their corners are distinct but their area is below
  // kZeroAreaRelativeTolerance × (bounding-box diagonal)².
  int zero_area_faces_dropped = 0;
};

// Checks `mesh` and drops its degenerate faces in place.
//
// `mesh_name` says which mesh this is to the user ("target rest mesh",
// "upload 3f2a…"); every error message starts with it, e.g.
//   "target rest mesh: vertex 17 has a NaN y coordinate".
//
// Checks, in this order (the first failure is returned):
//   1. not empty: at least one vertex and one face;
//   2. vertex and face counts within `limits`;
//   3. every coordinate finite and within ±limits.max_abs_coordinate (the message
//      names the vertex index and axis);
//   4. every face index in [0, num_vertices) (names face, corner, value and
//      vertex count).
// Then faces with a repeated index, and faces whose area is below the relative
// tolerance (bounding box of all vertices), are removed from mesh.faces; the
// remaining faces keep their order and the vertices are never touched (so
// vertex indices, and the order results are returned in, stay the caller's).
//
// Success: the report of dropped faces; `mesh` now has only usable faces.
// Errors: INVALID_ARGUMENT for every failure above, including a mesh over a
// limit (the request, not the server, is at fault: retrying cannot succeed) and
// a mesh whose faces are all degenerate. On error `mesh` is left unchanged.
// Thread safety: touches only its arguments.
absl::StatusOr<ValidationReport> ValidateMesh(std::string_view mesh_name, Mesh& mesh,
                                              const MeshLimits& limits = {});

// Checks the positions of a posed frame (an animation frame of a mesh, from an untrusted
// source) with the same coordinate bound as ValidateMesh's check 3: every coordinate finite
// and within ±limits.max_abs_coordinate. Past the bound a frame is refused rather than
// transferred: the normalisation and the network would otherwise turn it into far-away or
// infinite results without an error. `frame_name` starts the message, which names the
// vertex, the axis and the value, e.g.
//   "posed frame of mesh 7f669ca5596e: vertex 17 has y coordinate 1e+31, beyond the limit
//    of ±1e+08 (max_abs_coordinate)".
// Errors: INVALID_ARGUMENT. Thread safety: touches only its arguments.
absl::Status ValidateFrame(std::string_view frame_name, const Vertices& positions,
                           const MeshLimits& limits = {});

}  // namespace rigless
