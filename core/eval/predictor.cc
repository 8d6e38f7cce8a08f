#include "core/eval/predictor.h"

#include <algorithm>
#include <functional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "core/eval/model_predictor.h"
#include "core/eval/part_predictors.h"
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
    std::function<absl::StatusOr<std::unique_ptr<Predictor>>(const PredictorOptions& options)>;

struct Entry {
  PredictorKind kind;
  Factory make;
};

ModelPredictorOptions ModelOptions(const PredictorOptions& o, bool use_decoder) {
  return {.use_decoder = use_decoder,
          .refine_iterations = o.refine_iterations,
          .temporal_smoothing = o.temporal_smoothing,
          .temporal_speed_scale = o.temporal_speed_scale};
}

PartPredictorOptions PartOptions(const PredictorOptions& o) {
  return {.smooth_steps = o.smooth_steps,
          .temporal_smoothing = o.temporal_smoothing,
          .temporal_speed_scale = o.temporal_speed_scale};
}

constexpr unsigned kPartOptions = kOptionSmooth | kOptionTemporalFilter;

const std::vector<Entry>& Table() {
  static const auto* const table = new std::vector<Entry>{
      {{"identity", "the target rest mesh unchanged (how much motion there is)"},
       [](const PredictorOptions&) -> absl::StatusOr<std::unique_ptr<Predictor>> {
         return MakeIdentityPredictor();
       }},
      {{"predictions", "OBJ files in DIR named by case id with '/' replaced by '__', plus .obj",
        kOptionFolder, kOptionFolder},
       [](const PredictorOptions& o) -> absl::StatusOr<std::unique_ptr<Predictor>> {
         return MakePredictionsFolderPredictor(o.folder);
       }},
      {{"model", "the network in WEIGHTS (a .safetensors file), full method", kOptionWeights,
        kOptionWeights | kOptionRefine | kOptionTemporalFilter},
       [](const PredictorOptions& o) {
         return MakeModelPredictor(o.weights, ModelOptions(o, /*use_decoder=*/true));
       }},
      {{"analytic",
        "the parts predicted by WEIGHTS with the source's own part transforms (no decoder)",
        kOptionWeights, kOptionWeights | kOptionRefine | kOptionTemporalFilter},
       [](const PredictorOptions& o) {
         return MakeModelPredictor(o.weights, ModelOptions(o, /*use_decoder=*/false));
       }},
      {{"oracle",
        "bound: per-part rigid transfer with the manifest's ground-truth parts (reads *_parts;"
        " a LIBRARY supplies parts of identical rest meshes a case has none for)",
        0, kOptionLibrary | kPartOptions},
       [](const PredictorOptions& o) { return MakeOraclePredictor(PartOptions(o), o.library); }},
      {{"nn-parts",
        "no learning: parts voted by the nearest vertices of the LIBRARY's labelled characters"
        " (own character left out), then the oracle's transfer",
        kOptionLibrary, kOptionLibrary | kPartOptions},
       [](const PredictorOptions& o) {
         return MakeNearestPartsPredictor(o.library, PartOptions(o));
       }},
      {{"self-fit",
        "bound: the target's parts predicted by WEIGHTS, each moved by the rigid fit of the"
        " target's own ground-truth motion (reads target_posed)",
        kOptionWeights, kOptionWeights | kPartOptions},
       [](const PredictorOptions& o) { return MakeSelfFitPredictor(o.weights, PartOptions(o)); }},
  };
  return *table;
}

std::string OptionNames(unsigned bits) {
  static constexpr std::pair<unsigned, const char*> kNames[] = {
      {kOptionWeights, "weights"},     {kOptionFolder, "folder"},
      {kOptionLibrary, "library"},     {kOptionRefine, "refine_iterations"},
      {kOptionSmooth, "smooth_steps"}, {kOptionTemporalFilter, "temporal_smoothing"}};
  std::vector<std::string> names;
  for (const auto& [bit, name] : kNames) {
    if (bits & bit) names.push_back(name);
  }
  return absl::StrJoin(names, ", ");
}

}  // namespace

std::unique_ptr<Predictor> MakeIdentityPredictor() { return std::make_unique<IdentityPredictor>(); }

std::unique_ptr<Predictor> MakePredictionsFolderPredictor(std::filesystem::path folder) {
  return std::make_unique<PredictionsFolderPredictor>(std::move(folder));
}

std::string PredictionFileName(std::string_view case_id) {
  return absl::StrCat(absl::StrReplaceAll(AbslView(case_id), {{"/", "__"}}), ".obj");
}

unsigned OptionsSet(const PredictorOptions& o) {
  return (o.weights.empty() ? 0u : kOptionWeights) | (o.folder.empty() ? 0u : kOptionFolder) |
         (o.library.empty() ? 0u : kOptionLibrary) |
         (o.refine_iterations == 0 ? 0u : kOptionRefine) |
         (o.smooth_steps == 0 ? 0u : kOptionSmooth) |
         (o.temporal_smoothing == 0 ? 0u : kOptionTemporalFilter);
}

std::vector<PredictorKind> PredictorKinds() {
  std::vector<PredictorKind> kinds;
  for (const Entry& e : Table()) kinds.push_back(e.kind);
  return kinds;
}

absl::StatusOr<std::unique_ptr<Predictor>> CreatePredictor(std::string_view name,
                                                           const PredictorOptions& options) {
  std::vector<std::string> names;
  for (const Entry& e : Table()) {
    names.push_back(e.kind.name);
    if (e.kind.name != name) continue;
    const unsigned set = OptionsSet(options);
    if (const unsigned missing = e.kind.needs & ~set; missing != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("predictor \"", AbslView(name), "\" needs ", OptionNames(missing)));
    }
    if (const unsigned extra = set & ~e.kind.accepts; extra != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("predictor \"", AbslView(name), "\" does not take ", OptionNames(extra)));
    }
    return e.make(options);
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown predictor \"", AbslView(name),
                                                 "\"; known: ", absl::StrJoin(names, ", ")));
}

}  // namespace rigless
