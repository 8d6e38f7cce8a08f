#include "core/eval/model_predictor.h"

#include <optional>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/model/network.h"
#include "core/retarget/temporal_filter.h"

namespace rigless {
namespace {

class ModelPredictor : public Predictor {
 public:
  ModelPredictor(PreparedMeshCache cache, std::string weights, FrameOptions options,
                 std::optional<PartTransformFilter> filter, float smoothing)
      : cache_(std::move(cache)),
        weights_(std::move(weights)),
        options_(options),
        filter_(std::move(filter)),
        smoothing_(smoothing) {}

  std::string name() const override {
    const int refine = options_.refine.iterations;
    return absl::StrCat(options_.use_decoder ? "model" : "analytic",
                        refine > 0 ? absl::StrCat("+refine", refine) : "",
                        filter_ ? absl::StrCat("+filter", smoothing_) : "", ":", weights_);
  }

  void BeginStream() override {
    if (filter_) filter_->Reset();
  }

  absl::StatusOr<Prediction> Predict(const PredictionRequest& request) override {
    RIGLESS_ASSIGN_OR_RETURN(
        std::shared_ptr<const PreparedMesh> source,
        cache_.Get(request.eval_case.source_rest, request.source_rest, "source rest"));
    RIGLESS_ASSIGN_OR_RETURN(
        std::shared_ptr<const PreparedMesh> target,
        cache_.Get(request.eval_case.target_rest, request.target_rest, "target rest"));
    FrameOptions options = options_;
    options.filter = filter_ ? &*filter_ : nullptr;
    Prediction prediction;
    RIGLESS_ASSIGN_OR_RETURN(
        prediction.target_posed,
        cache_.retargeter().RetargetFrame(*source, request.source_posed, *target, options));
    prediction.source_rest_parts = source->PartIds();
    prediction.target_rest_parts = target->PartIds();
    return prediction;
  }

 private:
  PreparedMeshCache cache_;
  std::string weights_;
  FrameOptions options_;
  std::optional<PartTransformFilter> filter_;
  float smoothing_;
};

}  // namespace

absl::StatusOr<PreparedMeshCache> PreparedMeshCache::Load(const std::filesystem::path& weights) {
  RIGLESS_ASSIGN_OR_RETURN(PoseTransferNetwork network, PoseTransferNetwork::Load(weights));
  RIGLESS_ASSIGN_OR_RETURN(
      std::unique_ptr<Retargeter> retargeter,
      Retargeter::Create(std::make_shared<const PoseTransferNetwork>(std::move(network))));
  return PreparedMeshCache(std::move(retargeter));
}

absl::StatusOr<std::shared_ptr<const PreparedMesh>> PreparedMeshCache::Get(
    const std::filesystem::path& path, const Mesh& mesh, std::string_view role) {
  auto it = cache_.find(path.string());
  if (it != cache_.end()) return it->second;
  RIGLESS_ASSIGN_OR_RETURN(
      std::shared_ptr<const PreparedMesh> prepared,
      retargeter_->PrepareMesh(mesh, absl::StrCat(std::string(role), " ", path.string())));
  cache_.emplace(path.string(), prepared);
  return prepared;
}

absl::StatusOr<std::unique_ptr<Predictor>> MakeModelPredictor(
    const std::filesystem::path& weights, const ModelPredictorOptions& options) {
  if (options.refine_iterations < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("refine iterations must be >= 0, got ", options.refine_iterations));
  }
  std::optional<PartTransformFilter> filter;
  if (options.temporal_smoothing != 0) {
    RIGLESS_ASSIGN_OR_RETURN(
        filter, PartTransformFilter::Create({.smoothing = options.temporal_smoothing,
                                             .speed_scale = options.temporal_speed_scale}));
  }
  FrameOptions frame_options;
  frame_options.use_decoder = options.use_decoder;
  frame_options.refine.iterations = options.refine_iterations;
  RIGLESS_ASSIGN_OR_RETURN(PreparedMeshCache cache, PreparedMeshCache::Load(weights));
  return std::unique_ptr<Predictor>(
      std::make_unique<ModelPredictor>(std::move(cache), weights.string(), frame_options,
                                       std::move(filter), options.temporal_smoothing));
}

}  // namespace rigless
