#include "core/render/rasterizer.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "absl/strings/str_cat.h"

namespace rigless::render {
namespace {

struct ViewEntry {
  View view;
  std::string_view name;
};
constexpr ViewEntry kViews[] = {{View::kFront, "front"},
                                {View::kSide, "side"},
                                {View::kThreeQuarter, "three-quarter"},
                                {View::kBack, "back"},
                                {View::kTop, "top"}};

// Edge function: twice the signed area of (a, b, p); positive when p is left of a->b in a
// y-up frame.
inline float Edge(float ax, float ay, float bx, float by, float px, float py) {
  return (bx - ax) * (py - ay) - (by - ay) * (px - ax);
}

}  // namespace

absl::StatusOr<View> ParseView(std::string_view name) {
  if (name == "3q") return View::kThreeQuarter;
  for (const ViewEntry& e : kViews) {
    if (e.name == name) return e.view;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown view '", std::string(name),
                   "'; expected one of front, side, three-quarter (3q), back, top"));
}

std::string_view ViewName(View view) {
  for (const ViewEntry& e : kViews) {
    if (e.view == view) return e.name;
  }
  return "unknown";
}

Eigen::Matrix3f ViewRotation(View view) {
  const float h = std::sqrt(0.5f);
  Eigen::Matrix3f r;
  switch (view) {
    case View::kFront:
      r << 1, 0, 0, 0, 1, 0, 0, 0, 1;
      break;
    case View::kSide:
      r << 0, 0, -1, 0, 1, 0, 1, 0, 0;
      break;
    case View::kThreeQuarter:
      r << h, 0, -h, 0, 1, 0, h, 0, h;
      break;
    case View::kBack:
      r << -1, 0, 0, 0, 1, 0, 0, 0, -1;
      break;
    case View::kTop:
      r << 1, 0, 0, 0, 0, -1, 0, 1, 0;
      break;
  }
  return r;
}

ViewBounds ProjectedBounds(const Vertices& vertices, View view) {
  const Eigen::Matrix3f r = ViewRotation(view);
  ViewBounds b;
  b.min.setConstant(std::numeric_limits<float>::infinity());
  b.max.setConstant(-std::numeric_limits<float>::infinity());
  for (Eigen::Index i = 0; i < vertices.rows(); ++i) {
    const Eigen::Vector3f p = r * vertices.row(i).transpose();
    if (!p.allFinite()) continue;
    b.min = b.min.cwiseMin(p.head<2>());
    b.max = b.max.cwiseMax(p.head<2>());
    b.empty = false;
  }
  if (b.empty) b.min.setZero(), b.max.setZero();
  return b;
}

float FitScale(const ViewBounds& bounds, int width, int height, float margin) {
  if (bounds.empty) return std::numeric_limits<float>::infinity();
  const float m = std::clamp(margin, 0.0f, 0.49f);
  const Eigen::Vector2f extent = (bounds.max - bounds.min).cwiseMax(1e-6f);
  return std::min(width * (1 - 2 * m) / extent.x(), height * (1 - 2 * m) / extent.y());
}

OrthoCamera CenteredCamera(const ViewBounds& bounds, View view, float pixels_per_unit) {
  return OrthoCamera{view, 0.5f * (bounds.min + bounds.max), pixels_per_unit};
}

