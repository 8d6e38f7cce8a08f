// The system under test of an evaluation: anything that, given the three meshes a
// pose-transfer method may see, predicts the posed target.
//
// Adding a predictor (analytic baseline, the model, ...): implement Predictor and add
// one entry to the table in predictor.cc; CreatePredictor and rigless-eval's
// `--baseline NAME` / help text pick it up from there.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/eval/manifest.h"
#include "core/geometry/mesh.h"

namespace rigless {

// What a predictor may see of one case. References are valid for the call only.
struct PredictionRequest {
  const EvalCase& eval_case;     // id and paths; a method must not read target_posed
                                 // or the *_parts files
  const Mesh& source_rest;       // asset units, as in the files
  const Vertices& source_posed;  // N_s×3, same vertex order as source_rest
  const Mesh& target_rest;       // N_t vertices
};

struct Prediction {
  Vertices target_posed;  // N_t×3, target rest vertex order, asset units
  // Per-vertex predicted part ids (argmax of the skinning weights), ≥ 0, for part
  // consistency. Either absent (the predictor has no parts) or sized N_s / N_t.
  std::optional<std::vector<int32_t>> source_rest_parts;
  std::optional<std::vector<int32_t>> target_rest_parts;
};

// Implementations need not be thread-safe: the runner calls one predictor from one
// thread at a time.
class Predictor {
 public:
  virtual ~Predictor() = default;

  // Short name for reports, e.g. "identity" or "predictions:/tmp/out".
  virtual std::string name() const = 0;

  // Called once with every case that will be evaluated, before any Predict, so that a
  // predictor can fail fast (e.g. missing files) instead of after hours of work.
  virtual absl::Status CheckCases(absl::Span<const EvalCase> cases) {
    (void)cases;
    return absl::OkStatus();
  }

  // Predicts one case. Errors are reported by the runner prefixed with the case id.
  virtual absl::StatusOr<Prediction> Predict(const PredictionRequest& request) = 0;
};

// Baseline "identity": returns the target rest mesh unchanged (measures how much
// motion there is); no parts.
std::unique_ptr<Predictor> MakeIdentityPredictor();

// Reads predictions from `folder`: the file for case id X is
// PredictionFileName(X) (an OBJ, target rest vertex order). CheckCases fails with
// NotFound listing how many files are missing and the first few. No parts.
std::unique_ptr<Predictor> MakePredictionsFolderPredictor(std::filesystem::path folder);

// "kaykit/Knight-Mage/Block_t1.067" -> "kaykit__Knight-Mage__Block_t1.067.obj".
std::string PredictionFileName(std::string_view case_id);

// A predictor kind known to CreatePredictor.
struct PredictorKind {
  std::string name;      // e.g. "identity"
  std::string argument;  // what the argument means, "" if it takes none
  std::string help;      // one line for --help
};
std::vector<PredictorKind> PredictorKinds();

// Creates the predictor called `name` with its `argument` ("" for kinds that take
// none). InvalidArgument for an unknown name (the message lists the
// known ones), a missing argument or an unexpected one.
absl::StatusOr<std::unique_ptr<Predictor>> CreatePredictor(std::string_view name,
                                                           std::string_view argument);

}  // namespace rigless
