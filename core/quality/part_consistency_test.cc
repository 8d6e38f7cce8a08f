#include "core/quality/part_consistency.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace rigless {
namespace {

using ::testing::HasSubstr;

TEST(PartConsistencyTest, ThreeCharactersMatchHandComputedScores) {
  // A: pred 5 → gt 0, pred 7 → gt 1 (3 of 4 vertices), pred 9 → gt 1.
  //    gt 0 → pred 5, gt 1 → pred 7 (3 vs 1).
  // B: pred 5 has gt (0, 0, 1) → gt 0; pred 7 → gt 1. gt 0 → 5; gt 1 → 7 (3 vs 1).
  // C: parts swapped: pred 7 → gt 0, pred 5 → gt 1, pred 9 → gt 2.
  //    gt 0 → 7, gt 1 → 5, gt 2 → 9.
  const std::vector<CharacterParts> group = {
      {"A", {5, 5, 5, 7, 7, 7, 9}, {0, 0, 0, 1, 1, 1, 1}},
      {"B", {5, 5, 5, 7, 7, 7}, {0, 0, 1, 1, 1, 1}},
      {"C", {7, 7, 7, 5, 5, 5, 9}, {0, 0, 0, 1, 1, 1, 2}},
  };
  auto score = ComputePartConsistency(group);
  ASSERT_TRUE(score.ok()) << score.status();
  // Pred→GT: 5 links (0, 0, 1) → 2/3; 7 links (1, 1, 0) → 2/3; 9 is non-empty in A and
  // C only and links (1, 2) → 1/2. Mean (2/3 + 2/3 + 1/2) / 3 = 11/18.
  EXPECT_NEAR(score->pred_to_gt, 11.0 / 18.0, 1e-12);
  // GT→Pred: 0 links (5, 5, 7) → 2/3; 1 links (7, 7, 5) → 2/3; 2 only exists in C → 1.
  // Mean (2/3 + 2/3 + 1) / 3 = 7/9.
  EXPECT_NEAR(score->gt_to_pred, 7.0 / 9.0, 1e-12);
  EXPECT_EQ(score->num_characters, 3);
  EXPECT_EQ(score->predicted_parts_scored, 3);
  EXPECT_EQ(score->ground_truth_parts_scored, 3);
}

TEST(PartConsistencyTest, PerfectPredictionScoresOneEvenWhenARigLacksParts) {
  // The second character's rig is coarser (no part 1), like Kenney's one-bone limbs.
  const std::vector<CharacterParts> group = {
      {"fine", {0, 1, 2, 2}, {0, 1, 2, 2}},
      {"coarse", {0, 0, 2, 2}, {0, 0, 2, 2}},
  };
  auto score = ComputePartConsistency(group);
  ASSERT_TRUE(score.ok()) << score.status();
  EXPECT_DOUBLE_EQ(score->pred_to_gt, 1.0);
  EXPECT_DOUBLE_EQ(score->gt_to_pred, 1.0);
}

TEST(PartConsistencyTest, OverlapTiesLinkToTheSmallerId) {
  // In "tie" predicted part 0 overlaps gt 3 and gt 2 equally; it links to 2, which is
  // where it links in "clear" too, so the score is 1 (linking to 3 would give 1/2).
  const std::vector<CharacterParts> group = {
      {"tie", {0, 0}, {3, 2}},
      {"clear", {0, 0}, {2, 2}},
  };
  auto score = ComputePartConsistency(group);
  ASSERT_TRUE(score.ok()) << score.status();
  EXPECT_DOUBLE_EQ(score->pred_to_gt, 1.0);
}

TEST(PartConsistencyTest, OnePredictedPartForEverythingIsInconsistentForGt) {
  // Every vertex in part 0: Pred→GT is trivially consistent if the largest GT part is
  // the same, but no GT part can be told apart, which GT→Pred does not punish either;
  // what must hold is that part 0 links to the per-character majority GT part.
  const std::vector<CharacterParts> group = {
      {"a", {0, 0, 0}, {1, 1, 4}},
      {"b", {0, 0, 0}, {4, 4, 1}},
  };
  auto score = ComputePartConsistency(group);
  ASSERT_TRUE(score.ok()) << score.status();
  EXPECT_DOUBLE_EQ(score->pred_to_gt, 0.5);  // links 1 in a, 4 in b
  EXPECT_DOUBLE_EQ(score->gt_to_pred, 1.0);  // 1 and 4 both link to 0 everywhere
}

TEST(PartConsistencyTest, RejectsMismatchedLengthsNegativeIdsAndEmptyInput) {
  {
    const std::vector<CharacterParts> group = {{"Knight", {0, 1}, {0, 1, 1}}};
    auto score = ComputePartConsistency(group);
    ASSERT_FALSE(score.ok());
    EXPECT_THAT(score.status().message(),
                HasSubstr("character Knight: 2 predicted part ids but 3 ground-truth ids"));
  }
  {
    const std::vector<CharacterParts> group = {{"Mage", {0, -1}, {0, 1}}};
    auto score = ComputePartConsistency(group);
    ASSERT_FALSE(score.ok());
    EXPECT_THAT(score.status().message(), HasSubstr("Mage: predicted part id of vertex 1 is -1"));
  }
  EXPECT_FALSE(ComputePartConsistency({}).ok());
}

}  // namespace
}  // namespace rigless
