// rigless-eval: scores a pose-transfer method on an evaluation manifest or a clip
// manifest (docs/evaluation.md) and prints the per-group table.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "cli/cli.h"
#include "core/eval/manifest.h"
#include "core/eval/predictor.h"
#include "core/eval/runner.h"
#include "core/eval/sequence.h"
#include "core/io/mesh_io.h"

namespace {

struct Args {
  std::string manifest;
  std::string sequences;
  std::optional<std::string> predictions;
  std::optional<std::string> baseline;
  std::optional<std::string> model;
  std::string library;
  std::string json;
  std::string write_predictions;
  int refine = 0;
  int smooth = 0;
  float temporal_filter = 0;
  float temporal_speed_scale = rigless::TemporalFilterOptions{}.speed_scale;
  rigless::EvalOptions options;
};

// The command-line flag of each PredictorOptions field.
std::string FlagNames(unsigned bits) {
  static constexpr std::pair<unsigned, const char*> kFlags[] = {
      {rigless::kOptionWeights, "--model"},
      {rigless::kOptionFolder, "--predictions"},
      {rigless::kOptionLibrary, "--library"},
      {rigless::kOptionRefine, "--refine"},
      {rigless::kOptionSmooth, "--smooth"},
      {rigless::kOptionTemporalFilter, "--temporal-filter"}};
  std::vector<std::string> names;
  for (const auto& [bit, flag] : kFlags) {
    if (bits & bit) names.push_back(flag);
  }
  return absl::StrJoin(names, ", ");
}

// `text` as lines of at most `width` columns, each after `indent` spaces.
std::string Wrapped(const std::string& text, int indent, int width) {
  std::string out, line;
  for (absl::string_view word : absl::StrSplit(text, ' ', absl::SkipEmpty())) {
    if (!line.empty() && static_cast<int>(line.size() + 1 + word.size()) > width - indent) {
      absl::StrAppend(&out, std::string(indent, ' '), line, "\n");
      line.clear();
    }
    absl::StrAppend(&line, line.empty() ? "" : " ", word);
  }
  if (!line.empty()) absl::StrAppend(&out, std::string(indent, ' '), line, "\n");
  return out;
}

constexpr char kDescription[] =
    "Scores predicted posed targets against the ground truth of an evaluation set\n"
    "(manifest.jsonl) and prints MVE x100, PMD x1000, edge error, part consistency and\n"
    "parts used per group and overall; with --sequences, clips frame by frame: MVE, edge\n"
    "error, acceleration error x100 and jitter ratio (docs/evaluation.md).\n"
    "Give one of --predictions DIR, --model WEIGHTS or --baseline NAME; the baselines:\n";

std::string Description() {
  std::string text = kDescription;
  for (const rigless::PredictorKind& kind : rigless::PredictorKinds()) {
    if (kind.name == "predictions" || kind.name == "model") continue;  // their own flags
    const unsigned optional = kind.accepts & ~kind.needs;
    absl::StrAppend(
        &text,
        Wrapped(
            absl::StrCat(kind.name, ": ", kind.help,
                         kind.needs != 0 ? absl::StrCat(" (give ", FlagNames(kind.needs), ")") : "",
                         optional != 0 ? absl::StrCat(" [", FlagNames(optional), "]") : ""),
            2, 92));
  }
  return text;
}

// Declares the flags; what CLI11 cannot check (which flags go together) is CheckArgs'.
void AddFlags(CLI::App& app, Args& args) {
  CLI::Option* manifest = app.add_option(
      "--manifest", args.manifest, "the set's manifest.jsonl (paths in it are relative to it)");
  CLI::Option* sequences = app.add_option(
      "--sequences", args.sequences,
      "a clip manifest instead (source_frames/target_frames folders of frame_NNNN.obj, e.g. "
      "../shared/eval/dev-seq/manifest.jsonl)");
  manifest->excludes(sequences);
  app.add_option_function<std::string>(
      "--predictions", [&args](const std::string& v) { args.predictions = v; },
      "read predictions from DIR: <case id with / -> __>.obj (clips: one file per frame, id "
      "<clip id>/frame_NNNN)");
  app.add_option_function<std::string>(
      "--model", [&args](const std::string& v) { args.model = v; },
      "run the network in WEIGHTS (e.g. models/default/model.safetensors)");
  app.add_option_function<std::string>(
      "--baseline", [&args](const std::string& v) { args.baseline = v; },
      "run a baseline instead (listed above)");
  app.add_option("--library", args.library,
                 "nn-parts: the labelled characters (rest meshes with *_parts) of MANIFEST vote; "
                 "oracle: parts of rest meshes a case has no parts for, from identical library "
                 "meshes");
  app.add_option("--json", args.json, "also write groups, overall and every case as JSON");
  app.add_option("--write-predictions", args.write_predictions,
                 "also write every prediction as an OBJ into DIR (named as --predictions reads "
                 "them; for pictures: rigless-render)");
  app.add_option("--limit", args.options.limit,
                 "only the first N cases or clips (after --group); 0 = all")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--group", args.options.group_prefix, "only cases whose group starts with PREFIX");
  app.add_option("--refine", args.refine,
                 "with --model or --baseline analytic: refine the part transforms on the target "
                 "proxy by N Levenberg-Marquardt steps of the edge-length objective before LBS "
                 "(core/retarget/refine.h); 0 = off")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--smooth", args.smooth,
                 "oracle, nn-parts, self-fit: diffuse the target's parts N times over its mesh "
                 "edges and blend the part motions with the diffused weights (LBS); 0 = hard parts")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--temporal-filter", args.temporal_filter,
                 "with --sequences: exponential smoothing of the part transforms from frame to "
                 "frame (the service's temporal_smoothing); 0 = off")
      ->capture_default_str()
      ->check(CLI::Range(0.0f, 0.95f));
  app.add_option("--temporal-speed-scale", args.temporal_speed_scale,
                 "the filter's speed scale (height units per frame): the weight falls as a part "
                 "moves faster; 0 = a fixed weight")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
}

