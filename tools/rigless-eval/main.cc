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

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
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
  bool help = false;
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

std::string Usage() {
  std::string usage =
      "usage: rigless-eval (--manifest FILE | --sequences FILE)\n"
      "                    (--predictions DIR | --model WEIGHTS | --baseline NAME [--model "
      "WEIGHTS]\n"
      "                    [--library MANIFEST]) [--json OUT.json] [--limit N] [--group PREFIX]\n"
      "                    [--refine N] [--smooth N] [--temporal-filter S]\n"
      "\n"
      "Scores predicted posed targets against the ground truth of an evaluation set\n"
      "(manifest.jsonl) and prints MVE x100, PMD x1000, edge error, part consistency and\n"
      "parts used per group and overall; with --sequences, clips frame by frame: MVE, edge\n"
      "error, acceleration error x100 and jitter ratio (docs/evaluation.md).\n"
      "\n"
      "  --manifest FILE     the set's manifest.jsonl (paths in it are relative to it)\n"
      "  --sequences FILE    a clip manifest instead (source_frames/target_frames folders of\n"
      "                      frame_NNNN.obj, e.g. ../shared/eval/dev-seq/manifest.jsonl)\n"
      "  --predictions DIR   read predictions from DIR: <case id with / -> __>.obj (clips:\n"
      "                      one file per frame, id <clip id>/frame_NNNN)\n"
      "  --model WEIGHTS     run the network in WEIGHTS (e.g. models/default/model.safetensors)\n"
      "  --baseline NAME     run a baseline instead; NAME is one of:\n";
  for (const rigless::PredictorKind& kind : rigless::PredictorKinds()) {
    if (kind.name == "predictions" || kind.name == "model") continue;  // their own flags
    const unsigned optional = kind.accepts & ~kind.needs;
    absl::StrAppend(
        &usage,
        Wrapped(
            absl::StrCat(kind.name, ": ", kind.help,
                         kind.needs != 0 ? absl::StrCat(" (give ", FlagNames(kind.needs), ")") : "",
                         optional != 0 ? absl::StrCat(" [", FlagNames(optional), "]") : ""),
            24, 92));
  }
  absl::StrAppend(
      &usage,
      "  --library MANIFEST  nn-parts: the labelled characters (rest meshes with\n"
      "                      *_parts) of MANIFEST vote; oracle: parts of rest meshes\n"
      "                      a case has no parts for, from identical library meshes\n"
      "  --json OUT.json     also write groups, overall and every case as JSON\n"
      "  --write-predictions DIR\n"
      "                      also write every prediction as an OBJ into DIR (named as\n"
      "                      --predictions reads them; for pictures: rigless-render)\n"
      "  --limit N           only the first N cases or clips (after --group); 0 = all\n"
      "  --group PREFIX      only cases whose group starts with PREFIX\n"
      "  --refine N          with --model or --baseline analytic: refine the part\n"
      "                      transforms on the target proxy by N Levenberg-Marquardt\n"
      "                      steps of the edge-length objective before LBS\n"
      "                      (core/retarget/refine.h); 0 = off (default)\n"
      "  --smooth N          oracle, nn-parts, self-fit: diffuse the target's parts N\n"
      "                      times over its mesh edges and blend the part motions\n"
      "                      with the diffused weights (LBS); 0 = hard parts (default)\n"
      "  --temporal-filter S with --sequences: exponential smoothing of the part\n"
      "                      transforms from frame to frame (the service's\n"
      "                      temporal_smoothing, 0..0.95); 0 = off (default)\n"
      "  --temporal-speed-scale V\n"
      "                      the filter's speed scale (height units per frame): the\n"
      "                      weight falls as a part moves faster; 0 = a fixed weight\n"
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
    const bool known = name == "--manifest" || name == "--sequences" || name == "--predictions" ||
                       name == "--baseline" || name == "--model" || name == "--library" ||
                       name == "--json" || name == "--write-predictions" || name == "--limit" ||
                       name == "--group" || name == "--refine" || name == "--smooth" ||
                       name == "--temporal-filter" || name == "--temporal-speed-scale";
    if (!known) return absl::StrCat("unknown argument \"", arg, "\"");
    if (!value) {
      if (i + 1 >= argc) return absl::StrCat(name, " needs a value");
      value = argv[++i];
    }
    if (name == "--manifest") {
      args.manifest = *value;
    } else if (name == "--sequences") {
      args.sequences = *value;
    } else if (name == "--predictions") {
      args.predictions = *value;
    } else if (name == "--baseline") {
      args.baseline = *value;
    } else if (name == "--model") {
      args.model = *value;
    } else if (name == "--library") {
      args.library = *value;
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
    } else if (name == "--smooth") {
      if (!absl::SimpleAtoi(*value, &args.smooth) || args.smooth < 0) {
        return absl::StrCat("--smooth must be an integer >= 0, got \"", *value, "\"");
      }
    } else if (name == "--temporal-speed-scale") {
      if (!absl::SimpleAtof(*value, &args.temporal_speed_scale) ||
          !(args.temporal_speed_scale >= 0)) {
        return absl::StrCat("--temporal-speed-scale must be a number >= 0, got \"", *value, "\"");
      }
    } else if (name == "--temporal-filter") {
      if (!absl::SimpleAtof(*value, &args.temporal_filter) ||
          !(args.temporal_filter >= 0 && args.temporal_filter <= 0.95f)) {
        return absl::StrCat("--temporal-filter must be a number in [0, 0.95], got \"", *value,
                            "\"");
      }
    } else if (name == "--limit") {
      if (!absl::SimpleAtoi(*value, &args.options.limit) || args.options.limit < 0) {
        return absl::StrCat("--limit must be an integer >= 0, got \"", *value, "\"");
      }
    }
  }
  if (args.help) return "";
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
  if (const std::string error = ParseArgs(argc, argv, args); !error.empty()) {
    std::cerr << "rigless-eval: " << error << "\n\n" << Usage();
    return 2;
  }
  if (args.help) {
    std::cout << Usage();
    return 0;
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
