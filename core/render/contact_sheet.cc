#include "core/render/contact_sheet.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <utility>

#include "absl/strings/str_cat.h"

namespace rigless::render {

PixelRect SheetLayout::Tile(int row, int column) const {
  return {gap + column * (tile_width + gap), title_height + gap + row * (tile_height + gap),
          tile_width, tile_height};
}

PixelRect SheetLayout::MeshArea(int row, int column) const {
  PixelRect t = Tile(row, column);
  return {t.x, t.y + label_height, t.width, t.height - label_height};
}

absl::StatusOr<SheetLayout> ComputeSheetLayout(int rows, int columns,
                                               const ContactSheetOptions& options) {
  constexpr int kMaxSide = 16384;  // keeps width * height * 3 far from overflowing int
  if (rows < 1 || columns < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("a contact sheet needs at least one tile, got ", rows, "x", columns));
  }
  if (options.tile_width < 16 || options.tile_height < 16 || options.tile_width > kMaxSide ||
      options.tile_height > kMaxSide) {
    return absl::InvalidArgumentError(absl::StrCat("tile size ", options.tile_width, "x",
                                                   options.tile_height, " must be in [16, ",
                                                   kMaxSide, "] pixels per side"));
  }
  if (options.gap < 0 || options.gap > 1024) {
    return absl::InvalidArgumentError(absl::StrCat("gap ", options.gap, " must be in [0, 1024]"));
  }
  if (options.text_scale < 1 || options.text_scale > 16) {
    return absl::InvalidArgumentError(
        absl::StrCat("text_scale ", options.text_scale, " must be in [1, 16]"));
  }
  if (!(options.margin >= 0 && options.margin < 0.5f)) {
    return absl::InvalidArgumentError(
        absl::StrCat("margin ", options.margin, " must be in [0, 0.5) of the tile"));
  }
  SheetLayout l;
  l.tile_width = options.tile_width;
  l.tile_height = options.tile_height;
  l.gap = options.gap;
  const int pad = options.text_scale * 2;
  l.label_height = std::min(TextHeight(options.text_scale) + 2 * pad, options.tile_height / 2);
  l.title_height = options.title.empty() ? 0 : TextHeight(options.text_scale) + 2 * pad;
  const int64_t width = int64_t{columns} * (l.tile_width + l.gap) + l.gap;
  const int64_t height = int64_t{rows} * (l.tile_height + l.gap) + l.gap + l.title_height;
  if (width > kMaxSide || height > kMaxSide) {
    return absl::InvalidArgumentError(
        absl::StrCat("a ", rows, "x", columns, " sheet of ", l.tile_width, "x", l.tile_height,
                     " tiles would be ", width, "x", height, " pixels; the limit is ", kMaxSide,
                     " per side: use fewer tiles or a smaller tile size"));
  }
  l.width = static_cast<int>(width);
  l.height = static_cast<int>(height);
  return l;
}

absl::StatusOr<Image> RenderContactSheet(const std::vector<std::vector<SheetTile>>& rows,
                                         const ContactSheetOptions& options) {
  int columns = 0;
  for (const auto& row : rows) columns = std::max(columns, static_cast<int>(row.size()));
  absl::StatusOr<SheetLayout> layout_or =
      ComputeSheetLayout(static_cast<int>(rows.size()), columns, options);
  if (!layout_or.ok()) return layout_or.status();
  const SheetLayout& layout = *layout_or;

  // Fit scale of every tile, then the minimum over each set of tiles that share a scale.
  std::vector<std::vector<ViewBounds>> bounds(rows.size());
  std::vector<std::vector<float>> scale(rows.size());
  std::map<std::pair<size_t, int>, float> shared;  // (row or 0, scale_group) -> scale
  for (size_t r = 0; r < rows.size(); ++r) {
    for (size_t c = 0; c < rows[r].size(); ++c) {
      const SheetTile& tile = rows[r][c];
      bounds[r].push_back(tile.mesh ? ProjectedBounds(tile.mesh->vertices, tile.view)
                                    : ViewBounds{});
      const PixelRect area = layout.MeshArea(static_cast<int>(r), static_cast<int>(c));
      scale[r].push_back(FitScale(bounds[r][c], area.width, area.height, options.margin));
      const std::pair<size_t, int> key{options.scale_mode == ScaleMode::kRow ? r : 0,
                                       tile.scale_group};
      auto [it, inserted] = shared.try_emplace(key, scale[r][c]);
      if (!inserted) it->second = std::min(it->second, scale[r][c]);
    }
  }
  if (options.scale_mode != ScaleMode::kTile) {
    for (size_t r = 0; r < rows.size(); ++r) {
      for (size_t c = 0; c < rows[r].size(); ++c) {
        scale[r][c] =
            shared.at({options.scale_mode == ScaleMode::kRow ? r : 0, rows[r][c].scale_group});
      }
    }
  }

  Image image(layout.width, layout.height, options.sheet_color);
  if (!options.title.empty()) {
    const int pad = options.text_scale * 2;
    const PixelRect band{0, 0, layout.width, layout.title_height};
    DrawText(image, layout.gap + pad, pad,
             FitText(options.title, options.text_scale, layout.width - 2 * (layout.gap + pad)),
             options.text_color, options.text_scale, band);
  }
  for (size_t r = 0; r < rows.size(); ++r) {
    for (size_t c = 0; c < rows[r].size(); ++c) {
      const SheetTile& tile = rows[r][c];
      const int ri = static_cast<int>(r), ci = static_cast<int>(c);
      const PixelRect rect = layout.Tile(ri, ci);
      image.FillRect(rect, options.tile_color);
      const int pad = options.text_scale * 2;
      DrawText(image, rect.x + pad, rect.y + pad,
               FitText(tile.label, options.text_scale, rect.width - 2 * pad), options.text_color,
               options.text_scale, rect);
      if (tile.mesh == nullptr || bounds[r][c].empty) continue;
      const absl::Status status = RenderMesh(*tile.mesh, tile.vertex_colors,
                                             CenteredCamera(bounds[r][c], tile.view, scale[r][c]),
                                             options.shading, layout.MeshArea(ri, ci), image);
      if (!status.ok()) {
        return absl::InvalidArgumentError(absl::StrCat("tile (row ", r, ", column ", c, ", '",
                                                       tile.label, "'): ", status.message()));
      }
    }
  }
  return image;
}

}  // namespace rigless::render
