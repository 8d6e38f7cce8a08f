// Per-vertex input features of the network (docs/network.md):
// [position(3), unit normal(3)] in the normalised frame of the mesh's REST
// pose. Used identically by serving and (through the Python bindings) by
// training, so that both see the same inputs.
//
// Pure function; thread-safe.
#pragma once

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/base/matrix.h"
#include "core/geometry/mesh.h"
#include "core/preprocess/normalize.h"

namespace rigless {

// Features of a rest mesh or a posed frame of it. `vertices` are in asset
// units; `normalization` is the REST mesh's (ComputeNormalization(rest)), also
// for posed frames; pass Normalization::Identity() for vertices already
// normalised. Positions are Normalize(vertices, normalization); normals are
// VertexNormals (normals.h) of the frame itself, so posed frames get their own
// normals, and zero rows for isolated vertices.
// Errors: as VertexNormals (face index out of range); InvalidArgument if
// normalization.scale is not positive and finite.
absl::StatusOr<VertexFeatureMatrix> VertexFeatures(const Vertices& vertices, const Faces& faces,
                                                   const Normalization& normalization);

}  // namespace rigless
