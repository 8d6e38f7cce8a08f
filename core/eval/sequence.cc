#include "core/eval/sequence.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "core/base/status_macros.h"
#include "core/eval/report_json.h"
#include "core/eval/rigid_part_motion.h"
#include "core/io/mesh_io.h"

namespace rigless {
namespace {

absl::Status InClip(const SequenceCase& c, const absl::Status& status) {
  return absl::Status(status.code(), absl::StrCat("clip ", c.id, ": ", status.message()));
}

absl::Status CheckFramesExist(absl::Span<const SequenceCase> cases) {
  constexpr int kShown = 5;
  std::vector<std::string> missing;
  for (const SequenceCase& c : cases) {
    for (const std::filesystem::path* folder : {&c.source_frames, &c.target_frames}) {
      for (int t = 0; t < c.frames; ++t) {
        const std::filesystem::path file = SequenceFramePath(*folder, t);
        std::error_code error;
        if (!std::filesystem::is_regular_file(file, error)) missing.push_back(file.string());
      }
    }
  }
  if (missing.empty()) return absl::OkStatus();
  const size_t shown = std::min<size_t>(missing.size(), kShown);
  return absl::NotFoundError(
      absl::StrCat(missing.size(), " frame files of the clips are missing, e.g. ",
                   absl::StrJoin(missing.begin(), missing.begin() + shown, ", "),
                   missing.size() > shown ? ", ..." : ""));
}

absl::StatusOr<Mesh> ReadFrame(const std::filesystem::path& file, const Mesh& rest,
                               const std::filesystem::path& rest_path) {
  RIGLESS_ASSIGN_OR_RETURN(Mesh frame, ReadMesh(file));
  if (frame.num_vertices() != rest.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrCat(file.string(), " has ", frame.num_vertices(),
                                                   " vertices, ", rest_path.string(), " has ",
                                                   rest.num_vertices()));
  }
  return frame;
}

// Records the parts a predictor uses on a clip's rest mesh (at the first frame), once
// per (group, rest mesh).
absl::Status AddCharacter(const std::string& group, const std::filesystem::path& rest,
                          const std::optional<std::filesystem::path>& gt_path,
                          const std::optional<std::vector<int32_t>>& predicted, const Mesh& mesh,
                          std::set<std::pair<std::string, std::string>>& seen,
                          std::vector<CharacterPartsUsed>& out) {
  if (!predicted) return absl::OkStatus();
  if (static_cast<int>(predicted->size()) != mesh.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrCat("predicted parts of ", rest.string(), " have ",
                                                   predicted->size(), " ids, the mesh has ",
                                                   mesh.num_vertices(), " vertices"));
  }
  if (!seen.emplace(group, rest.string()).second) return absl::OkStatus();
  CharacterPartsUsed used{group, rest.string(), CountPartsUsed(*predicted), std::nullopt};
  if (gt_path) {
    RIGLESS_ASSIGN_OR_RETURN(const std::vector<int32_t> gt,
                             ReadPartsFile(*gt_path, mesh.num_vertices()));
    used.ground_truth_parts = CountPartsUsed(gt);
  }
  out.push_back(std::move(used));
  return absl::OkStatus();
}

struct Accumulator {
  SequenceGroupSummary summary;
  double jitter_sum = 0.0;
  int jitter_cases = 0;

  void Add(const SequenceCaseResult& r) {
    ++summary.cases;
    summary.frames += r.frames;
    summary.mve_percent += r.mve_percent;
    summary.pmd_milli += r.pmd_milli;
    summary.edge_error += r.edge_error;
    summary.acceleration_error_percent += r.motion.acceleration_error_percent;
    if (r.motion.jitter_ratio) {
      jitter_sum += *r.motion.jitter_ratio;
      ++jitter_cases;
    }
  }

  SequenceGroupSummary Finish(absl::Span<const CharacterPartsUsed> characters) && {
    if (summary.cases > 0) {
      summary.mve_percent /= summary.cases;
      summary.pmd_milli /= summary.cases;
      summary.edge_error /= summary.cases;
      summary.acceleration_error_percent /= summary.cases;
    }
    if (jitter_cases > 0) summary.jitter_ratio = jitter_sum / jitter_cases;
    summary.parts_used = SummarizePartsUsed(characters, summary.group);
    return std::move(summary);
  }
};

