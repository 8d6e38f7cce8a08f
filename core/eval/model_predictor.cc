#include "core/eval/model_predictor.h"

#include <map>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/model/network.h"
#include "core/retarget/retargeter.h"

namespace rigless {
namespace {

class ModelPredictor : public Predictor {
 public:
  ModelPredictor(std::unique_ptr<Retargeter> retargeter, std::string weights,
                 TransferOptions options)
      : retargeter_(std::move(retargeter)), weights_(std::move(weights)), options_(options) {}

  std::string name() const override {
    const int refine = options_.refine.iterations;
    return absl::StrCat(options_.use_decoder ? "model" : "analytic",
                        refine > 0 ? absl::StrCat("+refine", refine) : "", ":", weights_);
  }

  absl::StatusOr<Prediction> Predict(const PredictionRequest& request) override {
    ASSIGN_OR_RETURN(std::shared_ptr<const PreparedMesh> source,
                     Prepared(request.eval_case.source_rest, request.source_rest, "source rest"));
    ASSIGN_OR_RETURN(std::shared_ptr<const PreparedMesh> target,
                     Prepared(request.eval_case.target_rest, request.target_rest, "target rest"));
    Prediction prediction;
    ASSIGN_OR_RETURN(prediction.target_posed,
                     retargeter_->Transfer(*source, request.source_posed, *target, options_));
    prediction.source_rest_parts = source->PartIds();
    prediction.target_rest_parts = target->PartIds();
    return prediction;
  }

 private:
  absl::StatusOr<std::shared_ptr<const PreparedMesh>> Prepared(const std::filesystem::path& path,
                                                               const Mesh& mesh,
                                                               std::string_view role) {
    auto it = cache_.find(path.string());
    if (it != cache_.end()) return it->second;
    ASSIGN_OR_RETURN(std::shared_ptr<const PreparedMesh> prepared,
                     retargeter_->PrepareMesh(mesh, std::string(role) + " " + path.string()));
    cache_.emplace(path.string(), prepared);
    return prepared;
  }

  std::unique_ptr<Retargeter> retargeter_;
  std::string weights_;
  TransferOptions options_;
  std::map<std::string, std::shared_ptr<const PreparedMesh>> cache_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<Predictor>> MakeModelPredictor(const std::filesystem::path& weights,
                                                              bool use_decoder,
                                                              int refine_iterations) {
  if (refine_iterations < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("refine iterations must be >= 0, got ", refine_iterations));
  }
  TransferOptions options;
  options.use_decoder = use_decoder;
  options.refine.iterations = refine_iterations;
  ASSIGN_OR_RETURN(PoseTransferNetwork network, PoseTransferNetwork::Load(weights));
  ASSIGN_OR_RETURN(
      std::unique_ptr<Retargeter> retargeter,
      Retargeter::Create(std::make_shared<const PoseTransferNetwork>(std::move(network))));
  return std::unique_ptr<Predictor>(
      std::make_unique<ModelPredictor>(std::move(retargeter), weights.string(), options));
}

}  // namespace rigless
