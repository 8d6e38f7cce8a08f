#include "core/eval/report_json.h"

namespace rigless::eval_internal {

nlohmann::json PartsUsedJson(const std::optional<PartsUsedSummary>& p) {
  if (!p) return nullptr;
  return {{"characters", p->characters}, {"mean", p->mean}, {"min", p->min}, {"max", p->max}};
}

nlohmann::json CharactersPartsUsedJson(absl::Span<const CharacterPartsUsed> characters) {
  nlohmann::json j = nlohmann::json::array();
  for (const CharacterPartsUsed& c : characters) {
    j.push_back({{"group", c.group},
                 {"rest_mesh", c.rest_mesh},
                 {"parts_used", c.parts_used},
                 {"ground_truth_parts", c.ground_truth_parts ? nlohmann::json(*c.ground_truth_parts)
                                                             : nlohmann::json(nullptr)}});
  }
  return j;
}

}  // namespace rigless::eval_internal