nlohmann::json OptionalNumber(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

nlohmann::json SummaryJson(const SequenceGroupSummary& s) {
  return {{"group", s.group},
          {"cases", s.cases},
          {"frames", s.frames},
          {"mve_percent", s.mve_percent},
          {"pmd_milli", s.pmd_milli},
          {"edge_error", s.edge_error},
          {"acceleration_error_percent", s.acceleration_error_percent},
          {"jitter_ratio", OptionalNumber(s.jitter_ratio)},
          {"parts_used", eval_internal::PartsUsedJson(s.parts_used)}};
}

}  // namespace

absl::StatusOr<std::vector<SequenceCase>> SelectSequences(absl::Span<const SequenceCase> cases,
                                                          const SequenceOptions& options) {
  if (options.limit < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("clip limit must be >= 0 (0 = all), got ", options.limit));
  }
  std::vector<SequenceCase> selected;
  for (const SequenceCase& c : cases) {
    if (options.limit > 0 && static_cast<int>(selected.size()) >= options.limit) break;
    if (absl::StartsWith(c.group, options.group_prefix)) selected.push_back(c);
  }
  if (selected.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("no clip to evaluate: none of the ", cases.size(),
                     " clips has a group starting with \"", options.group_prefix, "\""));
  }
  return selected;
}

absl::StatusOr<SequenceReport> RunSequenceEvaluation(absl::Span<const SequenceCase> cases,
                                                     Predictor& predictor,
                                                     const SequenceOptions& options) {
  RIGLESS_ASSIGN_OR_RETURN(const std::vector<SequenceCase> selected,
                           SelectSequences(cases, options));
  RIGLESS_RETURN_IF_ERROR(CheckFramesExist(selected));
  std::vector<EvalCase> frame_cases;
  for (const SequenceCase& c : selected) {
    for (int t = 0; t < c.frames; ++t) frame_cases.push_back(SequenceFrameCase(c, t));
  }
  RIGLESS_RETURN_IF_ERROR(predictor.CheckCases(frame_cases));

  SequenceReport report;
  report.predictor = predictor.name();
  std::map<std::filesystem::path, Mesh> rest_meshes;
  const auto rest_mesh = [&](const std::filesystem::path& path) -> absl::StatusOr<const Mesh*> {
    auto it = rest_meshes.find(path);
    if (it == rest_meshes.end()) {
      RIGLESS_ASSIGN_OR_RETURN(Mesh mesh, ReadMesh(path));
      it = rest_meshes.emplace(path, std::move(mesh)).first;
    }
    return &it->second;
  };
  std::vector<Accumulator> groups;
  std::map<std::string, size_t> group_index;
  std::set<std::pair<std::string, std::string>> parts_seen;

  for (const SequenceCase& c : selected) {
    absl::StatusOr<const Mesh*> source_rest = rest_mesh(c.source_rest);
    if (!source_rest.ok()) return InClip(c, source_rest.status());
    absl::StatusOr<const Mesh*> target_rest = rest_mesh(c.target_rest);
    if (!target_rest.ok()) return InClip(c, target_rest.status());
    absl::StatusOr<double> height = ReferenceHeight((*target_rest)->vertices);
    if (!height.ok()) return InClip(c, height.status());

    SequenceCaseResult result;
    result.id = c.id;
    result.group = c.group;
    result.frames = c.frames;
    result.height = *height;
    ClipMotionAccumulator motion;
    predictor.BeginStream();
    for (int t = 0; t < c.frames; ++t) {
      const EvalCase frame_case = SequenceFrameCase(c, t);
      absl::StatusOr<Mesh> source_frame =
          ReadFrame(frame_case.source_posed, **source_rest, c.source_rest);
      if (!source_frame.ok()) return InClip(c, source_frame.status());
      absl::StatusOr<Mesh> target_frame =
          ReadFrame(frame_case.target_posed, **target_rest, c.target_rest);
      if (!target_frame.ok()) return InClip(c, target_frame.status());

      const PredictionRequest request{frame_case, **source_rest, source_frame->vertices,
                                      **target_rest};
      const auto start = std::chrono::steady_clock::now();
      absl::StatusOr<Prediction> prediction = predictor.Predict(request);
      result.predict_seconds +=
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (!prediction.ok()) {
        return InClip(c,
                      absl::Status(prediction.status().code(),
                                   absl::StrCat("frame ", t, ": ", prediction.status().message())));
      }
      absl::StatusOr<PoseMetrics> metrics = EvaluatePose(**target_rest, prediction->target_posed,
                                                         target_frame->vertices, frame_case.id);
      if (!metrics.ok()) return metrics.status();
      result.mve_percent += metrics->mve_percent;
      result.pmd_milli += metrics->pmd_milli;
      result.edge_error += metrics->edge.mean_relative_error;
      if (absl::Status added = motion.AddFrame(prediction->target_posed, target_frame->vertices);
          !added.ok()) {
        return InClip(c, added);
      }
      if (t == 0) {
        absl::Status status =
            AddCharacter(c.group, c.source_rest, c.source_parts, prediction->source_rest_parts,
                         **source_rest, parts_seen, report.characters);
        if (status.ok()) {
          status =
              AddCharacter(c.group, c.target_rest, c.target_parts, prediction->target_rest_parts,
                           **target_rest, parts_seen, report.characters);
        }
        if (!status.ok()) return InClip(c, status);
      }
    }
    result.mve_percent /= c.frames;
    result.pmd_milli /= c.frames;
    result.edge_error /= c.frames;
    absl::StatusOr<ClipMotionMetrics> clip = motion.Result(*height);
    if (!clip.ok()) return InClip(c, clip.status());
    result.motion = *clip;

    auto [it, inserted] = group_index.try_emplace(c.group, groups.size());
    if (inserted) {
      groups.emplace_back();
      groups.back().summary.group = c.group;
    }
    groups[it->second].Add(result);
    report.cases.push_back(std::move(result));
    if (options.progress) {
      options.progress(static_cast<int>(report.cases.size()), static_cast<int>(selected.size()));
    }
  }

  Accumulator overall;
  overall.summary.group = "all";
  for (const SequenceCaseResult& r : report.cases) overall.Add(r);
  for (Accumulator& g : groups) report.groups.push_back(std::move(g).Finish(report.characters));
  report.overall = std::move(overall).Finish(report.characters);
  return report;
}

