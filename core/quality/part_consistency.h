// Part consistency (docs/evaluation.md, paper §4.4): do predicted parts mean the same
// body part on every character of a group?
//
// In each character every predicted part is linked to the ground-truth part it
// overlaps most (most shared vertices; ties go to the smaller id). A predicted part's
// score is the largest fraction of characters in which it links to the same
// ground-truth part, counted over the characters in which that predicted part is
// non-empty (a part cannot link where it has no vertex; counting those characters
// too would score a perfect predictor below 1 on groups whose coarse rigs lack some
// ground-truth parts). Pred→GT is the mean score over predicted parts that are
// non-empty in at least one character; GT→Pred is the same with the roles swapped.
//
// Pure and thread-safe.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace rigless {

// One character (one rest mesh) of a group.
struct CharacterParts {
  std::string name;                   // for error messages, e.g. the rest mesh path
  std::vector<int32_t> predicted;     // per vertex: predicted part id (argmax of W), ≥ 0
  std::vector<int32_t> ground_truth;  // per vertex: ground-truth part id, ≥ 0
};

struct PartConsistency {
  double pred_to_gt = 0.0;  // in [0, 1]
  double gt_to_pred = 0.0;  // in [0, 1]
  int num_characters = 0;
  int predicted_parts_scored = 0;     // distinct predicted ids that were averaged
  int ground_truth_parts_scored = 0;  // distinct ground-truth ids that were averaged
};

// Scores a group. InvalidArgument if `characters` is empty, a character has no
// vertices, its two vectors differ in length, or an id is negative (each message
// names the character and, for ids, the vertex).
absl::StatusOr<PartConsistency> ComputePartConsistency(absl::Span<const CharacterParts> characters);

}  // namespace rigless
