#include "core/render/palette.h"

#include <algorithm>
#include <cmath>

namespace rigless::render {
namespace {

// HSV with h in degrees [0, 360), s and v in [0, 1].
Rgb8 FromHsv(float h, float s, float v) {
  auto channel = [&](float n) {
    const float k = std::fmod(n + h / 60.0f, 6.0f);
    const float x = v - v * s * std::clamp(std::min(k, 4.0f - k), 0.0f, 1.0f);
    return static_cast<uint8_t>(std::lround(255.0f * x));
  };
  return {channel(5), channel(3), channel(1)};
}

}  // namespace

Rgb8 PartColor(int part) {
  if (part < 0) return {128, 128, 128};
  // Hue offsets per tier keep a colour of one tier away from the same hue in another.
  struct Tier {
    float s, v, hue_offset;
  };
  constexpr Tier kTiers[4] = {
      {0.85f, 0.95f, 0.0f}, {0.50f, 1.00f, 15.0f}, {0.95f, 0.60f, 7.5f}, {0.60f, 0.80f, 22.5f}};
  const int k = part % kPaletteSize;
  // 5 is coprime to 12: k * 5 mod 12 visits every hue once per tier, 150 degrees apart.
  const Tier& t = kTiers[k / 12];
  const float hue = 30.0f * static_cast<float>((k * 5) % 12) + t.hue_offset;
  return FromHsv(hue, t.s, t.v);
}

std::vector<Rgb8> PartColors(std::span<const int> parts) {
  std::vector<Rgb8> colors(parts.size());
  std::transform(parts.begin(), parts.end(), colors.begin(), PartColor);
  return colors;
}

}  // namespace rigless::render
