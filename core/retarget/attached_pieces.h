// Small loose pieces follow the body surface they sit on (docs/parts.md §Smooth weights).
//
// Characters carry pieces that are not connected to the body: eyes, buttons, buckles,
// held props, strands of hair. The network sees each on its own (a few proxy triangles
// with little context) and may give an eye the part of a hand, which then flies away from
// the face. A piece instead takes, vertex by vertex, the skinning weights of the nearest
// point of the body surface (the blend of that triangle's corners), so it moves with what it
// is attached to.
#pragma once

#include "core/geometry/mesh.h"
#include "core/skinning/articulation.h"

namespace rigless {

struct AttachedPiecesOptions {
  // A connected component is a loose piece when it has fewer than this fraction of the
  // mesh's vertices AND its bounding box diagonal is below `max_piece_size` × the mesh
  // height; every other component is body. Defaults 0.02 and 0.15: eyes, buttons, buckles,
  // small props; not the separately modelled limbs of blocky characters.
  double max_piece_vertex_fraction = 0.02;
  double max_piece_size = 0.15;
};

// Replaces the rows of `weights` (N×K, one per vertex of `mesh`) of every loose piece by the
// weights of the nearest body surface point. Does nothing when the mesh has no loose piece or
// no body (every component small). Returns the number of vertices changed.
// Preconditions: weights.rows() == mesh.num_vertices(), faces index the mesh.
int AttachLoosePieces(const Mesh& mesh, DenseWeights* weights,
                      const AttachedPiecesOptions& options = {});

}  // namespace rigless
