#include "core/eval/model_predictor.h"

#include <map>
#include <string>
#include <utility>

#include "core/base/status_macros.h"
#include "core/model/network.h"
#include "core/retarget/retargeter.h"

namespace rigless {
namespace {

class ModelPredictor : public Predictor {
 public:
  ModelPredictor(std::unique_ptr<Retargeter> retargeter, std::string weights, bool use_decoder)
      : retargeter_(std::move(retargeter)),
        weights_(std::move(weights)),
        use_decoder_(use_decoder) {}

  std::string name() const override {
    return std::string(use_decoder_ ? "model:" : "analytic:") + weights_;
  }

  absl::StatusOr<Prediction> Predict(const PredictionRequest& request) override {
    ASSIGN_OR_RETURN(std::shared_ptr<const PreparedMesh> source,
                     Prepared(request.eval_case.source_rest, request.source_rest, "source rest"));
    ASSIGN_OR_RETURN(std::shared_ptr<const PreparedMesh> target,
                     Prepared(request.eval_case.target_rest, request.target_rest, "target rest"));
    Prediction prediction;
    ASSIGN_OR_RETURN(prediction.target_posed,
                     retargeter_->Transfer(*source, request.source_posed, *target,
                                           TransferOptions{.use_decoder = use_decoder_}));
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
  bool use_decoder_;
  std::map<std::string, std::shared_ptr<const PreparedMesh>> cache_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<Predictor>> MakeModelPredictor(const std::filesystem::path& weights,
                                                              bool use_decoder) {
  ASSIGN_OR_RETURN(PoseTransferNetwork network, PoseTransferNetwork::Load(weights));
  ASSIGN_OR_RETURN(
      std::unique_ptr<Retargeter> retargeter,
      Retargeter::Create(std::make_shared<const PoseTransferNetwork>(std::move(network))));
  return std::unique_ptr<Predictor>(
      std::make_unique<ModelPredictor>(std::move(retargeter), weights.string(), use_decoder));
}

}  // namespace rigless
