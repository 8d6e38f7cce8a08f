// The part-transfer baselines of docs/evaluation.md: per-part rigid transfer
// (core/eval/rigid_part_motion.h) with parts from the ground truth (oracle), from
// nearest-vertex voting over a library of labelled characters (nn-parts), or from the
// model with the target's own ground-truth motion (self-fit). The oracle and self-fit are
// bounds, not methods: they read what a method may not (the *_parts files, target_posed).
//
// All three report the parts they use for part consistency and parts-used counts, and take
//   smooth_steps        diffusion rounds of the target's one-hot parts (LBS with the
//                       diffused weights); 0 = hard parts
//   temporal_smoothing  a PartTransformFilter (core/retarget/temporal_filter.h) on the
//                       part motions of consecutive frames, restarted by BeginStream
// Not thread-safe (Predictor's contract).
#pragma once

#include <filesystem>
#include <memory>

#include "absl/status/statusor.h"
#include "core/eval/predictor.h"

namespace rigless {

struct PartPredictorOptions {
  int smooth_steps = 0;                                              // >= 0; default 0: hard parts
  float temporal_smoothing = 0;                                      // 0..0.95; default 0: off
  float temporal_speed_scale = TemporalFilterOptions{}.speed_scale;  // the filter's speed_scale
};

// "oracle": the manifest's ground-truth parts of source and target (EvalCase::*_parts).
// `library` (optional, "" = none): a manifest whose labelled rest meshes supply the
// parts of a rest mesh its case gives no parts file for, when a library rest mesh has
// exactly its vertices (clip manifests such as dev-seq carry no parts). Errors:
// InvalidArgument for bad options; those of ReadPartsLibrary. Predict fails naming the
// case and the mesh when no parts are found.
absl::StatusOr<std::unique_ptr<Predictor>> MakeOraclePredictor(
    const PartPredictorOptions& options, const std::filesystem::path& library = {});

// "nn-parts": every rest-mesh vertex takes the ground-truth part most characters of the
// library manifest give it (NearestPartsLabeler in parts_library.h: the family from the
// case's group, the query's own character left out), for source and target; then the
// oracle's transfer with those parts. Reads no ground truth of the case itself. Parts are
// computed once per rest mesh file. Errors: bad options; those of ReadPartsLibrary.
absl::StatusOr<std::unique_ptr<Predictor>> MakeNearestPartsPredictor(
    const std::filesystem::path& library, const PartPredictorOptions& options);

// "self-fit": the parts the network in `weights` predicts on the target rest mesh
// (argmax of W, through the Retargeter's PrepareMesh, once per rest mesh), each moved by
// the rigid fit of the target's own rest → ground-truth posed motion: it READS
// EvalCase::target_posed, and says whether the parts can express the motion. Reports
// target parts only. Errors: bad options; those of PoseTransferNetwork::Load.
absl::StatusOr<std::unique_ptr<Predictor>> MakeSelfFitPredictor(
    const std::filesystem::path& weights, const PartPredictorOptions& options);

}  // namespace rigless
