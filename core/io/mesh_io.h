// Reading and writing triangle meshes in the common interchange formats.
//
// Formats, chosen by the file extension (case-insensitive): .obj, .ply, .off, .stl.
// Parsing and formatting are OpenMesh's readers and writers, but the data goes
// straight between them and rigless::Mesh, never through OpenMesh's halfedge
// mesh, so that
//   * vertices keep exactly the file's order (row i = the i-th vertex of the file),
//   * every face is kept: non-manifold edges and vertices, several connected
//     components, isolated vertices and degenerate faces (ValidateMesh in
//     core/geometry/validate.h decides what to drop). One exception is OpenMesh's OBJ
//     reader, which removes repeated corners from a face ("f 2 4 3 2" becomes
//     the triangle 2 4 3) and skips faces left with fewer than three; OFF and PLY
//     faces with repeated corners are returned as they are,
//   * polygons with more than three corners are fan-triangulated
//     (v0 v1 v2, v0 v2 v3, ...), in the file's face order.
// Only positions and faces are read; normals, colours, texture coordinates and
// materials are ignored.
//
// STL stores three positions per triangle and no shared vertices. For STL,
// ReadMesh returns what OpenMesh's STL reader produces: corners with bit-identical
// positions are merged into one vertex, vertices are numbered in order of first
// appearance in the file, and triangles whose corners merge into fewer than three
// distinct vertices are skipped by the reader. Two vertices at the same position
// therefore become one after an STL round trip, and a mesh's vertex order
// survives it only if each vertex first appears in index order in the faces.
//
// Thread safety: OpenMesh's reader and writer objects are process-wide singletons
// with per-call state, so ReadMesh and WriteMesh serialise on one internal mutex.
// They may be called from any thread; calls do not run concurrently.
#pragma once

#include <filesystem>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"

namespace rigless {

// Reads the mesh in `path`.
//
// Success: a Mesh whose vertices are the file's vertices in file order and whose
// faces are the file's faces (polygons fan-triangulated) in file order. No
// validation beyond indices being in range; call ValidateMesh for NaN, limits and
// degenerate faces.
// Errors (messages name the file):
//   NOT_FOUND         the file does not exist;
//   INVALID_ARGUMENT  the extension is not one of the four formats, the path is
//                     not a regular file, the reader cannot parse it, a face refers
//                     to a vertex index outside the file's vertices (the message
//                     names the face, counted from 0 over the faces the reader
//                     passes on, the corner and the index), or the file has no
//                     vertices or no faces.
absl::StatusOr<Mesh> ReadMesh(const std::filesystem::path& path);

// True if `path` has one of the extensions above (any case): ReadMesh and WriteMesh take it.
bool IsMeshFile(const std::filesystem::path& path);

// Writes `mesh` to `path` (overwriting it), format by extension as above.
//
// Every vertex is written in order (including unreferenced ones) and every face
// in order, as given; nothing is validated or dropped, except that face indices
// must be in range. OBJ and OFF are ASCII with 9 significant digits, so float
// coordinates read back bit-identical; PLY and STL are binary little-endian.
// Errors (messages name the file):
//   INVALID_ARGUMENT  unknown extension, or a face index outside [0, num_vertices);
//   INTERNAL          the writer failed (e.g. the folder does not exist or is not
//                     writable).
absl::Status WriteMesh(const std::filesystem::path& path, const Mesh& mesh);

}  // namespace rigless
