#include "core/model/transfer.h"

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/skinning/rigid_fit.h"

namespace rigless {

absl::StatusOr<NetworkMesh> MakeNetworkMesh(const Vertices& normalised, const Faces& faces) {
  NetworkMesh mesh;
  mesh.vertices = normalised;
  RIGLESS_ASSIGN_OR_RETURN(mesh.features,
                           VertexFeatures(normalised, faces, Normalization::Identity()));
  RIGLESS_ASSIGN_OR_RETURN(mesh.graph,
                           BuildVertexGraph(static_cast<int>(normalised.rows()), faces));
  return mesh;
}

absl::StatusOr<PoseTransferTrace> TransferPoseTrace(const PoseTransferNetwork& net,
                                                    const NetworkMesh& source_rest,
                                                    const NetworkMesh& source_posed,
                                                    const NetworkMesh& target_rest,
                                                    Workspace* workspace) {
  if (source_posed.vertices.rows() != source_rest.vertices.rows()) {
    return absl::InvalidArgumentError(
        absl::StrCat("source posed frame has ", source_posed.vertices.rows(),
                     " vertices, source rest has ", source_rest.vertices.rows()));
  }
  Workspace local;
  Workspace* ws = workspace ? workspace : &local;
  PoseTransferTrace t;
  RIGLESS_ASSIGN_OR_RETURN(t.source_weights,
                           net.PredictSkinning(source_rest.features, source_rest.graph, ws));
  RIGLESS_ASSIGN_OR_RETURN(t.target_weights,
                           net.PredictSkinning(target_rest.features, target_rest.graph, ws));
  RIGLESS_ASSIGN_OR_RETURN(t.source_centres,
                           ComputePartCentres(source_rest.vertices, t.source_weights));
  RIGLESS_ASSIGN_OR_RETURN(t.target_centres,
                           ComputePartCentres(target_rest.vertices, t.target_weights));
  const DenseWeights source_h = net.PartPoolingWeights(t.source_weights);
  const DenseWeights target_h = net.PartPoolingWeights(t.target_weights);
  RIGLESS_ASSIGN_OR_RETURN(t.source_rest_codes,
                           net.Encode(source_rest.features, source_rest.graph, source_h, ws));
  RIGLESS_ASSIGN_OR_RETURN(t.source_posed_codes,
                           net.Encode(source_posed.features, source_rest.graph, source_h, ws));
  RIGLESS_ASSIGN_OR_RETURN(t.target_rest_codes,
                           net.Encode(target_rest.features, target_rest.graph, target_h, ws));
  RIGLESS_ASSIGN_OR_RETURN(PartRigidFitter fitter,
                           PartRigidFitter::Create(source_rest.vertices, t.source_weights));
  RIGLESS_ASSIGN_OR_RETURN(PartTransforms source_fit, fitter.Fit(source_posed.vertices));
  t.source_transforms = EncodePartTransforms(source_fit);
  RIGLESS_ASSIGN_OR_RETURN(t.decoder, net.Decode(t.source_posed_codes - t.source_rest_codes,
                                                 t.target_rest_codes, t.source_transforms));
  RIGLESS_ASSIGN_OR_RETURN(PartTransforms decoded, DecodePartTransforms(t.decoder.transforms));
  RIGLESS_ASSIGN_OR_RETURN(PartTransforms target_fit,
                           AttachAbsentParts(decoded, PresentParts(t.source_weights),
                                             net.config().part_parents, t.target_centres));
  RIGLESS_ASSIGN_OR_RETURN(t.vertices, LbsReference(target_rest.vertices, t.target_weights,
                                                    t.target_centres, target_fit));
  return t;
}

}  // namespace rigless
