// rigless-eval: scores a pose-transfer method on an evaluation manifest
// (docs/evaluation.md) and prints the per-group table.
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "core/eval/manifest.h"
#include "core/eval/model_predictor.h"
#include "core/eval/predictor.h"
#include "core/eval/runner.h"
#include "core/io/mesh_io.h"

namespace {

struct Args {
  std::string manifest;
  std::optional<std::string> predictions;
  std::optional<std::string> baseline;
  std::optional<std::string> model;
  std::string json;
  std::string write_predictions;
  int refine = 0;
  rigless::EvalOptions options;
  bool help = false;
};

std::string Usage() {
  std::string usage =
      "usage: rigless-eval --manifest FILE (--predictions DIR | --model WEIGHTS |\n"
      "                    --baseline NAME [--model WEIGHTS]) [--json OUT.json] [--limit N]\n"
      "                    [--group PREFIX] [--refine N]\n"
      "\n"
      "Scores predicted posed targets against the ground truth of an evaluation set\n"
      "(manifest.jsonl) and prints MVE x100, PMD x1000, edge error and part consistency\n"
      "per group and overall.\n"
      "\n"
      "  --manifest FILE     the set's manifest.jsonl (paths in it are relative to it)\n"
      "  --predictions DIR   read predictions from DIR: <case id with / -> __>.obj\n"
      "  --model WEIGHTS     run the network in WEIGHTS (e.g. models/default/model.safetensors)\n"
      "  --baseline NAME     run a baseline instead; NAME is one of:\n";
  for (const rigless::PredictorKind& kind : rigless::PredictorKinds()) {
    if (kind.name == "predictions" || kind.name == "model") continue;  // their own flags
    absl::StrAppend(&usage, "                        ", kind.name, ": ", kind.help,
                    kind.argument.empty() ? "" : " (give --model)", "\n");
  }
  absl::StrAppend(&usage,
                  "  --json OUT.json     also write groups, overall and every case as JSON\n"
                  "  --write-predictions DIR\n"
                  "                      also write every prediction as an OBJ into DIR (named as\n"
                  "                      --predictions reads them; for pictures: rigless-render)\n"
                  "  --limit N           only the first N cases (after --group); 0 = all\n"
                  "  --group PREFIX      only cases whose group starts with PREFIX\n"
                  "  --refine N          with --model or --baseline analytic: refine the part\n"
                  "                      transforms on the target proxy by N Levenberg-Marquardt\n"
                  "                      steps of the edge-length objective before LBS\n"
                  "                      (core/retarget/refine.h); 0 = off (default)\n"
                  "  --help              this text\n");
  return usage;
}

// Accepts "--flag value" and "--flag=value". Returns an error message or "".
std::string ParseArgs(int argc, char** argv, Args& args) {
  for (int i = 1; i < argc; ++i) {
    absl::string_view arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      args.help = true;
      continue;
    }
    absl::string_view name = arg;
    std::optional<std::string> value;
    if (const size_t eq = arg.find('='); eq != absl::string_view::npos) {
      name = arg.substr(0, eq);
      value = std::string(arg.substr(eq + 1));
    }
    const bool known = name == "--manifest" || name == "--predictions" || name == "--baseline" ||
                       name == "--model" || name == "--json" || name == "--write-predictions" ||
                       name == "--limit" || name == "--group" || name == "--refine";
    if (!known) return absl::StrCat("unknown argument \"", arg, "\"");
    if (!value) {
      if (i + 1 >= argc) return absl::StrCat(name, " needs a value");
      value = argv[++i];
    }
    if (name == "--manifest") {
      args.manifest = *value;
    } else if (name == "--predictions") {
      args.predictions = *value;
    } else if (name == "--baseline") {
      args.baseline = *value;
    } else if (name == "--model") {
      args.model = *value;
    } else if (name == "--json") {
      args.json = *value;
    } else if (name == "--write-predictions") {
      args.write_predictions = *value;
    } else if (name == "--group") {
      args.options.group_prefix = *value;
    } else if (name == "--refine") {
      if (!absl::SimpleAtoi(*value, &args.refine) || args.refine < 0) {
        return absl::StrCat("--refine must be an integer >= 0, got \"", *value, "\"");
      }
    } else if (name == "--limit") {
      if (!absl::SimpleAtoi(*value, &args.options.limit) || args.options.limit < 0) {
        return absl::StrCat("--limit must be an integer >= 0, got \"", *value, "\"");
      }
    }
  }
  if (args.help) return "";
  if (args.manifest.empty()) return "--manifest is required";
  if (args.predictions.has_value() + args.baseline.has_value() +
          (args.model.has_value() && !args.baseline) !=
      1) {
    return "give exactly one of --predictions DIR, --model WEIGHTS or --baseline NAME";
  }
  if (args.predictions && args.predictions->empty()) return "--predictions needs a folder";
  if (args.refine > 0 && (!args.model || (args.baseline && *args.baseline != "analytic"))) {
    return "--refine needs --model WEIGHTS (alone or with --baseline analytic)";
  }
  return "";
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

}  // namespace

int main(int argc, char** argv) {
  Args args;
  if (const std::string error = ParseArgs(argc, argv, args); !error.empty()) {
    std::cerr << "rigless-eval: " << error << "\n\n" << Usage();
    return 2;
  }
  if (args.help) {
    std::cout << Usage();
    return 0;
  }

  // Refinement is an option of the model predictors, not a predictor kind of
  // its own, so it bypasses the by-name table.
  auto predictor =
      args.refine > 0
          ? rigless::MakeModelPredictor(*args.model, /*use_decoder=*/!args.baseline, args.refine)
      : args.predictions ? rigless::CreatePredictor("predictions", *args.predictions)
      : args.baseline    ? rigless::CreatePredictor(*args.baseline, args.model.value_or(""))
                         : rigless::CreatePredictor("model", *args.model);
  if (!predictor.ok()) {
    std::cerr << "rigless-eval: " << predictor.status().message() << "\n";
    return 2;
  }
  if (!args.write_predictions.empty()) {
    *predictor = std::make_unique<WritingPredictor>(*std::move(predictor), args.write_predictions);
  }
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
  if (!args.json.empty()) {
    std::ofstream out(args.json);
    out << rigless::ReportToJson(*report);
    out.close();
    if (!out) {
      std::cerr << "rigless-eval: cannot write " << args.json << "\n";
      return 1;
    }
  }
  return 0;
}
