// JSON pieces shared by the single-frame and the clip reports (runner.h, sequence.h).
// Internal to core/eval: nlohmann_json is a private dependency of rigless_core.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>

#include "absl/types/span.h"
#include "core/eval/runner.h"

namespace rigless::eval_internal {

// {characters, mean, min, max}, or null.
nlohmann::json PartsUsedJson(const std::optional<PartsUsedSummary>& summary);

// [{group, rest_mesh, parts_used, ground_truth_parts (or null)}, ...]
nlohmann::json CharactersPartsUsedJson(absl::Span<const CharacterPartsUsed> characters);

}  // namespace rigless::eval_internal
