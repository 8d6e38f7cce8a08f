// A small CPU rasteriser for looking at meshes: orthographic views, z-buffer, flat shading.
//
// Conventions: meshes are +Y up and face +Z (docs/evaluation.md). A view maps world
// coordinates to view coordinates (x right, y up, z towards the viewer); the image has its
// origin at the top-left and y growing downwards.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "core/render/image.h"

namespace rigless::render {

enum class View {
  kFront,         // from +Z looking along -Z: the face of a character facing +Z
  kSide,          // from +X looking along -X: the character's left side, nose pointing left
  kThreeQuarter,  // from +X+Z, 45 degrees between front and side
  kBack,          // from -Z looking along +Z
  kTop,           // from +Y looking down, +Z (the character's front) at the bottom
};

// "front", "side", "three-quarter" (also "3q"), "back", "top". Errors: InvalidArgument naming
// the accepted names.
absl::StatusOr<View> ParseView(std::string_view name);
std::string_view ViewName(View view);

// Rows are the world-space right, up and towards-viewer axes of the view (a rotation).
Eigen::Matrix3f ViewRotation(View view);

// Axis-aligned bounds of a mesh in a view's (x, y) plane, in mesh units. Empty when the
// mesh has no finite vertices.
struct ViewBounds {
  Eigen::Vector2f min{0, 0};
  Eigen::Vector2f max{0, 0};
  bool empty = true;
};
ViewBounds ProjectedBounds(const Vertices& vertices, View view);

// An orthographic camera: view-space point `center` lands on the centre of the viewport,
// one mesh unit is `pixels_per_unit` pixels.
struct OrthoCamera {
  View view = View::kFront;
  Eigen::Vector2f center{0, 0};
  float pixels_per_unit = 1.0f;
};

// Largest pixels-per-unit at which `bounds` fits in a width×height area leaving `margin`
// (fraction of each dimension, per side, in [0, 0.5)) free. Degenerate extents count as 1e-6
// units so the result stays finite; empty bounds give +infinity (they fit at any scale).
float FitScale(const ViewBounds& bounds, int width, int height, float margin);

// Camera centred on `bounds` with the given scale.
OrthoCamera CenteredCamera(const ViewBounds& bounds, View view, float pixels_per_unit);

struct ShadingOptions {
  // Colour of faces when no per-vertex colours are given: light grey.
  Rgb8 color{200, 200, 200};
  // Fraction of the colour a face gets regardless of its orientation; the rest is Lambert.
  float ambient = 0.3f;
  // Direction towards the light in view coordinates (normalised internally): from the
  // viewer's upper left, so the silhouette's top-left faces are brightest.
  Eigen::Vector3f light{-0.35f, 0.5f, 0.8f};
};

// Draws `mesh` into the `viewport` of `image` with a z-buffer local to this call (what was in
// the viewport before is kept where the mesh does not cover it). Faces are lit on both sides
// (winding is not trusted). Face colour: `vertex_colors` (one per vertex, or empty for
// `shading.color`); a face takes the colour at least two of its corners share, else that of
// its first corner, so part boundaries stay crisp. Faces with non-finite corners are skipped.
// Errors: InvalidArgument when vertex_colors has the wrong size, a face index is out of range
// (the message names the face), or the viewport does not lie inside the image.
// Thread safety: distinct images (or disjoint viewports of one image) may be drawn
// concurrently.
absl::Status RenderMesh(const Mesh& mesh, std::span<const Rgb8> vertex_colors,
                        const OrthoCamera& camera, const ShadingOptions& shading,
                        const PixelRect& viewport, Image& image);

}  // namespace rigless::render
