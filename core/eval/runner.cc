#include "core/eval/runner.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/base/status_macros.h"
#include "core/eval/report_json.h"
#include "core/eval/rigid_part_motion.h"
#include "core/io/mesh_io.h"

namespace rigless {
namespace {

absl::Status InCase(const EvalCase& c, const absl::Status& status) {
  return absl::Status(status.code(), absl::StrCat("case ", c.id, ": ", status.message()));
}

// Rest meshes and parts files recur across many cases; read each once.
class FileCache {
 public:
  absl::StatusOr<const Mesh*> GetMesh(const std::filesystem::path& path) {
    auto it = meshes_.find(path);
    if (it == meshes_.end()) {
      RIGLESS_ASSIGN_OR_RETURN(Mesh mesh, ReadMesh(path));
      it = meshes_.emplace(path, std::move(mesh)).first;
    }
    return &it->second;
  }

  absl::StatusOr<const std::vector<int32_t>*> Parts(const std::filesystem::path& path,
                                                    int num_vertices) {
    auto it = parts_.find(path);
    if (it == parts_.end()) {
      RIGLESS_ASSIGN_OR_RETURN(std::vector<int32_t> ids, ReadPartsFile(path, num_vertices));
      it = parts_.emplace(path, std::move(ids)).first;
    } else if (static_cast<int>(it->second.size()) != num_vertices) {
      return absl::InvalidArgumentError(absl::StrCat("parts file ", path.string(), " has ",
                                                     it->second.size(), " ids, its mesh has ",
                                                     num_vertices, " vertices"));
    }
    return &it->second;
  }

 private:
  std::map<std::filesystem::path, Mesh> meshes_;
  std::map<std::filesystem::path, std::vector<int32_t>> parts_;
};

// Characters of one group, keyed by rest mesh path, that have both kinds of parts.
using GroupCharacters = std::map<std::filesystem::path, CharacterParts>;

absl::Status AddCharacter(const std::filesystem::path& rest,
                          const std::optional<std::filesystem::path>& gt_path,
                          const std::optional<std::vector<int32_t>>& predicted, int num_vertices,
                          const char* which, FileCache& cache, GroupCharacters& characters) {
  if (!predicted) return absl::OkStatus();
  if (static_cast<int>(predicted->size()) != num_vertices) {
    return absl::InvalidArgumentError(absl::StrCat("predicted ", which, " parts have ",
                                                   predicted->size(), " ids, ", which, " rest has ",
                                                   num_vertices, " vertices"));
  }
  if (!gt_path || characters.count(rest) > 0) return absl::OkStatus();
  RIGLESS_ASSIGN_OR_RETURN(const std::vector<int32_t>* gt, cache.Parts(*gt_path, num_vertices));
  characters.emplace(rest, CharacterParts{rest.string(), *predicted, *gt});
  return absl::OkStatus();
}

struct GroupAccumulator {
  GroupSummary summary;
  GroupCharacters characters;
};

// Records the parts used by a character the first time it appears in a group.
absl::Status AddPartsUsed(const std::string& group, const std::filesystem::path& rest,
                          const std::optional<std::filesystem::path>& gt_path,
                          const std::optional<std::vector<int32_t>>& predicted, int num_vertices,
                          FileCache& cache, std::set<std::pair<std::string, std::string>>& seen,
                          std::vector<CharacterPartsUsed>& out) {
  if (!predicted || !seen.emplace(group, rest.string()).second) return absl::OkStatus();
  CharacterPartsUsed used{group, rest.string(), CountPartsUsed(*predicted), std::nullopt};
  if (gt_path) {
    RIGLESS_ASSIGN_OR_RETURN(const std::vector<int32_t>* gt, cache.Parts(*gt_path, num_vertices));
    used.ground_truth_parts = CountPartsUsed(*gt);
  }
  out.push_back(std::move(used));
  return absl::OkStatus();
}

void AddToSummary(GroupSummary& s, const PoseMetrics& m) {
  ++s.cases;
  s.mve_percent += m.mve_percent;
  s.pmd_milli += m.pmd_milli;
  s.edge_error += m.edge.mean_relative_error;
}

void FinishMeans(GroupSummary& s) {
  if (s.cases == 0) return;
  s.mve_percent /= s.cases;
  s.pmd_milli /= s.cases;
  s.edge_error /= s.cases;
}

nlohmann::json SummaryJson(const GroupSummary& s) {
  nlohmann::json j = {
      {"group", s.group},         {"cases", s.cases},           {"mve_percent", s.mve_percent},
      {"pmd_milli", s.pmd_milli}, {"edge_error", s.edge_error}, {"part_consistency", nullptr}};
  if (s.parts) {
    j["part_consistency"] = {{"pred_to_gt", s.parts->pred_to_gt},
                             {"gt_to_pred", s.parts->gt_to_pred},
                             {"characters", s.parts->num_characters}};
  }
  j["parts_used"] = eval_internal::PartsUsedJson(s.parts_used);
  return j;
}

}  // namespace

std::optional<PartsUsedSummary> SummarizePartsUsed(absl::Span<const CharacterPartsUsed> characters,
                                                   std::string_view group) {
  PartsUsedSummary s;
  double sum = 0.0;
  for (const CharacterPartsUsed& c : characters) {
    if (group != "all" && c.group != group) continue;
    s.min = s.characters == 0 ? c.parts_used : std::min(s.min, c.parts_used);
    s.max = s.characters == 0 ? c.parts_used : std::max(s.max, c.parts_used);
    sum += c.parts_used;
    ++s.characters;
  }
  if (s.characters == 0) return std::nullopt;
  s.mean = sum / s.characters;
  return s;
}

std::string FormatPartsUsed(const std::optional<PartsUsedSummary>& summary) {
  if (!summary) return "-";
  return absl::StrFormat("%.1f (%d-%d)", summary->mean, summary->min, summary->max);
}

absl::StatusOr<std::vector<EvalCase>> SelectCases(absl::Span<const EvalCase> cases,
                                                  const EvalOptions& options) {
  if (options.limit < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("case limit must be >= 0 (0 = all), got ", options.limit));
  }
  std::vector<EvalCase> selected;
  for (const EvalCase& c : cases) {
    if (options.limit > 0 && static_cast<int>(selected.size()) >= options.limit) break;
    if (absl::StartsWith(c.group, options.group_prefix)) selected.push_back(c);
  }
  if (selected.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("no case to evaluate: none of the ", cases.size(),
                     " cases has a group starting with \"", options.group_prefix, "\""));
  }
  return selected;
}

