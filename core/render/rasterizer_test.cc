#include "core/render/rasterizer.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <vector>

#include "tests/testing/test_meshes.h"

namespace rigless::render {
namespace {

using rigless::testing::Box;
using rigless::testing::Concat;
using rigless::testing::Triangle;

constexpr Rgb8 kBackground{0, 0, 0};
constexpr Rgb8 kRed{255, 0, 0};
constexpr Rgb8 kBlue{0, 0, 255};

// Full-brightness shading (ambient 1), so a pixel's colour is exactly its face colour.
ShadingOptions Unlit() {
  ShadingOptions s;
  s.ambient = 1.0f;
  return s;
}

int Covered(const Image& image) {
  int n = 0;
  for (int y = 0; y < image.height(); ++y) {
    for (int x = 0; x < image.width(); ++x) n += !(image.at(x, y) == kBackground);
  }
  return n;
}

TEST(RasterizerTest, TriangleCoversItsPixelsAndNothingElse) {
  // Right triangle with legs of 1 unit at 50 px/unit, right angle at the view centre.
  const Mesh tri = Triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
  Image image(100, 100, kBackground);
  ASSERT_TRUE(RenderMesh(tri, {}, OrthoCamera{View::kFront, {0, 0}, 50.0f}, Unlit(),
                         {0, 0, 100, 100}, image)
                  .ok());
  // +X is right and +Y is up: the triangle fills the lower-left part of the top-right quadrant.
  EXPECT_EQ(image.at(55, 45), ShadingOptions().color);
  EXPECT_EQ(image.at(95, 5), kBackground);   // beyond the hypotenuse
  EXPECT_EQ(image.at(45, 45), kBackground);  // left of the x = 0 leg
  EXPECT_EQ(image.at(55, 55), kBackground);  // below the y = 0 leg
  // Coverage matches the area (1250 px) up to about one pixel per edge pixel.
  EXPECT_NEAR(Covered(image), 1250, 60);
}

TEST(RasterizerTest, KeepsPixelsOutsideTheViewport) {
  const Mesh big = Box({-10, -10, -1}, {10, 10, 1});
  Image image(40, 40, kBackground);
  ASSERT_TRUE(RenderMesh(big, {}, OrthoCamera{View::kFront, {0, 0}, 10.0f}, Unlit(),
                         {10, 10, 20, 20}, image)
                  .ok());
  EXPECT_EQ(Covered(image), 400);
  EXPECT_EQ(image.at(9, 20), kBackground);
  EXPECT_EQ(image.at(30, 20), kBackground);
  EXPECT_EQ(image.at(10, 10), ShadingOptions().color);
}

TEST(RasterizerTest, NearFaceHidesFarFaceInEitherDrawOrder) {
  const Mesh near_quad = Box({-1, -1, 0.9f}, {1, 1, 1});
  const Mesh far_quad = Box({-2, -2, -1}, {2, 2, -0.9f});
  for (bool near_first : {true, false}) {
    const Mesh both = near_first ? Concat({near_quad, far_quad}) : Concat({far_quad, near_quad});
    std::vector<Rgb8> colors(both.num_vertices(), kBlue);
    const int near_offset = near_first ? 0 : far_quad.num_vertices();
    for (int i = 0; i < near_quad.num_vertices(); ++i) colors[near_offset + i] = kRed;
    Image image(64, 64, kBackground);
    ASSERT_TRUE(RenderMesh(both, colors, OrthoCamera{View::kFront, {0, 0}, 10.0f}, Unlit(),
                           {0, 0, 64, 64}, image)
                    .ok());
    EXPECT_EQ(image.at(32, 32), kRed) << "near_first=" << near_first;
    EXPECT_EQ(image.at(32 + 15, 32), kBlue) << "far quad shows around the near one";
    // Seen from the back the far quad is the near one.
    Image back(64, 64, kBackground);
    ASSERT_TRUE(RenderMesh(both, colors, OrthoCamera{View::kBack, {0, 0}, 10.0f}, Unlit(),
                           {0, 0, 64, 64}, back)
                    .ok());
    EXPECT_EQ(back.at(32, 32), kBlue);
  }
}

// A grey body with a red nose on its +Z (front) side and a blue hat on top.
struct Figure {
  Mesh mesh;
  std::vector<Rgb8> colors;
};
Figure MakeFigure() {
  const Mesh body = Box({-1, -2, -0.5f}, {1, 2, 0.5f});
  const Mesh nose = Box({-0.2f, 0.8f, 0.5f}, {0.2f, 1.2f, 1.5f});
  const Mesh hat = Box({-0.5f, 2.0f, -0.3f}, {0.5f, 2.5f, 0.3f});
  Figure f{Concat({body, nose, hat}), {}};
  f.colors.assign(8, Rgb8{128, 128, 128});
  f.colors.insert(f.colors.end(), 8, kRed);
  f.colors.insert(f.colors.end(), 8, kBlue);
  return f;
}

// Renders the figure centred in a 100×100 image at 20 px/unit.
Image RenderFigure(View view) {
  const Figure f = MakeFigure();
  Image image(100, 100, kBackground);
  const absl::Status status = RenderMesh(f.mesh, f.colors, OrthoCamera{view, {0, 0}, 20.0f},
                                         Unlit(), {0, 0, 100, 100}, image);
  EXPECT_TRUE(status.ok()) << status;
  return image;
}

TEST(RasterizerTest, FrontViewShowsTheFaceUpright) {
  const Image img = RenderFigure(View::kFront);
  EXPECT_EQ(img.at(50, 50 - 20), kRed);   // nose at y = +1: above the centre
  EXPECT_EQ(img.at(50, 50 - 45), kBlue);  // hat on top
  EXPECT_EQ(img.at(50, 50 + 20), (Rgb8{128, 128, 128}));
}

TEST(RasterizerTest, SideViewFromPlusXShowsTheNosePointingLeft) {
  const Image img = RenderFigure(View::kSide);
  // The body is 1 unit deep (20 px) in this view against 2 units (40 px) wide in front.
  EXPECT_EQ(img.at(50 + 15, 50), kBackground);
  EXPECT_EQ(img.at(50 - 20, 50 - 20), kRed);  // nose at z = +1 -> image left
  EXPECT_EQ(img.at(50 + 20, 50 - 20), kBackground);
  const Image front = RenderFigure(View::kFront);
  EXPECT_EQ(front.at(50 + 15, 50), (Rgb8{128, 128, 128}));
  EXPECT_GT(Covered(front), Covered(img));
}

TEST(RasterizerTest, BackAndTopViews) {
  const Image back = RenderFigure(View::kBack);
  EXPECT_EQ(back.at(50, 50 - 20), (Rgb8{128, 128, 128}));  // the body hides the nose
  const Image top = RenderFigure(View::kTop);
  EXPECT_EQ(top.at(50, 50), kBlue);      // the hat is the highest part
  EXPECT_EQ(top.at(50, 50 + 20), kRed);  // the front (+Z) is at the bottom
  EXPECT_EQ(top.at(50, 50 - 20), kBackground);
}

TEST(RasterizerTest, ThreeQuarterViewSitsBetweenFrontAndSide) {
  const Image q = RenderFigure(View::kThreeQuarter);
  // The nose (z = +1) is rotated towards the image left, less than in the side view.
  EXPECT_EQ(q.at(50 - 14, 50 - 20), kRed);
  EXPECT_EQ(q.at(50 + 14, 50 - 20), (Rgb8{128, 128, 128}));
}

TEST(RasterizerTest, FacesTowardsTheLightAreBrighter) {
  // Two triangles tilted 45 degrees about Y: the right one turns its normal (-1, 0, 1) towards
  // the default light (upper left), the left one (normal (1, 0, 1)) away from it.
  const Mesh away = Triangle({-2, -1, 0}, {-1, -1, -1}, {-2, 1, 0});
  const Mesh to_light = Triangle({1, -1, -1}, {2, -1, 0}, {1, 1, -1});
  Image image(100, 100, kBackground);
  ASSERT_TRUE(RenderMesh(Concat({to_light, away}), {}, OrthoCamera{View::kFront, {0, 0}, 20.0f},
                         ShadingOptions(), {0, 0, 100, 100}, image)
                  .ok());
  const Rgb8 lit = image.at(50 + 25, 50), dim = image.at(50 - 35, 50);
  ASSERT_FALSE(lit == kBackground);
  ASSERT_FALSE(dim == kBackground);
  EXPECT_GT(lit.r, dim.r + 40);
}

TEST(RasterizerTest, SkipsNonFiniteFacesAndDrawsTheRest) {
  Mesh m = Concat(
      {Triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}),
       Triangle({std::numeric_limits<float>::quiet_NaN(), 0, 0}, {1e30f, 0, 0}, {0, -1e30f, 0})});
  Image image(100, 100, kBackground);
  ASSERT_TRUE(
      RenderMesh(m, {}, OrthoCamera{View::kFront, {0, 0}, 50.0f}, Unlit(), {0, 0, 100, 100}, image)
          .ok());
  EXPECT_NEAR(Covered(image), 1250, 60);
  const ViewBounds b = ProjectedBounds(m.vertices, View::kFront);
  EXPECT_FALSE(b.empty);
  EXPECT_FLOAT_EQ(b.max.x(), 1e30f);
}

