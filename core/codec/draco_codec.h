// Draco compression of rest meshes for upload and content addressing.
//
// The bytes EncodeDraco returns are what a client hashes (SHA-256) and uploads;
// DecodeDraco is what the server runs on untrusted uploads. The round trip that
// rigless relies on preserves the mesh exactly up to position quantisation:
//   * the decoded mesh has the input's vertex count and vertex order, including
//     vertices that no face uses;
//   * faces come back identical (same count, order, corner order);
//   * each coordinate of each vertex is within the quantisation step (below).
// This holds for any indexing a Mesh can hold: several connected components,
// non-manifold edges and vertices, isolated vertices. It is why the default
// method is Draco's sequential encoder: Draco's edgebreaker encoder is smaller
// but reorders vertices, duplicates vertices on non-manifold geometry and
// drops isolated ones (docs/draco.md measures what order preservation costs).
//
// Quantisation bound: Draco quantises positions on a grid of
// (1 << position_quantization_bits) - 1 steps spanning the largest bounding-box
// extent E (max over x, y, z of max - min), rounding to the nearest step, so
// every coordinate comes back within E / 2^bits of its input (half a step,
// with margin for float rounding); the Euclidean error per vertex is at most
// sqrt(3) times that.
//
// The bitstream is Draco's own (versioned by Draco, readable by any Draco
// 1.5 decoder, e.g. Blender's glTF importer or draco_decoder).
//
// Thread safety: both functions are pure and may run concurrently.
#pragma once

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"

namespace rigless {

enum class DracoMethod {
  // Faces and vertices in the Mesh's order; what rigless uses (see above).
  kSequential,
  // Draco's edgebreaker: ~2.5x smaller at 14 bits, but the decoded mesh's vertices are
  // reordered, vertices on non-manifold edges/vertices are duplicated and
  // isolated vertices are lost. Only for callers that need neither vertex
  // count nor order (e.g. archiving for viewing); never for rigless uploads.
  kEdgebreaker,
};

struct DracoOptions {
  // Bits per position coordinate, 1..30; 0 stores float32 positions unchanged
  // (lossless, about 12 bytes per vertex before entropy coding). Default 14:
  // error ≤ height / 16384, far below the 5-significant-digit precision of the
  // evaluation meshes' OBJ files and invisible at any render size we produce.
  int position_quantization_bits = 14;
  // 0..10 (Draco's "compression level", speed = 10 - level): higher is smaller
  // and slower. 0 stores quantised values without entropy coding. Default 7,
  // Draco's own default.
  int compression_level = 7;
  // See DracoMethod. Default kSequential (order preserving).
  DracoMethod method = DracoMethod::kSequential;
};

// Encodes `mesh` (positions and faces only).
//
// Success: the Draco bytes. Encoding the same mesh with the same options gives
// the same bytes (deterministic), so they can be content-addressed. With
// kSequential the bytes have been decoded once and checked against the
// contract above before they are returned (Draco 1.5.5's compressed face
// indices do not always decode; raw indices are then used instead), so
// encoding costs about one extra decode.
// Errors:
//   INVALID_ARGUMENT  options out of range; the mesh has no vertices; a vertex
//                     coordinate is not finite (message names the vertex); a
//                     face index is outside [0, num_vertices) (names the face);
//                     kSequential: more vertices than 3 × faces (a limit of
//                     Draco's decoder); kEdgebreaker: no faces.
//   INTERNAL          Draco failed to encode, or its bytes did not decode back
//                     to the mesh (message carries Draco's reason).
absl::StatusOr<std::string> EncodeDraco(const Mesh& mesh, const DracoOptions& options = {});

// Decodes a Draco triangle mesh produced by EncodeDraco or any Draco 1.5 encoder.
//
// `bytes` is untrusted: malformed input never crashes. Only the POSITION
// attribute (the first one, converted to float) and the faces are read; other
// attributes are ignored. Meshes encoded with kSequential come back with the
// encoder's vertex order (see the file comment).
// Errors:
//   INVALID_ARGUMENT  empty input; not a Draco bitstream; truncated or corrupt;
//                     a Draco point cloud instead of a triangle mesh; no 3-D
//                     position attribute; more vertices than int32 can index.
absl::StatusOr<Mesh> DecodeDraco(std::string_view bytes);

}  // namespace rigless
