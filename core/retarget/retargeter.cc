#include "core/retarget/retargeter.h"

#include <chrono>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/preprocess/features.h"
#include "core/retarget/attached_pieces.h"

namespace rigless {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

template <typename Matrix>
size_t MatrixBytes(const Matrix& m) {
  return static_cast<size_t>(m.size()) * sizeof(typename Matrix::Scalar);
}

// Adds `name` to the front of an error so that a caller serving many meshes
// can tell which one failed.
absl::Status Named(std::string_view name, const absl::Status& status) {
  if (status.ok()) return status;
  return absl::Status(status.code(),
                      absl::StrCat(std::string(name), ": ", std::string(status.message())));
}

}  // namespace

size_t PreparedMesh::ByteSize() const {
  size_t bytes = sizeof(*this) + name.size();
  bytes += MatrixBytes(mesh.vertices) + MatrixBytes(mesh.faces);
  if (!proxy.identity) bytes += MatrixBytes(proxy.mesh.vertices) + MatrixBytes(proxy.mesh.faces);
  bytes += proxy.triangle.size() * sizeof(int32_t) + MatrixBytes(proxy.barycentric);
  bytes += proxy.source_vertex.size() * sizeof(int32_t);
  bytes += MatrixBytes(proxy_rest.vertices) + MatrixBytes(proxy_rest.features);
  bytes +=
      (proxy_rest.graph.row_offsets.size() + proxy_rest.graph.neighbours.size()) * sizeof(int32_t);
  bytes += MatrixBytes(proxy_weights) + MatrixBytes(proxy_pooling) + MatrixBytes(centres);
  bytes += MatrixBytes(rest_codes) + MatrixBytes(weights.parts) + MatrixBytes(weights.weights);
  bytes += MatrixBytes(normalized_vertices) + present_parts.size() / 8;
  // The fitter keeps per-vertex part labels and per-part sums of the proxy.
  bytes += static_cast<size_t>(proxy_rest.vertices.rows()) * (sizeof(int32_t) + 4 * sizeof(float));
  return bytes;
}

std::vector<int32_t> PreparedMesh::PartIds() const {
  std::vector<int32_t> ids(weights.parts.rows());
  // TopK sorts each row by weight, largest first.
  for (Eigen::Index i = 0; i < weights.parts.rows(); ++i) ids[i] = weights.parts(i, 0);
  return ids;
}

absl::StatusOr<std::unique_ptr<Retargeter>> Retargeter::Create(
    std::shared_ptr<const PoseTransferNetwork> network, const RetargeterOptions& options) {
  if (network == nullptr) return absl::InvalidArgumentError("Retargeter needs a loaded network");
  if (options.lbs_top_k < 1 || options.lbs_top_k > 8) {
    return absl::InvalidArgumentError(
        absl::StrCat("RetargeterOptions.lbs_top_k is ", options.lbs_top_k, "; allowed 1..8"));
  }
  if (options.proxy_max_faces < 0) {
    return absl::InvalidArgumentError(absl::StrCat("RetargeterOptions.proxy_max_faces is ",
                                                   options.proxy_max_faces,
                                                   "; allowed 0 (model default) or more"));
  }
  const int budget =
      options.proxy_max_faces > 0 ? options.proxy_max_faces : network->config().proxy_face_budget;
  return std::unique_ptr<Retargeter>(new Retargeter(std::move(network), options, budget));
}

