// RGB8 images, PNG output and text labels for the renderer's contact sheets.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace rigless::render {

// One 8-bit sRGB colour.
struct Rgb8 {
  uint8_t r = 0;
  uint8_t g = 0;
  uint8_t b = 0;

  friend bool operator==(const Rgb8&, const Rgb8&) = default;
};

// A rectangle of pixels: columns [x, x + width), rows [y, y + height); y grows downwards.
struct PixelRect {
  int x = 0;
  int y = 0;
  int width = 0;
  int height = 0;
};

// A width×height RGB8 image, row-major from the top-left pixel, 3 bytes per pixel, no row
// padding (the layout stb_image_write and most viewers expect). A plain value type: not
// thread-safe for concurrent writes, concurrent reads are fine.
class Image {
 public:
  Image() = default;
  // width, height >= 0; every pixel starts as `fill`.
  Image(int width, int height, Rgb8 fill = {});

  int width() const { return width_; }
  int height() const { return height_; }
  // Row-major RGB bytes, width() * height() * 3 of them.
  const uint8_t* data() const { return pixels_.data(); }
  uint8_t* data() { return pixels_.data(); }

  // Pixel access; (x, y) must lie inside the image (unchecked, like operator[]).
  Rgb8 at(int x, int y) const {
    const uint8_t* p = &pixels_[3 * (static_cast<size_t>(y) * width_ + x)];
    return {p[0], p[1], p[2]};
  }
  void set(int x, int y, Rgb8 c) {
    uint8_t* p = &pixels_[3 * (static_cast<size_t>(y) * width_ + x)];
    p[0] = c.r;
    p[1] = c.g;
    p[2] = c.b;
  }

  // Fills `rect` clipped to the image (parts outside are ignored).
  void FillRect(const PixelRect& rect, Rgb8 color);

 private:
  int width_ = 0;
  int height_ = 0;
  std::vector<uint8_t> pixels_;
};

// Encodes the image as PNG bytes. Errors: InvalidArgument for an empty image, Internal if the
// encoder fails.
absl::StatusOr<std::string> EncodePng(const Image& image);

// Writes the image as a PNG file (overwriting it). Errors: InvalidArgument for an empty image,
// NotFound when the parent folder does not exist, PermissionDenied/Unavailable when the file
// cannot be written (the message names the path).
absl::Status WritePng(const Image& image, const std::filesystem::path& path);

// Text labels with the stb_easy_font bitmap font (ASCII; other bytes are drawn as '?').
// One font unit is `scale`×`scale` pixels; a line is TextHeight(scale) pixels high.
int TextWidth(std::string_view text, int scale);
int TextHeight(int scale);
// Longest prefix of `text` that fits in `max_width` pixels; ends in ".." when it was cut.
std::string FitText(std::string_view text, int scale, int max_width);
// Draws one line of text with its top-left corner at (x, y), clipped to `clip` and the image.
void DrawText(Image& image, int x, int y, std::string_view text, Rgb8 color, int scale,
              const PixelRect& clip);

}  // namespace rigless::render
