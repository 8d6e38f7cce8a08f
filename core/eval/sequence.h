// Runs a Predictor frame by frame over clip sequences (manifest.h, SequenceCase) and
// aggregates per-frame and temporal metrics per group and overall (docs/evaluation.md,
// "Clip sequences"): MVE, PMD and edge error averaged over a clip's frames,
// acceleration error and jitter ratio over the clip (core/quality/temporal_metrics.h).
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/eval/manifest.h"
#include "core/eval/predictor.h"
#include "core/eval/runner.h"
#include "core/quality/temporal_metrics.h"

namespace rigless {

struct SequenceOptions {
  // Only clips whose group starts with this prefix; "" (default) keeps all.
  std::string group_prefix;
  // At most this many clips, the first ones after the group filter; 0 (default): all.
  int limit = 0;
  // Called after each clip with (clips done, clips total); unset by default.
  std::function<void(int, int)> progress;
};

struct SequenceCaseResult {
  std::string id;
  std::string group;
  int frames = 0;
  double height = 0.0;  // h: Y extent of the target rest mesh
  // Means over the clip's frames, reporting units (MVE ×100, PMD ×1000, fraction).
  double mve_percent = 0.0;
  double pmd_milli = 0.0;
  double edge_error = 0.0;
  ClipMotionMetrics motion;      // acceleration error ×100, jitter ratio
  double predict_seconds = 0.0;  // wall time of all Predict calls of the clip
};

struct SequenceGroupSummary {
  std::string group;  // "all" for the overall row
  int cases = 0;
  int frames = 0;  // summed over the clips
  // Means over the clips (each clip weighs the same, whatever its length).
  double mve_percent = 0.0;
  double pmd_milli = 0.0;
  double edge_error = 0.0;
  double acceleration_error_percent = 0.0;
  // Mean over the clips that have a ratio (their truth moves); nullopt if none has.
  std::optional<double> jitter_ratio;
  std::optional<PartsUsedSummary> parts_used;  // predictors with parts (first frames)
};

struct SequenceReport {
  std::string predictor;
  std::vector<SequenceCaseResult> cases;
  std::vector<SequenceGroupSummary> groups;  // in order of first appearance
  SequenceGroupSummary overall;
  std::vector<CharacterPartsUsed> characters;  // as EvalReport::characters
};

// The clips RunSequenceEvaluation evaluates under `options`. InvalidArgument if the
// limit is negative or no clip is left.
absl::StatusOr<std::vector<SequenceCase>> SelectSequences(absl::Span<const SequenceCase> cases,
                                                          const SequenceOptions& options);

// Selects clips, checks that every frame file of every selected clip exists (NotFound
// with the count and the first few missing, before any prediction), lets the predictor
// check the frame cases (SequenceFrameCase: a predictions folder holds one OBJ per frame,
// "<clip id>/frame_NNNN"), then per clip calls Predictor::BeginStream and predicts the
// frames in order. Rest meshes are read once. The first error stops the run; it names
// the clip, and the frame file for mesh problems (unreadable, vertex counts that differ
// from the rest mesh).
absl::StatusOr<SequenceReport> RunSequenceEvaluation(absl::Span<const SequenceCase> cases,
                                                     Predictor& predictor,
                                                     const SequenceOptions& options = {});

// A pipe table, one row per group then "all":
//   | group | clips | frames | MVE ×100 | accel ×100 | jitter | edge err | parts used |
std::string FormatSequenceTable(const SequenceReport& report);

// The report as JSON: predictor, overall, groups, cases, characters.
std::string SequenceReportToJson(const SequenceReport& report);

}  // namespace rigless
