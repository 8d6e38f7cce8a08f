// Predictors that run the network through the Retargeter (core/retarget):
// "model" (the full method) and "analytic" (the model's predicted parts with the
// analytic source transforms Tˢ applied to the target: no decoder), the
// baselines of docs/evaluation.md. Both report predicted parts (argmax of W)
// for part consistency. Also PreparedMeshCache, which self-fit shares.
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "core/eval/predictor.h"
#include "core/retarget/retargeter.h"

namespace rigless {

// Rest meshes prepared by one Retargeter, cached by file path for the cache's
// lifetime: a character shared by many cases, or every frame of a clip, is
// prepared once. Not thread-safe.
class PreparedMeshCache {
 public:
  // Loads the weights at `weights` (errors: those of PoseTransferNetwork::Load)
  // into a Retargeter with default options.
  static absl::StatusOr<PreparedMeshCache> Load(const std::filesystem::path& weights);

  // The prepared `mesh`, read from `path`; prepared on the first call for a path.
  // `role` ("source rest", "target rest") prefixes error messages with the path.
  absl::StatusOr<std::shared_ptr<const PreparedMesh>> Get(const std::filesystem::path& path,
                                                          const Mesh& mesh, std::string_view role);

  const Retargeter& retargeter() const { return *retargeter_; }

 private:
  explicit PreparedMeshCache(std::unique_ptr<Retargeter> retargeter)
      : retargeter_(std::move(retargeter)) {}

  std::unique_ptr<Retargeter> retargeter_;
  std::map<std::string, std::shared_ptr<const PreparedMesh>> cache_;
};

struct ModelPredictorOptions {
  // false: the analytic baseline (T̂ = Tˢ, no decoder). Default true: the model.
  bool use_decoder = true;
  // > 0 refines the part transforms on the target proxy before LBS
  // (FrameOptions::refine, core/retarget/refine.h, its other options at their
  // defaults); the name then reads "model+refineN:WEIGHTS". Default 0: off.
  int refine_iterations = 0;
  // TemporalFilterOptions::smoothing of a per-stream PartTransformFilter on the
  // final part transforms (FrameOptions::filter), restarted by BeginStream; the
  // name then reads "model+filterS:WEIGHTS". Default 0: off.
  float temporal_smoothing = 0;
  float temporal_speed_scale = TemporalFilterOptions{}.speed_scale;  // its speed_scale
};

// Loads the weights at `weights` (errors: those of PoseTransferNetwork::Load).
// Prepared rest meshes are cached (PreparedMeshCache). InvalidArgument when
// refine_iterations < 0 or temporal_smoothing is outside [0, 0.95].
absl::StatusOr<std::unique_ptr<Predictor>> MakeModelPredictor(const std::filesystem::path& weights,
                                                              const ModelPredictorOptions& options);

}  // namespace rigless
