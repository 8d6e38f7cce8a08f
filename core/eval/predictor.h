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
#include "core/retarget/temporal_filter.h"

namespace rigless {

// What a predictor may see of one case. References are valid for the call only.
struct PredictionRequest {
  const EvalCase& eval_case;     // id and paths; a method must not read target_posed
                                 // or the *_parts files (only the bounds do: the oracle
                                 // reads *_parts, self-fit target_posed)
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

  // Called before every independent run of frames: RunEvaluation calls it before every
  // case, RunSequenceEvaluation (sequence.h) before the first frame of every clip. A
  // predictor that carries state from frame to frame (the temporal filter) forgets it.
  virtual void BeginStream() {}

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

// Everything a predictor kind may be configured with; each kind takes only some
// (PredictorKind::accepts) and needs some (PredictorKind::needs).
struct PredictorOptions {
  std::filesystem::path weights = {};  // model, analytic, self-fit: a .safetensors file
  std::filesystem::path folder = {};   // predictions: the folder of OBJ files
  // nn-parts (required): a manifest whose rest meshes with parts files are the library;
  // oracle (optional): where it finds the parts of a rest mesh its case gives none for
  // (a library rest mesh with identical vertices).
  std::filesystem::path library = {};
  int refine_iterations = 0;  // model, analytic: edge refinement steps, >= 0; 0 = off
  int smooth_steps = 0;       // oracle, nn-parts, self-fit: diffusion rounds, >= 0; 0 = off
  // Predictors with part transforms: TemporalFilterOptions::smoothing of a per-stream
  // filter (core/retarget/temporal_filter.h), 0..0.95; 0 (default) = off. Restarted by
  // Predictor::BeginStream, so single-frame cases are never smoothed.
  float temporal_smoothing = 0;
  // TemporalFilterOptions::speed_scale of that filter (height units per frame; 0 = a fixed
  // weight). Default: the service's.
  float temporal_speed_scale = TemporalFilterOptions{}.speed_scale;
};

// Bits naming the fields of PredictorOptions.
enum PredictorOption : unsigned {
  kOptionWeights = 1u << 0,
  kOptionFolder = 1u << 1,
  kOptionLibrary = 1u << 2,
  kOptionRefine = 1u << 3,
  kOptionSmooth = 1u << 4,
  kOptionTemporalFilter = 1u << 5,
};

// A predictor kind known to CreatePredictor.
struct PredictorKind {
  std::string name;      // e.g. "identity"
  std::string help;      // one line for --help
  unsigned needs = 0;    // PredictorOption bits that must be set
  unsigned accepts = 0;  // PredictorOption bits that may be set (needs ⊆ accepts)
};
std::vector<PredictorKind> PredictorKinds();

// The PredictorOption bits of the fields of `options` that differ from their defaults.
unsigned OptionsSet(const PredictorOptions& options);

// Creates the predictor called `name`. InvalidArgument for an unknown name (the
// message lists the known ones), a required option missing or an option the kind does
// not take (both named as PredictorOptions fields), and the kind's own errors (e.g.
// unreadable weights or library).
absl::StatusOr<std::unique_ptr<Predictor>> CreatePredictor(std::string_view name,
                                                           const PredictorOptions& options);

}  // namespace rigless