absl::StatusOr<std::shared_ptr<const PreparedMesh>> Retargeter::PrepareMesh(
    Mesh mesh, std::string_view name, const PrepareControl& control,
    PrepareTimings* timings) const {
  PrepareTimings local_timings;
  PrepareTimings& t = timings != nullptr ? *timings : local_timings;
  t = {};
  Clock::time_point start = Clock::now();
  // Ends the current stage: its time into `stage`, and the next one starts.
  const auto lap = [&start](double& stage) {
    const Clock::time_point now = Clock::now();
    stage = std::chrono::duration<double>(now - start).count();
    start = now;
  };
  RIGLESS_RETURN_IF_ERROR(control.Check());
  auto prepared = std::make_shared<PreparedMesh>();
  prepared->name = std::string(name);
  absl::StatusOr<ValidationReport> report = ValidateMesh(name, mesh, options_.limits);
  if (!report.ok()) return report.status();
  prepared->degenerate_faces_dropped =
      report->degenerate_faces_dropped + report->zero_area_faces_dropped;

  RIGLESS_RETURN_IF_ERROR(control.Check());
  absl::StatusOr<Normalization> normalization = ComputeNormalization(mesh.vertices);
  if (!normalization.ok()) return Named(name, normalization.status());
  prepared->normalization = *normalization;
  lap(t.validate);

  RIGLESS_RETURN_IF_ERROR(control.Check());
  absl::StatusOr<Proxy> proxy = BuildProxy(mesh, ProxyOptions{.max_faces = proxy_max_faces_});
  lap(t.proxy);
  if (!proxy.ok()) return Named(name, proxy.status());
  prepared->proxy = *std::move(proxy);

  RIGLESS_RETURN_IF_ERROR(control.Check());
  const Vertices proxy_normalized = Normalize(prepared->proxy.mesh.vertices, *normalization);
  absl::StatusOr<NetworkMesh> network_mesh =
      MakeNetworkMesh(proxy_normalized, prepared->proxy.mesh.faces);
  if (!network_mesh.ok()) return Named(name, network_mesh.status());
  prepared->proxy_rest = *std::move(network_mesh);
  lap(t.features);

  RIGLESS_RETURN_IF_ERROR(control.Check());
  Workspace workspace;
  const NetworkMesh& rest = prepared->proxy_rest;
  absl::StatusOr<DenseWeights> weights =
      network_->PredictSkinning(rest.features, rest.graph, &workspace);
  if (!weights.ok()) return Named(name, weights.status());
  prepared->proxy_weights = *std::move(weights);
  prepared->proxy_pooling = network_->PartPoolingWeights(prepared->proxy_weights);

  RIGLESS_RETURN_IF_ERROR(control.Check());
  absl::StatusOr<PartCentres> centres = ComputePartCentres(rest.vertices, prepared->proxy_weights);
  if (!centres.ok()) return Named(name, centres.status());
  prepared->centres = *std::move(centres);
  prepared->present_parts = PresentParts(prepared->proxy_weights);
  lap(t.predictor);

  RIGLESS_RETURN_IF_ERROR(control.Check());
  absl::StatusOr<PartCodes> codes =
      network_->Encode(rest.features, rest.graph, prepared->proxy_pooling, &workspace);
  lap(t.rest_encode);
  if (!codes.ok()) return Named(name, codes.status());
  prepared->rest_codes = *std::move(codes);

  RIGLESS_RETURN_IF_ERROR(control.Check());
  // Weights of every original vertex, barycentric from the proxy; the network
  // never sees the full mesh, only LBS does.
  DenseWeights full_weights = ProxyToOriginal(prepared->proxy, prepared->proxy_weights);
  // Loose pieces (eyes, buttons, held props) move with the body surface they sit on.
  prepared->loose_piece_vertices = AttachLoosePieces(mesh, &full_weights);
  absl::StatusOr<SparseWeights> sparse = TopK(full_weights, options_.lbs_top_k);
  lap(t.weights);
  if (!sparse.ok()) return Named(name, sparse.status());
  prepared->weights = *std::move(sparse);

  RIGLESS_RETURN_IF_ERROR(control.Check());
  absl::StatusOr<PartRigidFitter> fitter =
      PartRigidFitter::Create(rest.vertices, prepared->proxy_weights);
  if (!fitter.ok()) return Named(name, fitter.status());
  prepared->fitter = std::make_unique<PartRigidFitter>(*std::move(fitter));

  // Proxy vertices sit on original vertices (Proxy::source_vertex), so their
  // rows of the full mesh's LBS weights are the proxy's LBS weights: the
  // refinement optimises the same blend that poses the output.
  const std::vector<int32_t>& on_original = prepared->proxy.source_vertex;
  SparseWeights proxy_lbs;
  proxy_lbs.num_parts = prepared->weights.num_parts;
  proxy_lbs.parts.resize(static_cast<Eigen::Index>(on_original.size()),
                         prepared->weights.influences());
  proxy_lbs.weights.resize(proxy_lbs.parts.rows(), proxy_lbs.parts.cols());
  for (size_t p = 0; p < on_original.size(); ++p) {
    const auto row = static_cast<Eigen::Index>(p);
    proxy_lbs.parts.row(row) = prepared->weights.parts.row(on_original[p]);
    proxy_lbs.weights.row(row) = prepared->weights.weights.row(on_original[p]);
  }
  absl::StatusOr<RefineProblem> refine = RefineProblem::Create(
      rest.vertices, prepared->proxy.mesh.faces, proxy_lbs, prepared->centres);
  if (!refine.ok()) return Named(name, refine.status());
  prepared->refine_problem = std::make_unique<const RefineProblem>(*std::move(refine));

  prepared->normalized_vertices = Normalize(mesh.vertices, *normalization);
  prepared->mesh = std::move(mesh);
  lap(t.fitting);
  return std::shared_ptr<const PreparedMesh>(std::move(prepared));
}