TEST(RasterizerTest, ReportsBadInputs) {
  const Mesh tri = Triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
  Image image(10, 10);
  const OrthoCamera cam;
  std::vector<Rgb8> two(2);
  absl::Status s = RenderMesh(tri, two, cam, {}, {0, 0, 10, 10}, image);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("2 vertex colours"), std::string::npos) << s;

  Mesh bad = tri;
  bad.faces(0, 2) = 3;
  s = RenderMesh(bad, {}, cam, {}, {0, 0, 10, 10}, image);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("face 0"), std::string::npos) << s;

  s = RenderMesh(tri, {}, cam, {}, {5, 5, 10, 10}, image);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
}

TEST(RasterizerTest, FitScaleFitsTheTighterDimension) {
  ViewBounds b{{-1, -2}, {1, 2}, false};
  EXPECT_FLOAT_EQ(FitScale(b, 100, 400, 0), 50);  // width-bound
  EXPECT_FLOAT_EQ(FitScale(b, 400, 100, 0), 25);  // height-bound
  EXPECT_FLOAT_EQ(FitScale(b, 100, 400, 0.1f), 40);
  EXPECT_TRUE(std::isinf(FitScale(ViewBounds{}, 100, 100, 0)));
  const OrthoCamera cam = CenteredCamera({{2, 4}, {4, 8}, false}, View::kSide, 3);
  EXPECT_EQ(cam.center, Eigen::Vector2f(3, 6));
}

TEST(RasterizerTest, ViewNamesRoundTrip) {
  for (View v : {View::kFront, View::kSide, View::kThreeQuarter, View::kBack, View::kTop}) {
    absl::StatusOr<View> parsed = ParseView(ViewName(v));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, v);
    EXPECT_TRUE(ViewRotation(v).isUnitary(1e-6f));
    EXPECT_NEAR(ViewRotation(v).determinant(), 1.0f, 1e-6f) << ViewName(v);
  }
  EXPECT_EQ(*ParseView("3q"), View::kThreeQuarter);
  EXPECT_EQ(ParseView("left").status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rigless::render