absl::StatusOr<EvalReport> RunEvaluation(absl::Span<const EvalCase> cases, Predictor& predictor,
                                         const EvalOptions& options) {
  RIGLESS_ASSIGN_OR_RETURN(const std::vector<EvalCase> selected, SelectCases(cases, options));
  RIGLESS_RETURN_IF_ERROR(predictor.CheckCases(selected));

  EvalReport report;
  report.predictor = predictor.name();
  report.overall.group = "all";
  FileCache cache;
  std::vector<GroupAccumulator> groups;
  std::map<std::string, size_t> group_index;
  std::set<std::pair<std::string, std::string>> parts_used_seen;  // (group, rest mesh)

  for (const EvalCase& c : selected) {
    absl::StatusOr<const Mesh*> source_rest = cache.GetMesh(c.source_rest);
    if (!source_rest.ok()) return InCase(c, source_rest.status());
    absl::StatusOr<const Mesh*> target_rest = cache.GetMesh(c.target_rest);
    if (!target_rest.ok()) return InCase(c, target_rest.status());
    absl::StatusOr<Mesh> source_posed = ReadMesh(c.source_posed);
    if (!source_posed.ok()) return InCase(c, source_posed.status());
    absl::StatusOr<Mesh> target_posed = ReadMesh(c.target_posed);
    if (!target_posed.ok()) return InCase(c, target_posed.status());
    const auto check_rows = [&](const Mesh& posed, const std::filesystem::path& posed_path,
                                const Mesh& rest, const std::filesystem::path& rest_path) {
      if (posed.num_vertices() == rest.num_vertices()) return absl::OkStatus();
      return InCase(c, absl::InvalidArgumentError(absl::StrCat(
                           posed_path.string(), " has ", posed.num_vertices(), " vertices, ",
                           rest_path.string(), " has ", rest.num_vertices())));
    };
    RIGLESS_RETURN_IF_ERROR(
        check_rows(*source_posed, c.source_posed, **source_rest, c.source_rest));
    RIGLESS_RETURN_IF_ERROR(
        check_rows(*target_posed, c.target_posed, **target_rest, c.target_rest));

    const PredictionRequest request{c, **source_rest, source_posed->vertices, **target_rest};
    predictor.BeginStream();
    const auto start = std::chrono::steady_clock::now();
    absl::StatusOr<Prediction> prediction = predictor.Predict(request);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (!prediction.ok()) return InCase(c, prediction.status());

    RIGLESS_ASSIGN_OR_RETURN(
        PoseMetrics metrics,
        EvaluatePose(**target_rest, prediction->target_posed, target_posed->vertices, c.id));

    auto [it, inserted] = group_index.try_emplace(c.group, groups.size());
    if (inserted) {
      groups.emplace_back();
      groups.back().summary.group = c.group;
    }
    GroupAccumulator& group = groups[it->second];
    absl::Status status =
        AddCharacter(c.source_rest, c.source_parts, prediction->source_rest_parts,
                     (*source_rest)->num_vertices(), "source", cache, group.characters);
    if (status.ok()) {
      status = AddCharacter(c.target_rest, c.target_parts, prediction->target_rest_parts,
                            (*target_rest)->num_vertices(), "target", cache, group.characters);
    }
    if (status.ok()) {
      status =
          AddPartsUsed(c.group, c.source_rest, c.source_parts, prediction->source_rest_parts,
                       (*source_rest)->num_vertices(), cache, parts_used_seen, report.characters);
    }
    if (status.ok()) {
      status =
          AddPartsUsed(c.group, c.target_rest, c.target_parts, prediction->target_rest_parts,
                       (*target_rest)->num_vertices(), cache, parts_used_seen, report.characters);
    }
    if (!status.ok()) return InCase(c, status);

    AddToSummary(group.summary, metrics);
    AddToSummary(report.overall, metrics);
    report.cases.push_back(CaseResult{c.id, c.group, metrics, seconds});
    if (options.progress)
      options.progress(static_cast<int>(report.cases.size()), static_cast<int>(selected.size()));
  }

  FinishMeans(report.overall);
  double p2g_sum = 0.0, g2p_sum = 0.0;
  int part_cases = 0, part_characters = 0;
  for (GroupAccumulator& g : groups) {
    FinishMeans(g.summary);
    if (!g.characters.empty()) {
      std::vector<CharacterParts> characters;
      for (auto& [path, parts] : g.characters) characters.push_back(std::move(parts));
      absl::StatusOr<PartConsistency> parts = ComputePartConsistency(characters);
      if (!parts.ok()) {
        return absl::Status(parts.status().code(), absl::StrCat("group ", g.summary.group, ": ",
                                                                parts.status().message()));
      }
      g.summary.parts = *parts;
      p2g_sum += parts->pred_to_gt * g.summary.cases;
      g2p_sum += parts->gt_to_pred * g.summary.cases;
      part_cases += g.summary.cases;
      part_characters += parts->num_characters;
    }
    g.summary.parts_used = SummarizePartsUsed(report.characters, g.summary.group);
    report.groups.push_back(std::move(g.summary));
  }
  report.overall.parts_used = SummarizePartsUsed(report.characters, "all");
  if (part_cases > 0) {
    PartConsistency overall;
    overall.pred_to_gt = p2g_sum / part_cases;
    overall.gt_to_pred = g2p_sum / part_cases;
    overall.num_characters = part_characters;
    report.overall.parts = overall;
  }
  return report;
}