absl::Status RenderMesh(const Mesh& mesh, std::span<const Rgb8> vertex_colors,
                        const OrthoCamera& camera, const ShadingOptions& shading,
                        const PixelRect& viewport, Image& image) {
  const int n = mesh.num_vertices();
  if (!vertex_colors.empty() && static_cast<int>(vertex_colors.size()) != n) {
    return absl::InvalidArgumentError(absl::StrCat("got ", vertex_colors.size(),
                                                   " vertex colours for a mesh with ", n,
                                                   " vertices (need one per vertex or none)"));
  }
  if (viewport.x < 0 || viewport.y < 0 || viewport.width < 0 || viewport.height < 0 ||
      viewport.x + viewport.width > image.width() ||
      viewport.y + viewport.height > image.height()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "viewport (x ", viewport.x, ", y ", viewport.y, ", ", viewport.width, "x", viewport.height,
        ") does not lie inside the ", image.width(), "x", image.height(), " image"));
  }
  const int w = viewport.width, h = viewport.height;
  if (w == 0 || h == 0) return absl::OkStatus();

  // Project every vertex once: view space for normals and depth, pixels for coverage.
  const Eigen::Matrix3f rot = ViewRotation(camera.view);
  Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> view_pos =
      mesh.vertices * rot.transpose();
  const float s = camera.pixels_per_unit;
  const float cx = 0.5f * w - camera.center.x() * s;
  const float cy = 0.5f * h + camera.center.y() * s;
  // Viewport pixel coordinates, y down; pixel (px, py) has its centre at (px + 0.5, py + 0.5).
  std::vector<float> sx(n), sy(n);
  for (int i = 0; i < n; ++i) {
    sx[i] = cx + view_pos(i, 0) * s;
    sy[i] = cy - view_pos(i, 1) * s;
  }

  const Eigen::Vector3f light = shading.light.normalized();
  const float ambient = std::clamp(shading.ambient, 0.0f, 1.0f);
  std::vector<float> depth(static_cast<size_t>(w) * h, -std::numeric_limits<float>::infinity());

  for (int f = 0; f < mesh.num_faces(); ++f) {
    const int a = mesh.faces(f, 0), b = mesh.faces(f, 1), c = mesh.faces(f, 2);
    if (a < 0 || b < 0 || c < 0 || a >= n || b >= n || c >= n) {
      return absl::InvalidArgumentError(absl::StrCat("face ", f, " (", a, ", ", b, ", ", c,
                                                     ") indexes outside the ", n, " vertices"));
    }
    const float x0 = sx[a], y0 = sy[a], x1 = sx[b], y1 = sy[b], x2 = sx[c], y2 = sy[c];
    if (!std::isfinite(x0 + y0 + x1 + y1 + x2 + y2)) continue;
    // Pixel rows/columns whose centres can be inside the triangle, clipped to the viewport
    // (clamped as floats first so far-away vertices cannot overflow the int conversion).
    auto first = [](float lo, int size) {
      return static_cast<int>(std::ceil(std::clamp(lo - 0.5f, -1.0f, float(size))));
    };
    auto last = [](float hi, int size) {
      return static_cast<int>(std::floor(std::clamp(hi - 0.5f, -1.0f, float(size))));
    };
    const int px0 = std::max(0, first(std::min({x0, x1, x2}), w));
    const int px1 = std::min(w - 1, last(std::max({x0, x1, x2}), w));
    const int py0 = std::max(0, first(std::min({y0, y1, y2}), h));
    const int py1 = std::min(h - 1, last(std::max({y0, y1, y2}), h));
    if (px0 > px1 || py0 > py1) continue;
    const float area = Edge(x0, y0, x1, y1, x2, y2);
    if (area == 0) continue;
    const float inv_area = 1.0f / area;

    const Eigen::Vector3f pa = view_pos.row(a), pb = view_pos.row(b), pc = view_pos.row(c);
    Eigen::Vector3f normal = (pb - pa).cross(pc - pa);
    const float len = normal.norm();
    normal = len > 0 ? Eigen::Vector3f(normal / len) : Eigen::Vector3f::UnitZ();
    if (normal.z() < 0) normal = -normal;  // two-sided: light the side that faces the viewer
    const float intensity = ambient + (1 - ambient) * std::max(0.0f, normal.dot(light));
    Rgb8 base = shading.color;
    if (!vertex_colors.empty()) {
      const Rgb8 ca = vertex_colors[a], cb = vertex_colors[b], cc = vertex_colors[c];
      base = (cb == cc && !(ca == cb)) ? cb : ca;
    }
    const Rgb8 color{static_cast<uint8_t>(std::lround(base.r * intensity)),
                     static_cast<uint8_t>(std::lround(base.g * intensity)),
                     static_cast<uint8_t>(std::lround(base.b * intensity))};

    const float za = pa.z(), zb = pb.z(), zc = pc.z();
    for (int py = py0; py <= py1; ++py) {
      const float qy = py + 0.5f;
      float* depth_row = &depth[static_cast<size_t>(py) * w];
      for (int px = px0; px <= px1; ++px) {
        const float qx = px + 0.5f;
        // Barycentric weights; all share the sign of `area` inside the triangle.
        const float w0 = Edge(x1, y1, x2, y2, qx, qy) * inv_area;
        const float w1 = Edge(x2, y2, x0, y0, qx, qy) * inv_area;
        const float w2 = 1.0f - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        const float z = w0 * za + w1 * zb + w2 * zc;
        if (z <= depth_row[px]) continue;
        depth_row[px] = z;
        image.set(viewport.x + px, viewport.y + py, color);
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace rigless::render
