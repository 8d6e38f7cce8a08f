// The one entry point of pose transfer (docs/architecture.md):
//
//   PrepareMesh(mesh) -> PreparedMesh       once per rest mesh; immutable, cacheable
//   RetargetFrame(source, posed frame, target)   per frame
//
// PrepareMesh validates the mesh, normalises it (bbox centre, Y height), builds
// the network's proxy when the mesh exceeds the model's face budget, predicts
// skinning weights W on the proxy, transfers them to every original vertex (loose
// pieces take their body surface's weights: attached_pieces.h; top-k for LBS), and
// encodes the rest mesh (part codes Z̄). RetargetFrame runs only what
// depends on the frame: the posed source proxy is gathered from the full frame,
// its part codes Zˢ and analytic part transforms Tˢ are computed, the decoder
// predicts the target's part transforms T̂, and LBS poses the full-resolution
// target. Output vertices are in the target's units and original vertex order.
#pragma once

#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "core/geometry/validate.h"
#include "core/model/network.h"
#include "core/model/transfer.h"
#include "core/preprocess/normalize.h"
#include "core/preprocess/proxy.h"
#include "core/retarget/refine.h"
#include "core/retarget/temporal_filter.h"
#include "core/skinning/articulation.h"
#include "core/skinning/rigid_fit.h"

namespace rigless {

struct RetargeterOptions {
  // Limits every prepared mesh must satisfy (core/geometry/validate.h defaults).
  MeshLimits limits;
  // Proxy face budget; 0 (default) = the model's own budget (ModelConfig::
  // proxy_face_budget, the size it was trained on). Changing it changes results.
  int proxy_max_faces = 0;
  // Parts blended per vertex in the final LBS, 1..8. Default 8: the error
  // against all K parts is below 1e-3 of the height on realistic weights
  // (core/skinning/articulation_test.cc) and the cost is K/8 lower.
  int lbs_top_k = 8;
};

// Everything about one rest mesh that does not depend on a frame.
// Immutable after PrepareMesh; share it between threads and requests freely.
struct PreparedMesh {
  std::string name;  // for error messages ("source rest mesh", a hash, ...)
  Mesh mesh;         // validated rest mesh, original order, asset units
  int degenerate_faces_dropped = 0;
  Normalization normalization;      // of the rest mesh
  Proxy proxy;                      // network-sized stand-in (identity when within budget)
  NetworkMesh proxy_rest;           // normalised proxy, its features and graph
  DenseWeights proxy_weights;       // W on the proxy (N_proxy×K)
  DenseWeights proxy_pooling;       // H on the proxy (column-normalised W)
  PartCentres centres;              // C (K×3), normalised frame, from the proxy
  std::vector<bool> present_parts;  // K: parts this mesh has, as a source (PresentParts)
  PartCodes rest_codes;             // Z̄ (K×P)
  SparseWeights weights;            // top-k W on every ORIGINAL vertex, for LBS
  int loose_piece_vertices = 0;     // vertices given their body surface's W (attached_pieces.h)
  Vertices normalized_vertices;     // mesh.vertices in the normalised frame (LBS input)
  std::unique_ptr<PartRigidFitter> fitter;  // Tˢ of frames of this mesh as a source
  // Edge-length refinement of T̂ on the proxy, for frames of this mesh as a target.
  std::unique_ptr<const RefineProblem> refine_problem;

  // Approximate heap bytes held (for byte-bounded caches).
  size_t ByteSize() const;
  // Per original vertex: its most weighted part (for pictures and GetSkinning).
  std::vector<int32_t> PartIds() const;
};

// Lets the caller of PrepareMesh stop it early (a server whose clients have all gone, a
// deadline). `check` is called before each stage (validation, normalisation, proxy,
// network features, skinning, part centres, part codes, rigid fitting, weights on the
// original vertices, refinement set-up); a non-OK status ends PrepareMesh with that
// status. A running stage is not interrupted, so a stop takes effect after the stage in
// progress (for a large mesh the proxy, core/geometry, is the longest). Default: no check.
struct PrepareControl {
  std::function<absl::Status()> check;