// Returns an error message or "".
std::string CheckArgs(const Args& args) {
  if (args.manifest.empty() == args.sequences.empty()) {
    return "give exactly one of --manifest FILE or --sequences FILE";
  }
  if (args.predictions.has_value() + args.baseline.has_value() +
          (args.model.has_value() && !args.baseline) !=
      1) {
    return "give exactly one of --predictions DIR, --model WEIGHTS or --baseline NAME";
  }
  if (args.predictions && args.predictions->empty()) return "--predictions needs a folder";
  if (args.temporal_filter > 0 && args.sequences.empty()) {
    return "--temporal-filter needs --sequences: it smooths consecutive frames of a clip";
  }
  return "";
}

// The predictor the flags name, with the options they set; flags the predictor does not
// take are an error naming them.
absl::StatusOr<std::unique_ptr<rigless::Predictor>> MakePredictor(const Args& args) {
  const std::string kind = args.predictions ? "predictions" : args.baseline.value_or("model");
  rigless::PredictorOptions options;
  options.weights = args.model.value_or("");
  options.folder = args.predictions.value_or("");
  options.library = args.library;
  options.refine_iterations = args.refine;
  options.smooth_steps = args.smooth;
  options.temporal_smoothing = args.temporal_filter;
  options.temporal_speed_scale = args.temporal_speed_scale;
  for (const rigless::PredictorKind& k : rigless::PredictorKinds()) {
    if (k.name != kind) continue;
    const unsigned set = rigless::OptionsSet(options);
    if (const unsigned missing = k.needs & ~set; missing != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("--baseline ", kind, " needs ", FlagNames(missing)));
    }
    if (const unsigned extra = set & ~k.accepts; extra != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(kind == "model" ? "--model" : absl::StrCat("--baseline ", kind),
                       " does not take ", FlagNames(extra)));
    }
  }
  return rigless::CreatePredictor(kind, options);
}