std::string FormatReportTable(const EvalReport& report) {
  size_t width = 5;  // "group"
  for (const GroupSummary& g : report.groups) width = std::max(width, g.group.size());
  std::string out = absl::StrFormat(
      "| %-*s | cases | MVE ×100 | PMD ×1000 | edge err | "
      "part cons. P→G | G→P   | parts used    |\n",
      width, "group");
  out += absl::StrFormat(
      "|%s|------:|---------:|----------:|---------:|---------------:|------:|--------------:|\n",
      std::string(width + 2, '-'));
  const auto row = [&](const GroupSummary& g) {
    const std::string p2g = g.parts ? absl::StrFormat("%.3f", g.parts->pred_to_gt) : "-";
    const std::string g2p = g.parts ? absl::StrFormat("%.3f", g.parts->gt_to_pred) : "-";
    out += absl::StrFormat("| %-*s | %5d | %8.3f | %9.3f | %8.4f | %14s | %5s | %13s |\n", width,
                           g.group, g.cases, g.mve_percent, g.pmd_milli, g.edge_error, p2g, g2p,
                           FormatPartsUsed(g.parts_used));
  };
  for (const GroupSummary& g : report.groups) row(g);
  row(report.overall);
  return out;
}

std::string ReportToJson(const EvalReport& report) {
  nlohmann::json j;
  j["predictor"] = report.predictor;
  j["overall"] = SummaryJson(report.overall);
  j["groups"] = nlohmann::json::array();
  for (const GroupSummary& g : report.groups) j["groups"].push_back(SummaryJson(g));
  j["cases"] = nlohmann::json::array();
  for (const CaseResult& c : report.cases) {
    j["cases"].push_back({{"id", c.id},
                          {"group", c.group},
                          {"height", c.metrics.height},
                          {"mve_percent", c.metrics.mve_percent},
                          {"pmd_milli", c.metrics.pmd_milli},
                          {"edge_error", c.metrics.edge.mean_relative_error},
                          {"edges_used", c.metrics.edge.edges_used},
                          {"zero_length_edges_skipped", c.metrics.edge.zero_length_edges_skipped},
                          {"predict_seconds", c.predict_seconds}});
  }
  j["characters"] = eval_internal::CharactersPartsUsedJson(report.characters);
  return j.dump(2) + "\n";
}

}  // namespace rigless
