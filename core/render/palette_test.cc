#include "core/render/palette.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <vector>

namespace rigless::render {
namespace {

int Distance(Rgb8 a, Rgb8 b) {
  return std::abs(a.r - b.r) + std::abs(a.g - b.g) + std::abs(a.b - b.b);
}

TEST(PaletteTest, FortyEightColoursAreDistinct) {
  for (int i = 0; i < kPaletteSize; ++i) {
    for (int j = i + 1; j < kPaletteSize; ++j) {
      EXPECT_GE(Distance(PartColor(i), PartColor(j)), 50) << "parts " << i << " and " << j;
    }
  }
}

TEST(PaletteTest, NeighbouringIdsDifferStrongly) {
  // Parts of one limb have consecutive ids (upper arm, lower arm, hand).
  for (int i = 0; i + 1 < kPaletteSize; ++i) {
    EXPECT_GE(Distance(PartColor(i), PartColor(i + 1)), 150) << "parts " << i << ", " << i + 1;
  }
}

TEST(PaletteTest, WrapsAndGreysUnlabelled) {
  EXPECT_EQ(PartColor(kPaletteSize + 3), PartColor(3));
  EXPECT_EQ(PartColor(-1), (Rgb8{128, 128, 128}));
  const std::vector<int> parts = {2, -1, 2};
  const std::vector<Rgb8> colors = PartColors(parts);
  ASSERT_EQ(colors.size(), 3u);
  EXPECT_EQ(colors[0], PartColor(2));
  EXPECT_EQ(colors[2], PartColor(2));
}

}  // namespace
}  // namespace rigless::render
