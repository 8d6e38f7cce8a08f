#include "core/quality/part_consistency.h"

#include <algorithm>
#include <map>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace rigless {
namespace {

// For one character: every id of `from` that occurs, mapped to the id of `to` it shares
// most vertices with (smallest such id on ties).
std::map<int32_t, int32_t> LinkParts(const std::vector<int32_t>& from,
                                     const std::vector<int32_t>& to) {
  // Sorting packed (from, to) pairs groups equal pairs into runs: no table sized by the
  // largest id, and runs of one `from` id come out in ascending `to` order.
  std::vector<uint64_t> pairs(from.size());
  for (size_t i = 0; i < from.size(); ++i) {
    pairs[i] = (static_cast<uint64_t>(from[i]) << 32) | static_cast<uint32_t>(to[i]);
  }
  std::sort(pairs.begin(), pairs.end());
  std::map<int32_t, int32_t> link;
  std::map<int32_t, size_t> best_count;
  for (size_t begin = 0; begin < pairs.size();) {
    size_t end = begin;
    while (end < pairs.size() && pairs[end] == pairs[begin]) ++end;
    const auto f = static_cast<int32_t>(pairs[begin] >> 32);
    const auto t = static_cast<int32_t>(pairs[begin] & 0xffffffffu);
    const size_t count = end - begin;
    auto [it, inserted] = best_count.try_emplace(f, count);
    if (inserted || count > it->second) {
      it->second = count;
      link[f] = t;
    }
    begin = end;
  }
  return link;
}

struct DirectionScore {
  double mean = 0.0;
  int parts = 0;
};

DirectionScore ScoreDirection(const std::vector<std::map<int32_t, int32_t>>& links) {
  // part -> (linked part -> number of characters), and part -> characters where non-empty.
  std::map<int32_t, std::map<int32_t, int>> votes;
  std::map<int32_t, int> present;
  for (const auto& link : links) {
    for (const auto& [part, target] : link) {
      ++votes[part][target];
      ++present[part];
    }
  }
  DirectionScore score;
  double sum = 0.0;
  for (const auto& [part, targets] : votes) {
    int most = 0;
    for (const auto& [target, count] : targets) most = std::max(most, count);
    sum += static_cast<double>(most) / present[part];
  }
  score.parts = static_cast<int>(votes.size());
  if (score.parts > 0) score.mean = sum / score.parts;
  return score;
}

absl::Status CheckIds(const std::vector<int32_t>& ids, const CharacterParts& c, const char* which) {
  for (size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] < 0) {
      return absl::InvalidArgumentError(absl::StrCat("character ", c.name, ": ", which,
                                                     " part id of vertex ", i, " is ", ids[i],
                                                     ", ids must be >= 0"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<PartConsistency> ComputePartConsistency(
    absl::Span<const CharacterParts> characters) {
  if (characters.empty()) {
    return absl::InvalidArgumentError("part consistency needs at least one character");
  }
  std::vector<std::map<int32_t, int32_t>> pred_links;
  std::vector<std::map<int32_t, int32_t>> gt_links;
  for (const CharacterParts& c : characters) {
    if (c.predicted.size() != c.ground_truth.size()) {
      return absl::InvalidArgumentError(absl::StrCat("character ", c.name, ": ", c.predicted.size(),
                                                     " predicted part ids but ",
                                                     c.ground_truth.size(), " ground-truth ids"));
    }
    if (c.predicted.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("character ", c.name, " has no vertices"));
    }
    if (absl::Status s = CheckIds(c.predicted, c, "predicted"); !s.ok()) return s;
    if (absl::Status s = CheckIds(c.ground_truth, c, "ground-truth"); !s.ok()) return s;
    pred_links.push_back(LinkParts(c.predicted, c.ground_truth));
    gt_links.push_back(LinkParts(c.ground_truth, c.predicted));
  }
  const DirectionScore p2g = ScoreDirection(pred_links);
  const DirectionScore g2p = ScoreDirection(gt_links);
  PartConsistency result;
  result.pred_to_gt = p2g.mean;
  result.gt_to_pred = g2p.mean;
  result.predicted_parts_scored = p2g.parts;
  result.ground_truth_parts_scored = g2p.parts;
  result.num_characters = static_cast<int>(characters.size());
  return result;
}

}  // namespace rigless
