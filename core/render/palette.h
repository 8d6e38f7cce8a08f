// Distinct colours for part ids, so a part colouring reads at a glance.
#pragma once

#include <span>
#include <vector>

#include "core/render/image.h"

namespace rigless::render {

// Number of distinct colours before PartColor repeats.
inline constexpr int kPaletteSize = 48;

// Colour of part `part`: 12 hues 150 degrees apart (so consecutive ids, e.g. the upper arm,
// lower arm and hand of a humanoid, get very different hues) in 4 saturation/brightness
// tiers (ids 0-11 saturated, 12-23 pale, 24-35 dark, 36-47 muted; any two colours differ by at
// least 50 in the sum of |ΔR|, |ΔG|, |ΔB|). Ids >= kPaletteSize wrap
// around; negative ids (unlabelled) are mid grey.
Rgb8 PartColor(int part);

// PartColor of each element: per-vertex colours from per-vertex part ids.
std::vector<Rgb8> PartColors(std::span<const int> parts);

}  // namespace rigless::render