std::string FormatSequenceTable(const SequenceReport& report) {
  size_t width = 5;  // "group"
  for (const SequenceGroupSummary& g : report.groups) width = std::max(width, g.group.size());
  std::string out = absl::StrFormat(
      "| %-*s | clips | frames | MVE ×100 | accel ×100 | jitter | edge err | parts used    |\n",
      width, "group");
  out += absl::StrFormat(
      "|%s|------:|-------:|---------:|-----------:|-------:|---------:|--------------:|\n",
      std::string(width + 2, '-'));
  const auto row = [&](const SequenceGroupSummary& g) {
    const std::string jitter = g.jitter_ratio ? absl::StrFormat("%.3f", *g.jitter_ratio) : "-";
    out += absl::StrFormat("| %-*s | %5d | %6d | %8.3f | %10.4f | %6s | %8.4f | %13s |\n", width,
                           g.group, g.cases, g.frames, g.mve_percent, g.acceleration_error_percent,
                           jitter, g.edge_error, FormatPartsUsed(g.parts_used));
  };
  for (const SequenceGroupSummary& g : report.groups) row(g);
  row(report.overall);
  return out;
}

std::string SequenceReportToJson(const SequenceReport& report) {
  nlohmann::json j;
  j["predictor"] = report.predictor;
  j["overall"] = SummaryJson(report.overall);
  j["groups"] = nlohmann::json::array();
  for (const SequenceGroupSummary& g : report.groups) j["groups"].push_back(SummaryJson(g));
  j["cases"] = nlohmann::json::array();
  for (const SequenceCaseResult& c : report.cases) {
    j["cases"].push_back({{"id", c.id},
                          {"group", c.group},
                          {"frames", c.frames},
                          {"height", c.height},
                          {"mve_percent", c.mve_percent},
                          {"pmd_milli", c.pmd_milli},
                          {"edge_error", c.edge_error},
                          {"acceleration_error_percent", c.motion.acceleration_error_percent},
                          {"jitter_ratio", OptionalNumber(c.motion.jitter_ratio)},
                          {"mean_truth_acceleration", c.motion.mean_truth_acceleration},
                          {"predict_seconds", c.predict_seconds}});
  }
  j["characters"] = eval_internal::CharactersPartsUsedJson(report.characters);
  return j.dump(2) + "\n";
}

}  // namespace rigless
