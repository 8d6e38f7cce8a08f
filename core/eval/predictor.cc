#include "core/eval/predictor.h"

#include <algorithm>
#include <functional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "core/eval/model_predictor.h"
#include "core/io/mesh_io.h"

namespace rigless {
namespace {

// Debian's abseil has its own string_view type, distinct from std::string_view.
absl::string_view AbslView(std::string_view s) { return absl::string_view(s.data(), s.size()); }

class IdentityPredictor final : public Predictor {
 public:
  std::string name() const override { return "identity"; }
  absl::StatusOr<Prediction> Predict(const PredictionRequest& request) override {
    Prediction prediction;
    prediction.target_posed = request.target_rest.vertices;
    return prediction;
  }
};

class PredictionsFolderPredictor final : public Predictor {
 public:
  explicit PredictionsFolderPredictor(std::filesystem::path folder) : folder_(std::move(folder)) {}

  std::string name() const override { return absl::StrCat("predictions:", folder_.string()); }

  absl::Status CheckCases(absl::Span<const EvalCase> cases) override {
    constexpr int kShown = 5;
    std::vector<std::string> missing;
    for (const EvalCase& c : cases) {
      std::error_code error;
      if (!std::filesystem::is_regular_file(File(c.id), error)) {
        missing.push_back(PredictionFileName(c.id));
      }
    }
    if (missing.empty()) return absl::OkStatus();
    const size_t shown = std::min<size_t>(missing.size(), kShown);
    return absl::NotFoundError(absl::StrCat(
        "predictions folder ", folder_.string(), " lacks ", missing.size(), " of ", cases.size(),
        " prediction files, e.g. ", absl::StrJoin(missing.begin(), missing.begin() + shown, ", "),
        missing.size() > shown ? ", ..." : ""));
  }

  absl::StatusOr<Prediction> Predict(const PredictionRequest& request) override {
    absl::StatusOr<Mesh> mesh = ReadMesh(File(request.eval_case.id));
    if (!mesh.ok()) return mesh.status();
    Prediction prediction;
    prediction.target_posed = std::move(mesh->vertices);
    return prediction;
  }

 private:
  std::filesystem::path File(std::string_view id) const { return folder_ / PredictionFileName(id); }

  std::filesystem::path folder_;
};

using Factory =
    std::function<absl::StatusOr<std::unique_ptr<Predictor>>(std::string_view argument)>;

struct Entry {
  PredictorKind kind;
  Factory make;
};

const std::vector<Entry>& Table() {
  static const auto* const table = new std::vector<Entry>{
      {{"identity", "", "the target rest mesh unchanged (how much motion there is)"},
       [](std::string_view) -> absl::StatusOr<std::unique_ptr<Predictor>> {
         return MakeIdentityPredictor();
       }},
      {{"predictions", "DIR",
        "OBJ files in DIR named by case id with '/' replaced by '__', plus .obj"},
       [](std::string_view dir) -> absl::StatusOr<std::unique_ptr<Predictor>> {
         return MakePredictionsFolderPredictor(std::filesystem::path(dir));
       }},
      {{"model", "WEIGHTS", "the network in WEIGHTS (a .safetensors file), full method"},
       [](std::string_view weights) {
         return MakeModelPredictor(std::filesystem::path(weights), /*use_decoder=*/true);
       }},
      {{"analytic", "WEIGHTS",
        "the parts predicted by WEIGHTS with the source's own part transforms (no decoder)"},
       [](std::string_view weights) {
         return MakeModelPredictor(std::filesystem::path(weights), /*use_decoder=*/false);
       }},
  };
  return *table;
}

}  // namespace

std::unique_ptr<Predictor> MakeIdentityPredictor() { return std::make_unique<IdentityPredictor>(); }

std::unique_ptr<Predictor> MakePredictionsFolderPredictor(std::filesystem::path folder) {
  return std::make_unique<PredictionsFolderPredictor>(std::move(folder));
}

std::string PredictionFileName(std::string_view case_id) {
  return absl::StrCat(absl::StrReplaceAll(AbslView(case_id), {{"/", "__"}}), ".obj");
}

std::vector<PredictorKind> PredictorKinds() {
  std::vector<PredictorKind> kinds;
  for (const Entry& e : Table()) kinds.push_back(e.kind);
  return kinds;
}

absl::StatusOr<std::unique_ptr<Predictor>> CreatePredictor(std::string_view name,
                                                           std::string_view argument) {
  std::vector<std::string> names;
  for (const Entry& e : Table()) {
    names.push_back(e.kind.name);
    if (e.kind.name != name) continue;
    if (e.kind.argument.empty() && !argument.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("predictor \"", AbslView(name),
                                                     "\" takes no argument, got \"",
                                                     AbslView(argument), "\""));
    }
    if (!e.kind.argument.empty() && argument.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("predictor \"", AbslView(name), "\" needs an argument: ", e.kind.argument));
    }
    return e.make(argument);
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown predictor \"", AbslView(name),
                                                 "\"; known: ", absl::StrJoin(names, ", ")));
}

}  // namespace rigless