absl::StatusOr<Vertices> Retargeter::RetargetFrame(const PreparedMesh& source,
                                                   const Vertices& source_posed,
                                                   const PreparedMesh& target,
                                                   const FrameOptions& options,
                                                   FrameTimings* timings) const {
  // Both halves take a null `timings`.
  RIGLESS_ASSIGN_OR_RETURN(PartTransforms transforms,
                           PartMotion(source, source_posed, target, options, timings));
  return PoseTarget(target, transforms, timings);
}

absl::StatusOr<PartTransforms> Retargeter::PartMotion(const PreparedMesh& source,
                                                      const Vertices& source_posed,
                                                      const PreparedMesh& target,
                                                      const FrameOptions& options,
                                                      FrameTimings* timings) const {
  if (source_posed.rows() != source.mesh.num_vertices()) {
    return absl::InvalidArgumentError(
        absl::StrCat("posed frame of ", source.name, " has ", source_posed.rows(),
                     " vertices, its rest mesh has ", source.mesh.num_vertices()));
  }
  FrameTimings local_timings;
  FrameTimings& t = timings != nullptr ? *timings : local_timings;

  Clock::time_point start = Clock::now();
  const std::vector<int32_t>& gather = source.proxy.source_vertex;
  Vertices posed_proxy(static_cast<Eigen::Index>(gather.size()), 3);
  for (size_t p = 0; p < gather.size(); ++p) {
    posed_proxy.row(static_cast<Eigen::Index>(p)) = source_posed.row(gather[p]);
  }
  // The rest mesh's bound holds for its frames too: past it the normalisation and the
  // network turn a frame into far-away or infinite results without an error.
  RIGLESS_RETURN_IF_ERROR(
      ValidateFrame(absl::StrCat("posed frame of ", source.name), source_posed, options_.limits));
  posed_proxy = Normalize(posed_proxy, source.normalization);
  RIGLESS_ASSIGN_OR_RETURN(
      VertexFeatureMatrix features,
      VertexFeatures(posed_proxy, source.proxy.mesh.faces, Normalization::Identity()));
  t.features = SecondsSince(start);

  PartTransforms transforms;
  start = Clock::now();
  RIGLESS_ASSIGN_OR_RETURN(PartTransforms source_fit, source.fitter->Fit(posed_proxy));
  t.kabsch = SecondsSince(start);
  if (options.use_decoder) {
    start = Clock::now();
    // One per thread, kept: it grows to the largest proxy once instead of allocating and
    // zeroing megabytes of message buffers every frame.
    thread_local Workspace workspace;
    RIGLESS_ASSIGN_OR_RETURN(
        PartCodes posed_codes,
        network_->Encode(features, source.proxy_rest.graph, source.proxy_pooling, &workspace));
    t.encoder = SecondsSince(start);
    start = Clock::now();
    RIGLESS_ASSIGN_OR_RETURN(DecoderOutput decoded,
                             network_->Decode(posed_codes - source.rest_codes, target.rest_codes,
                                              EncodePartTransforms(source_fit)));
    RIGLESS_ASSIGN_OR_RETURN(transforms, DecodePartTransforms(decoded.transforms));
    t.decoder = SecondsSince(start);
  } else {
    transforms = std::move(source_fit);
  }
  // Parts the source lacks (a human's tail) follow their nearest ancestor it has.
  RIGLESS_ASSIGN_OR_RETURN(transforms,
                           AttachAbsentParts(transforms, source.present_parts,
                                             network_->config().part_parents, target.centres));

  if (options.refine.iterations > 0) {
    start = Clock::now();
    RIGLESS_ASSIGN_OR_RETURN(transforms, target.refine_problem->Refine(transforms, options.refine));
    t.refine = SecondsSince(start);
  }
  if (options.filter != nullptr) {
    RIGLESS_ASSIGN_OR_RETURN(transforms, options.filter->Apply(transforms));
  }
  return transforms;
}

absl::StatusOr<Vertices> Retargeter::PoseTarget(const PreparedMesh& target,
                                                const PartTransforms& transforms,
                                                FrameTimings* timings) {
  FrameTimings local_timings;
  FrameTimings& t = timings != nullptr ? *timings : local_timings;
  const Clock::time_point start = Clock::now();
  // Back to asset units inside the blend (one pass over the target, no second array).
  Vertices out;
  RIGLESS_RETURN_IF_ERROR(
      LbsTopK(target.normalized_vertices, target.weights, target.centres, transforms, &out,
              Denormalizing(target.normalization.centre, target.normalization.scale)));
  t.lbs = SecondsSince(start);
  return out;
}

}  // namespace rigless
