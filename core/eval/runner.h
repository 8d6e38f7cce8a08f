// Runs a Predictor over evaluation cases and aggregates the metrics of
// docs/evaluation.md per group and overall.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/eval/manifest.h"
#include "core/eval/predictor.h"
#include "core/quality/part_consistency.h"
#include "core/quality/pose_metrics.h"

namespace rigless {

struct EvalOptions {
  // Only cases whose group starts with this prefix; "" (default) keeps all.
  std::string group_prefix;
  // At most this many cases, the first ones in manifest order after the group
  // filter; 0 (default) keeps all.
  int limit = 0;
  // Called after each case with (cases done, cases total); unset by default.
  std::function<void(int, int)> progress;
};

// The cases RunEvaluation will evaluate under `options`. InvalidArgument if the
// limit is negative or no case is left (the message names the prefix).
absl::StatusOr<std::vector<EvalCase>> SelectCases(absl::Span<const EvalCase> cases,
                                                  const EvalOptions& options);

struct CaseResult {
  std::string id;
  std::string group;
  PoseMetrics metrics;
  double predict_seconds = 0.0;  // wall time of Predictor::Predict
};

// How many parts a predictor uses on one character (rest mesh file) of a group: the
// distinct predicted part ids at its first case, beside the ground truth's count.
struct CharacterPartsUsed {
  std::string group;
  std::string rest_mesh;
  int parts_used = 0;
  std::optional<int> ground_truth_parts;  // distinct ids of its parts file, if the case has one
};

// Parts used over some characters.
struct PartsUsedSummary {
  int characters = 0;
  double mean = 0.0;
  int min = 0;
  int max = 0;
};

// Over the characters of `group`, or all of them when `group` is "all"; nullopt if none.
std::optional<PartsUsedSummary> SummarizePartsUsed(absl::Span<const CharacterPartsUsed> characters,
                                                   std::string_view group);

// "12.3 (9-14)": mean (min-max), or "-" for nullopt. For tables.
std::string FormatPartsUsed(const std::optional<PartsUsedSummary>& summary);

struct GroupSummary {
  std::string group;  // "all" for the overall row
  int cases = 0;
  // Means over the group's cases, in reporting units (MVE ×100, PMD ×1000, edge error
  // as a fraction).
  double mve_percent = 0.0;
  double pmd_milli = 0.0;
  double edge_error = 0.0;
  // Set when at least one character of the group has both ground-truth parts (manifest
  // *_parts) and predicted parts (from the predictor). Only those characters count;
  // each character (rest mesh file) uses the parts predicted at its first case. For the
  // overall row: the case-weighted mean of the groups' scores.
  std::optional<PartConsistency> parts;
  // Parts used per character, for predictors that report parts (nullopt otherwise).
  std::optional<PartsUsedSummary> parts_used;
};

struct EvalReport {
  std::string predictor;             // Predictor::name()
  std::vector<CaseResult> cases;     // in evaluation order
  std::vector<GroupSummary> groups;  // in order of first appearance
  GroupSummary overall;              // mean over all cases
  // Every (group, rest mesh) with predicted parts, source and target, in order of first
  // appearance; empty for predictors without parts.
  std::vector<CharacterPartsUsed> characters;
};

// Selects cases (SelectCases), lets the predictor check them, then per case starts a
// stream (Predictor::BeginStream: cases are independent), reads the
// meshes (rest meshes and parts files are read once and reused), predicts and
// evaluates. The first error stops the run; it names the case and, for files, the
// path: unreadable meshes, posed/rest vertex-count mismatches, parts files whose
// length differs from their mesh, predictions of the wrong shape.
absl::StatusOr<EvalReport> RunEvaluation(absl::Span<const EvalCase> cases, Predictor& predictor,
                                         const EvalOptions& options = {});

// A pipe table, one row per group then "all":
//   | group | cases | MVE ×100 | PMD ×1000 | edge err | part cons. P→G | G→P | parts used |
// Part consistency and parts used (FormatPartsUsed) show "-" where not available.
std::string FormatReportTable(const EvalReport& report);

// The report as JSON (groups, overall and every case), for scripts and dashboards.
std::string ReportToJson(const EvalReport& report);

}  // namespace rigless