// Passes predictions through and writes each one as an OBJ (the target rest
// mesh's faces with the predicted vertices).
class WritingPredictor : public rigless::Predictor {
 public:
  WritingPredictor(std::unique_ptr<rigless::Predictor> inner, std::filesystem::path folder)
      : inner_(std::move(inner)), folder_(std::move(folder)) {}
  std::string name() const override { return inner_->name(); }
  absl::Status CheckCases(absl::Span<const rigless::EvalCase> cases) override {
    std::error_code error;
    std::filesystem::create_directories(folder_, error);
    if (error) {
      return absl::InvalidArgumentError(
          absl::StrCat("cannot create ", folder_.string(), ": ", error.message()));
    }
    return inner_->CheckCases(cases);
  }
  void BeginStream() override { inner_->BeginStream(); }
  absl::StatusOr<rigless::Prediction> Predict(const rigless::PredictionRequest& request) override {
    absl::StatusOr<rigless::Prediction> prediction = inner_->Predict(request);
    if (!prediction.ok()) return prediction;
    rigless::Mesh mesh{prediction->target_posed, request.target_rest.faces};
    absl::Status written =
        rigless::WriteMesh(folder_ / rigless::PredictionFileName(request.eval_case.id), mesh);
    if (!written.ok()) return written;
    return prediction;
  }

 private:
  std::unique_ptr<rigless::Predictor> inner_;
  std::filesystem::path folder_;
};

bool WriteJson(const std::string& path, const std::string& text) {
  if (path.empty()) return true;
  std::ofstream out(path);
  out << text;
  out.close();
  if (!out) {
    std::cerr << "rigless-eval: cannot write " << path << "\n";
    return false;
  }
  return true;
}

int RunSequences(const Args& args, rigless::Predictor& predictor) {
  auto cases = rigless::ReadSequenceManifest(args.sequences);
  if (!cases.ok()) {
    std::cerr << "rigless-eval: " << cases.status().message() << "\n";
    return 1;
  }
  rigless::SequenceOptions options;
  options.group_prefix = args.options.group_prefix;
  options.limit = args.options.limit;
  options.progress = [](int done, int total) {
    std::cerr << "evaluated clip " << done << "/" << total << "\n";
  };
  auto report = rigless::RunSequenceEvaluation(*cases, predictor, options);
  if (!report.ok()) {
    std::cerr << "rigless-eval: " << report.status().message() << "\n";
    return 1;
  }
  std::cout << "predictor: " << report->predictor << "\nsequences: " << args.sequences << "\n\n"
            << rigless::FormatSequenceTable(*report);
  return WriteJson(args.json, rigless::SequenceReportToJson(*report)) ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  Args args;
  CLI::App app(Description(), "rigless-eval");
  AddFlags(app, args);
  if (std::optional<int> exit = rigless::cli::Parse(app, argc, argv)) return *exit;
  if (const std::string error = CheckArgs(args); !error.empty()) {
    std::cerr << "rigless-eval: " << error << " (see --help)\n";
    return rigless::cli::kExitUsage;
  }

  auto predictor = MakePredictor(args);
  if (!predictor.ok()) {
    std::cerr << "rigless-eval: " << predictor.status().message() << "\n";
    return 2;
  }
  if (!args.write_predictions.empty()) {
    *predictor = std::make_unique<WritingPredictor>(*std::move(predictor), args.write_predictions);
  }
  if (!args.sequences.empty()) return RunSequences(args, **predictor);
  auto cases = rigless::ReadManifest(args.manifest);
  if (!cases.ok()) {
    std::cerr << "rigless-eval: " << cases.status().message() << "\n";
    return 1;
  }
  args.options.progress = [](int done, int total) {
    if (done % 50 == 0 || done == total) std::cerr << "evaluated " << done << "/" << total << "\n";
  };
  auto report = rigless::RunEvaluation(*cases, **predictor, args.options);
  if (!report.ok()) {
    std::cerr << "rigless-eval: " << report.status().message() << "\n";
    return 1;
  }
  std::cout << "predictor: " << report->predictor << "\nmanifest: " << args.manifest << "\n\n"
            << rigless::FormatReportTable(*report);
  return WriteJson(args.json, rigless::ReportToJson(*report)) ? 0 : 1;
}
