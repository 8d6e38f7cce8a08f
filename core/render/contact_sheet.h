// Contact sheets: a grid of labelled tiles, each one mesh in one view, drawn to a common scale
// so that sizes are comparable across tiles.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "core/render/image.h"
#include "core/render/rasterizer.h"

namespace rigless::render {

struct SheetTile {
  // Not owned; must stay alive during RenderContactSheet. Null draws an empty, labelled tile.
  const Mesh* mesh = nullptr;
  // One colour per vertex (e.g. PartColors of a part file), or empty for the uniform colour.
  std::span<const Rgb8> vertex_colors;
  View view = View::kFront;
  // Drawn at the tile's top left; cut with ".." when wider than the tile.
  std::string label;
  // Tiles share a scale only within one group (and, per ScaleMode, one sheet or row): e.g.
  // put a source character in another group than the target when their units differ.
  int scale_group = 0;
};

// Which tiles share one pixels-per-unit scale (always only tiles of the same scale_group).
enum class ScaleMode {
  kSheet,  // all tiles of a group: their meshes and views are comparable (default)
  kRow,    // the tiles of a group within one row; rows fill their tiles independently
  kTile,   // each tile is fitted on its own (largest view of every mesh, sizes not comparable)
};

struct ContactSheetOptions {
  int tile_width = 384;   // pixels, >= 16
  int tile_height = 384;  // pixels, >= 16, label band included
  int gap = 4;            // pixels between tiles and around the grid, >= 0
  // Free space around the largest mesh of a scale group, fraction of the mesh area per side.
  float margin = 0.05f;
  ScaleMode scale_mode = ScaleMode::kSheet;
  Rgb8 sheet_color{24, 24, 28};  // gaps and title band
  Rgb8 tile_color{56, 60, 68};   // tile background
  Rgb8 text_color{235, 235, 235};
  int text_scale = 2;  // font pixel size, >= 1
  std::string title;   // one line above the grid; none when empty
  ShadingOptions shading;
};

// Pixel geometry of a sheet (exposed so callers and tests can locate tiles).
struct SheetLayout {
  int width = 0;
  int height = 0;
  int title_height = 0;  // 0 without a title
  int label_height = 0;  // band at the top of each tile holding its label
  int tile_width = 0;
  int tile_height = 0;
  int gap = 0;
  // Whole tile (label band included) of row r, column c.
  PixelRect Tile(int row, int column) const;
  // Part of that tile where the mesh is drawn (below the label band).
  PixelRect MeshArea(int row, int column) const;
};

// Layout of a rows×columns grid. Errors: InvalidArgument for options out of range (the message
// names the field and the limit) or rows/columns < 1.
absl::StatusOr<SheetLayout> ComputeSheetLayout(int rows, int columns,
                                               const ContactSheetOptions& options);

// Draws `rows` (row-major; rows may differ in length, the grid is as wide as the longest row).
// Each mesh is centred in its tile, scaled per options.scale_mode. Errors: InvalidArgument for
// an empty grid, options out of range, or a tile whose colours or faces do not match its mesh
// (the message names the tile's row, column and label). Thread-compatible.
absl::StatusOr<Image> RenderContactSheet(const std::vector<std::vector<SheetTile>>& rows,
                                         const ContactSheetOptions& options);

}  // namespace rigless::render
