// One pose transfer through the network, with every intermediate kept
// (docs/weights-format.md §Inference, the golden-file quantities): skinning of
// both rest meshes, part centres, part codes, the analytic source transforms
// T^s (core/skinning/rigid_fit.h), the decoder and the final dense LBS
// (core/skinning/articulation.h).
//
// Everything is in the normalised frames of the rest meshes. Pure function of
// its arguments and the immutable network; thread-safe with one Workspace per
// concurrent call.
#pragma once

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "core/model/network.h"
#include "core/preprocess/features.h"
#include "core/preprocess/graph.h"
#include "core/skinning/articulation.h"

namespace rigless {

// A mesh as the network sees it.
struct NetworkMesh {
  Vertices vertices;             // N×3, normalised frame of its rest mesh
  VertexFeatureMatrix features;  // N×6 [position, unit normal]
  VertexGraph graph;             // one-ring + self-loops
};

// Features and graph of an already normalised mesh (VertexFeatures with the
// identity normalisation, BuildVertexGraph). Errors: as those.
absl::StatusOr<NetworkMesh> MakeNetworkMesh(const Vertices& normalised, const Faces& faces);

struct PoseTransferTrace {
  DenseWeights source_weights, target_weights;  // W (N×K)
  PartCentres source_centres, target_centres;   // rest part centres C (K×3)
  PartCodes source_rest_codes;                  // Z̄ˢ (K×P)
  PartCodes source_posed_codes;                 // Zˢ (K×P)
  PartCodes target_rest_codes;                  // Z̄ᵗ (K×P)
  PartTransformVectors source_transforms;       // Tˢ (K×7)
  DecoderOutput decoder;                        // raw u and T̂ (K×7 each)
  Vertices vertices;                            // reposed target (Nₜ×3)
};

// Reposes `target_rest` like `source_posed` (a frame of `source_rest`: same
// vertex count, order and graph; its features carry its own normals).
// Part centres are ComputePartCentres (articulation.h), Tˢ is PartRigidFitter
// (argmax weighting), T̂ is the decoder's with the parts the source lacks attached
// to their template ancestors (AttachAbsentParts), LBS is LbsReference with all K
// weights.
// Errors: InvalidArgument when source_posed and source_rest differ in vertex
// count, and the errors of the network and skinning functions.
absl::StatusOr<PoseTransferTrace> TransferPoseTrace(const PoseTransferNetwork& network,
                                                    const NetworkMesh& source_rest,
                                                    const NetworkMesh& source_posed,
                                                    const NetworkMesh& target_rest,
                                                    Workspace* workspace = nullptr);

}  // namespace rigless
