#include "core/render/contact_sheet.h"

#include <gtest/gtest.h>

#include <vector>

#include "core/render/palette.h"
#include "tests/testing/test_meshes.h"

namespace rigless::render {
namespace {

using rigless::testing::Box;

ContactSheetOptions SmallSheet() {
  ContactSheetOptions o;
  o.tile_width = 120;
  o.tile_height = 100;
  o.gap = 3;
  return o;
}

// Columns of `rect` in which some pixel differs from `background`.
int CoveredWidth(const Image& image, const PixelRect& rect, Rgb8 background) {
  int lo = rect.x + rect.width, hi = rect.x - 1;
  for (int y = rect.y; y < rect.y + rect.height; ++y) {
    for (int x = rect.x; x < rect.x + rect.width; ++x) {
      if (!(image.at(x, y) == background)) lo = std::min(lo, x), hi = std::max(hi, x);
    }
  }
  return hi >= lo ? hi - lo + 1 : 0;
}

TEST(ContactSheetTest, LayoutSizeFollowsTilesGapsAndTitle) {
  ContactSheetOptions o = SmallSheet();
  absl::StatusOr<SheetLayout> l = ComputeSheetLayout(2, 3, o);
  ASSERT_TRUE(l.ok());
  EXPECT_EQ(l->width, 3 * 120 + 4 * 3);
  EXPECT_EQ(l->height, 2 * 100 + 3 * 3);
  EXPECT_EQ(l->Tile(1, 2).x, 3 + 2 * 123);
  EXPECT_EQ(l->Tile(1, 2).y, 3 + 103);
  EXPECT_EQ(l->MeshArea(0, 0).height, 100 - l->label_height);
  o.title = "case 7";
  absl::StatusOr<SheetLayout> titled = ComputeSheetLayout(2, 3, o);
  ASSERT_TRUE(titled.ok());
  EXPECT_GT(titled->title_height, 0);
  EXPECT_EQ(titled->height, l->height + titled->title_height);
  EXPECT_EQ(titled->Tile(0, 0).y, titled->title_height + 3);
}

TEST(ContactSheetTest, RejectsBadOptionsNamingTheField) {
  ContactSheetOptions o = SmallSheet();
  o.tile_width = 4;
  absl::StatusOr<SheetLayout> l = ComputeSheetLayout(1, 1, o);
  EXPECT_EQ(l.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(l.status().message().find("tile size"), std::string::npos);
  o = SmallSheet();
  o.margin = 0.7f;
  EXPECT_EQ(ComputeSheetLayout(1, 1, o).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeSheetLayout(0, 1, SmallSheet()).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeSheetLayout(1, 1000, SmallSheet()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ContactSheetTest, ImageHasTheLayoutSizeAndRaggedRowsWork) {
  const Mesh box = Box({-1, -1, -1}, {1, 1, 1});
  std::vector<std::vector<SheetTile>> rows = {
      {{&box, {}, View::kFront, "a"}, {&box, {}, View::kSide, "b"}},
      {{&box, {}, View::kFront, "c"}}};
  absl::StatusOr<Image> sheet = RenderContactSheet(rows, SmallSheet());
  ASSERT_TRUE(sheet.ok()) << sheet.status();
  absl::StatusOr<SheetLayout> l = ComputeSheetLayout(2, 2, SmallSheet());
  EXPECT_EQ(sheet->width(), l->width);
  EXPECT_EQ(sheet->height(), l->height);
  // The missing tile (row 1, column 1) stays sheet-coloured.
  const PixelRect missing = l->Tile(1, 1);
  EXPECT_EQ(sheet->at(missing.x + 50, missing.y + 50), SmallSheet().sheet_color);
}

TEST(ContactSheetTest, SharedScaleKeepsSizesComparable) {
  const Mesh small = Box({-1, -1, -1}, {1, 1, 1});
  const Mesh large = Box({-2, -2, -2}, {2, 2, 2});
  std::vector<std::vector<SheetTile>> rows = {
      {{&small, {}, View::kFront, ""}, {&large, {}, View::kFront, ""}}};
  ContactSheetOptions o = SmallSheet();
  o.margin = 0.1f;
  absl::StatusOr<SheetLayout> l = ComputeSheetLayout(1, 2, o);
  ASSERT_TRUE(l.ok());
  for (ScaleMode mode : {ScaleMode::kSheet, ScaleMode::kRow, ScaleMode::kTile}) {
    o.scale_mode = mode;
    absl::StatusOr<Image> sheet = RenderContactSheet(rows, o);
    ASSERT_TRUE(sheet.ok()) << sheet.status();
    const int w_small = CoveredWidth(*sheet, l->MeshArea(0, 0), o.tile_color);
    const int w_large = CoveredWidth(*sheet, l->MeshArea(0, 1), o.tile_color);
    if (mode == ScaleMode::kTile) {
      EXPECT_NEAR(w_small, w_large, 1);
    } else {
      EXPECT_NEAR(2 * w_small, w_large, 2) << "mode " << static_cast<int>(mode);
      // The large box fills the height of its mesh area up to the margin.
      EXPECT_NEAR(w_large, 0.8 * l->MeshArea(0, 1).height, 2);
    }
  }
}

TEST(ContactSheetTest, RowScaleIsPerRow) {
  const Mesh small = Box({-1, -1, -1}, {1, 1, 1});
  const Mesh large = Box({-2, -2, -2}, {2, 2, 2});
  std::vector<std::vector<SheetTile>> rows = {{{&small, {}, View::kFront, ""}},
                                              {{&large, {}, View::kFront, ""}}};
  ContactSheetOptions o = SmallSheet();
  absl::StatusOr<SheetLayout> l = ComputeSheetLayout(2, 1, o);
  o.scale_mode = ScaleMode::kRow;
  absl::StatusOr<Image> per_row = RenderContactSheet(rows, o);
  o.scale_mode = ScaleMode::kSheet;
  absl::StatusOr<Image> shared = RenderContactSheet(rows, o);
  ASSERT_TRUE(per_row.ok() && shared.ok());
  EXPECT_NEAR(CoveredWidth(*per_row, l->MeshArea(0, 0), o.tile_color),
              CoveredWidth(*per_row, l->MeshArea(1, 0), o.tile_color), 1);
  EXPECT_NEAR(2 * CoveredWidth(*shared, l->MeshArea(0, 0), o.tile_color),
              CoveredWidth(*shared, l->MeshArea(1, 0), o.tile_color), 2);
}

TEST(ContactSheetTest, ScaleGroupsAreFittedSeparately) {
  const Mesh small = Box({-1, -1, -1}, {1, 1, 1});
  const Mesh large = Box({-2, -2, -2}, {2, 2, 2});
  // The small box alone in group 1 fills its tile; the large one scales group 0.
  std::vector<std::vector<SheetTile>> rows = {{{&small, {}, View::kFront, "", 1},
                                               {&large, {}, View::kFront, "", 0},
                                               {&small, {}, View::kFront, "", 0}}};
  const ContactSheetOptions o = SmallSheet();
  absl::StatusOr<SheetLayout> l = ComputeSheetLayout(1, 3, o);
  absl::StatusOr<Image> sheet = RenderContactSheet(rows, o);
  ASSERT_TRUE(sheet.ok());
  const int own = CoveredWidth(*sheet, l->MeshArea(0, 0), o.tile_color);
  const int large_width = CoveredWidth(*sheet, l->MeshArea(0, 1), o.tile_color);
  const int grouped = CoveredWidth(*sheet, l->MeshArea(0, 2), o.tile_color);
  EXPECT_NEAR(own, large_width, 1);
  EXPECT_NEAR(2 * grouped, large_width, 2);
}

TEST(ContactSheetTest, LabelsAndTitleAreDrawn) {
  const Mesh box = Box({-1, -1, -1}, {1, 1, 1});
  ContactSheetOptions o = SmallSheet();
  o.title = "title";
  std::vector<std::vector<SheetTile>> rows = {{{&box, {}, View::kFront, "label"}}};
  absl::StatusOr<Image> sheet = RenderContactSheet(rows, o);
  ASSERT_TRUE(sheet.ok());
  absl::StatusOr<SheetLayout> l = ComputeSheetLayout(1, 1, o);
  auto has_text = [&](const PixelRect& r) {
    for (int y = r.y; y < r.y + r.height; ++y) {
      for (int x = r.x; x < r.x + r.width; ++x) {
        if (sheet->at(x, y) == o.text_color) return true;
      }
    }
    return false;
  };
  const PixelRect tile = l->Tile(0, 0);
  EXPECT_TRUE(has_text({tile.x, tile.y, tile.width, l->label_height}));
  EXPECT_TRUE(has_text({0, 0, l->width, l->title_height}));
  EXPECT_FALSE(has_text(l->MeshArea(0, 0)));
}

TEST(ContactSheetTest, BadTileNamesItsPosition) {
  const Mesh box = Box({-1, -1, -1}, {1, 1, 1});
  const std::vector<Rgb8> too_few(3, PartColor(0));
  std::vector<std::vector<SheetTile>> rows = {
      {{&box, {}, View::kFront, "ok"}, {&box, too_few, View::kFront, "wrong colours"}}};
  absl::StatusOr<Image> sheet = RenderContactSheet(rows, SmallSheet());
  EXPECT_EQ(sheet.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(sheet.status().message().find("column 1"), std::string::npos) << sheet.status();
  EXPECT_NE(sheet.status().message().find("wrong colours"), std::string::npos);
}

}  // namespace
}  // namespace rigless::render
