#include "core/render/image.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <system_error>

#include "absl/strings/str_cat.h"
// Debian's libstb ships the compiled implementation: only declarations are included here.
#include "stb_easy_font.h"
#include "stb_image_write.h"

namespace rigless::render {
namespace {

// stb_easy_font indexes a table by (char - 32) without checks: keep it to printable ASCII.
std::string Printable(std::string_view text) {
  std::string out(text);
  for (char& c : out) {
    if (c < 32 || c > 126) c = '?';
  }
  return out;
}

}  // namespace

Image::Image(int width, int height, Rgb8 fill)
    : width_(std::max(width, 0)), height_(std::max(height, 0)) {
  pixels_.resize(static_cast<size_t>(width_) * height_ * 3);
  for (size_t i = 0; i < pixels_.size(); i += 3) {
    pixels_[i] = fill.r;
    pixels_[i + 1] = fill.g;
    pixels_[i + 2] = fill.b;
  }
}

void Image::FillRect(const PixelRect& rect, Rgb8 color) {
  const int x0 = std::max(rect.x, 0), x1 = std::min(rect.x + rect.width, width_);
  const int y0 = std::max(rect.y, 0), y1 = std::min(rect.y + rect.height, height_);
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) set(x, y, color);
  }
}

absl::StatusOr<std::string> EncodePng(const Image& image) {
  if (image.width() == 0 || image.height() == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot encode an empty image (", image.width(), "x", image.height(), ")"));
  }
  std::string bytes;
  auto append = [](void* context, void* data, int size) {
    static_cast<std::string*>(context)->append(static_cast<const char*>(data), size);
  };
  if (stbi_write_png_to_func(append, &bytes, image.width(), image.height(), 3, image.data(),
                             image.width() * 3) == 0) {
    return absl::InternalError(
        absl::StrCat("PNG encoder failed for a ", image.width(), "x", image.height(), " image"));
  }
  return bytes;
}

absl::Status WritePng(const Image& image, const std::filesystem::path& path) {
  const std::filesystem::path parent = path.parent_path();
  std::error_code ec;
  if (!parent.empty() && !std::filesystem::is_directory(parent, ec)) {
    return absl::NotFoundError(absl::StrCat("cannot write ", path.string(), ": folder ",
                                            parent.string(), " does not exist"));
  }
  absl::StatusOr<std::string> png = EncodePng(image);
  if (!png.ok()) return png.status();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    const int err = errno;
    const std::string why =
        absl::StrCat("cannot open ", path.string(), " for writing: ", std::strerror(err));
    return err == EACCES ? absl::PermissionDeniedError(why) : absl::UnavailableError(why);
  }
  out.write(png->data(), static_cast<std::streamsize>(png->size()));
  out.close();
  if (!out) {
    return absl::UnavailableError(
        absl::StrCat("failed writing ", png->size(), " bytes to ", path.string(), " (disk full?)"));
  }
  return absl::OkStatus();
}

int TextWidth(std::string_view text, int scale) {
  std::string s = Printable(text);
  return stb_easy_font_width(s.data()) * scale;
}

// stb_easy_font draws glyphs in rows 0..7 with descenders to row 9; 10 rows is one line.
int TextHeight(int scale) { return 10 * scale; }

std::string FitText(std::string_view text, int scale, int max_width) {
  if (TextWidth(text, scale) <= max_width) return std::string(text);
  std::string cut(text);
  while (!cut.empty() && TextWidth(cut + "..", scale) > max_width) cut.pop_back();
  return cut.empty() ? std::string() : cut + "..";
}

void DrawText(Image& image, int x, int y, std::string_view text, Rgb8 color, int scale,
              const PixelRect& clip) {
  std::string s = Printable(text);
  // About 270 bytes per character (stb_easy_font's figure); 16 bytes per vertex, 4 per quad.
  std::vector<char> buffer(s.size() * 400 + 64);
  const int quads =
      stb_easy_font_print(0, 0, s.data(), nullptr, buffer.data(), static_cast<int>(buffer.size()));
  const PixelRect bounds{std::max(clip.x, 0), std::max(clip.y, 0),
                         std::min(clip.x + clip.width, image.width()) - std::max(clip.x, 0),
                         std::min(clip.y + clip.height, image.height()) - std::max(clip.y, 0)};
  for (int q = 0; q < quads; ++q) {
    float qx0 = 1e30f, qy0 = 1e30f, qx1 = -1e30f, qy1 = -1e30f;
    for (int v = 0; v < 4; ++v) {
      float px, py;
      std::memcpy(&px, buffer.data() + (q * 4 + v) * 16, sizeof(float));
      std::memcpy(&py, buffer.data() + (q * 4 + v) * 16 + 4, sizeof(float));
      qx0 = std::min(qx0, px), qx1 = std::max(qx1, px);
      qy0 = std::min(qy0, py), qy1 = std::max(qy1, py);
    }
    PixelRect r{x + static_cast<int>(qx0) * scale, y + static_cast<int>(qy0) * scale,
                static_cast<int>(qx1 - qx0) * scale, static_cast<int>(qy1 - qy0) * scale};
    const int rx0 = std::max(r.x, bounds.x), ry0 = std::max(r.y, bounds.y);
    const int rx1 = std::min(r.x + r.width, bounds.x + bounds.width);
    const int ry1 = std::min(r.y + r.height, bounds.y + bounds.height);
    image.FillRect({rx0, ry0, rx1 - rx0, ry1 - ry0}, color);
  }
}

}  // namespace rigless::render