  absl::Status Check() const { return check ? check() : absl::OkStatus(); }
};

// The options of one RetargetFrame call (one frame; the service builds them from a request's
// v1::TransferOptions).
struct FrameOptions {
  // false: the analytic baseline of docs/evaluation.md (T̂ = Tˢ, no decoder).
  bool use_decoder = true;
  // Inference-time refinement of the part transforms on the target's proxy
  // (core/retarget/refine.h) before the full-resolution LBS. Default
  // iterations 0: off. Applies to the analytic transforms too.
  RefineOptions refine = {};
  // Per-stream temporal smoothing of the final part transforms (after refinement),
  // owned by the caller and updated by every RetargetFrame that gets it. Default null: off.
  PartTransformFilter* filter = nullptr;
};

// Wall-clock seconds of the stages of one RetargetFrame (for metrics and benchmarks).
struct FrameTimings {
  double features = 0;  // gather + normalise the posed proxy, its normals
  double encoder = 0;   // Zˢ
  double kabsch = 0;    // Tˢ
  double decoder = 0;   // T̂
  double refine = 0;    // FrameOptions::refine (0 when off)
  double lbs = 0;       // full-resolution target
};

// Wall-clock seconds of the stages of one PrepareMesh (for metrics and
// benchmarks); they add up to the whole call up to a few copies.
struct PrepareTimings {
  double validate = 0;     // ValidateMesh and the normalisation of the rest mesh
  double proxy = 0;        // BuildProxy
  double features = 0;     // the normalised proxy's features and graph
  double predictor = 0;    // W on the proxy, its pooling H, the part centres
  double rest_encode = 0;  // Z̄
  double weights = 0;      // W carried to every original vertex, top-k for LBS
  double fitting = 0;      // the rigid fitter, the refinement problem, normalised vertices
};

class Retargeter {
 public:
  // Errors: InvalidArgument for an option out of range (names the field).
  static absl::StatusOr<std::unique_ptr<Retargeter>> Create(
      std::shared_ptr<const PoseTransferNetwork> network, const RetargeterOptions& options = {});

  // Errors: InvalidArgument naming `name` for a mesh that fails validation
  // (empty, non-finite, bad face index, over a limit, zero height), the errors of
  // proxy building and the network, and whatever `control.check` returned when it
  // stopped the preparation. Thread-safe. `timings`, when given, receives the
  // stages' times (on error, those of the stages that ran).
  absl::StatusOr<std::shared_ptr<const PreparedMesh>> PrepareMesh(
      Mesh mesh, std::string_view name, const PrepareControl& control = {},
      PrepareTimings* timings = nullptr) const;

  // Reposes `target` like `source_posed`, a frame of `source` (N_source×3, same
  // vertex order as source.mesh, its units). Returns N_target×3 in the target's
  // units and vertex order. Errors: InvalidArgument if the frame has the wrong
  // vertex count or a coordinate that is not finite or beyond
  // RetargeterOptions::limits.max_abs_coordinate (names the vertex; ValidateFrame).
  // Thread-safe.
  absl::StatusOr<Vertices> RetargetFrame(const PreparedMesh& source, const Vertices& source_posed,
                                         const PreparedMesh& target,
                                         const FrameOptions& options = {},
                                         FrameTimings* timings = nullptr) const;

  // RetargetFrame in two halves, for callers that send the part motion instead of the
  // vertices (the transforms stream): PartMotion gives the target's K final part transforms
  // (decoder, absent parts, refinement and the filter applied), in the target's normalised
  // frame about its part centres; PoseTarget applies any such transforms to the target
  // (top-k LBS, back to asset units). PoseTarget(target, *PartMotion(...)) is exactly
  // RetargetFrame(...). Errors as RetargetFrame; PoseTarget: InvalidArgument for a
  // transform count other than the target's K.
  absl::StatusOr<PartTransforms> PartMotion(const PreparedMesh& source,
                                            const Vertices& source_posed,
                                            const PreparedMesh& target,
                                            const FrameOptions& options = {},
                                            FrameTimings* timings = nullptr) const;
  static absl::StatusOr<Vertices> PoseTarget(const PreparedMesh& target,
                                             const PartTransforms& transforms,
                                             FrameTimings* timings = nullptr);

  const PoseTransferNetwork& network() const { return *network_; }
  int proxy_max_faces() const { return proxy_max_faces_; }

 private:
  Retargeter(std::shared_ptr<const PoseTransferNetwork> network, const RetargeterOptions& options,
             int proxy_max_faces)
      : network_(std::move(network)), options_(options), proxy_max_faces_(proxy_max_faces) {}

  std::shared_ptr<const PoseTransferNetwork> network_;
  RetargeterOptions options_;
  int proxy_max_faces_;
};

}  // namespace rigless
