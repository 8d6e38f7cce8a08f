#include "core/render/image.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "stb_image.h"

namespace rigless::render {
namespace {

std::filesystem::path TempDir() {
  const char* dir = std::getenv("TEST_TMPDIR");
  return dir ? std::filesystem::path(dir) : std::filesystem::temp_directory_path();
}

TEST(ImageTest, PngRoundTripsSizeAndPixels) {
  Image image(37, 21, Rgb8{10, 20, 30});
  image.set(0, 0, {255, 0, 0});
  image.set(36, 20, {0, 255, 0});
  image.FillRect({30, -5, 100, 3}, {1, 2, 3});  // clipped to rows 0..-2: nothing
  image.FillRect({5, 5, 2, 2}, {200, 100, 50});
  const std::filesystem::path path =
      TempDir() / ("rigless_image_test_" + std::to_string(::getpid()) + ".png");
  ASSERT_TRUE(WritePng(image, path).ok());

  int w = 0, h = 0, channels = 0;
  unsigned char* pixels = stbi_load(path.c_str(), &w, &h, &channels, 3);
  ASSERT_NE(pixels, nullptr) << stbi_failure_reason();
  EXPECT_EQ(w, 37);
  EXPECT_EQ(h, 21);
  EXPECT_EQ(channels, 3);
  auto at = [&](int x, int y) {
    const unsigned char* p = pixels + 3 * (y * w + x);
    return Rgb8{p[0], p[1], p[2]};
  };
  EXPECT_EQ(at(0, 0), (Rgb8{255, 0, 0}));
  EXPECT_EQ(at(36, 20), (Rgb8{0, 255, 0}));
  EXPECT_EQ(at(6, 6), (Rgb8{200, 100, 50}));
  EXPECT_EQ(at(10, 10), (Rgb8{10, 20, 30}));
  EXPECT_EQ(at(31, 0), (Rgb8{10, 20, 30}));
  stbi_image_free(pixels);
  std::filesystem::remove(path);
}

TEST(ImageTest, EncodePngMatchesPngSignature) {
  absl::StatusOr<std::string> png = EncodePng(Image(4, 4));
  ASSERT_TRUE(png.ok());
  EXPECT_EQ(png->substr(1, 3), "PNG");
  EXPECT_EQ(EncodePng(Image()).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(ImageTest, WritePngNamesAMissingFolder) {
  const absl::Status s = WritePng(Image(4, 4), "/nonexistent-rigless-dir/x.png");
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(s.message().find("/nonexistent-rigless-dir"), std::string::npos) << s;
}

int CountColor(const Image& image, Rgb8 c) {
  int n = 0;
  for (int y = 0; y < image.height(); ++y) {
    for (int x = 0; x < image.width(); ++x) n += image.at(x, y) == c;
  }
  return n;
}

TEST(ImageTest, TextIsDrawnInsideItsBoxAndClipped) {
  const Rgb8 ink{255, 255, 255};
  Image image(200, 40);
  DrawText(image, 10, 10, "Ag 12", ink, 2, {0, 0, 200, 40});
  const int drawn = CountColor(image, ink);
  EXPECT_GT(drawn, 50);
  const int width = TextWidth("Ag 12", 2);
  for (int y = 0; y < image.height(); ++y) {
    for (int x = 0; x < image.width(); ++x) {
      if (image.at(x, y) == ink) {
        EXPECT_GE(x, 10);
        EXPECT_LT(x, 10 + width);
        EXPECT_GE(y, 10);
        EXPECT_LT(y, 10 + TextHeight(2));
      }
    }
  }
  Image clipped(200, 40);
  DrawText(clipped, 10, 10, "Ag 12", ink, 2, {0, 0, 20, 40});
  EXPECT_GT(CountColor(clipped, ink), 0);
  EXPECT_LT(CountColor(clipped, ink), drawn);
  // Non-ASCII bytes must not read outside the font tables.
  DrawText(clipped, 0, 0, "\x01\xff\n", ink, 1, {0, 0, 200, 40});
}

TEST(ImageTest, FitTextCutsLongLabels) {
  EXPECT_EQ(FitText("short", 1, 1000), "short");
  const std::string cut = FitText("a rather long label for a tile", 2, 100);
  EXPECT_LE(TextWidth(cut, 2), 100);
  EXPECT_EQ(cut.substr(cut.size() - 2), "..");
}

}  // namespace
}  // namespace rigless::render
