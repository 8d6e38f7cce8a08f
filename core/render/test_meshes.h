// Small meshes with known geometry for the render tests (test-only, header-only).
#pragma once

#include <Eigen/Core>

#include "core/geometry/mesh.h"

namespace rigless::render::testing {

// Axis-aligned box from `lo` to `hi`: 8 vertices, 12 outward-facing (CCW) triangles.
// Vertex i has x = hi.x when bit 0 of i is set, y = hi.y for bit 1, z = hi.z for bit 2.
inline Mesh Box(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  Mesh m;
  m.vertices.resize(8, 3);
  for (int i = 0; i < 8; ++i) {
    m.vertices.row(i) << (i & 1 ? hi.x() : lo.x()), (i & 2 ? hi.y() : lo.y()),
        (i & 4 ? hi.z() : lo.z());
  }
  m.faces.resize(12, 3);
  m.faces << 0, 2, 1, 1, 2, 3,  // -Z
      4, 5, 6, 5, 7, 6,         // +Z
      0, 1, 4, 1, 5, 4,         // -Y
      2, 6, 3, 3, 6, 7,         // +Y
      0, 4, 2, 2, 4, 6,         // -X
      1, 3, 5, 3, 7, 5;         // +X
  return m;
}

// One triangle.
inline Mesh Triangle(const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector3f& c) {
  Mesh m;
  m.vertices.resize(3, 3);
  m.vertices.row(0) = a.transpose();
  m.vertices.row(1) = b.transpose();
  m.vertices.row(2) = c.transpose();
  m.faces.resize(1, 3);
  m.faces << 0, 1, 2;
  return m;
}

// `a` followed by `b` (b's face indices shifted past a's vertices).
inline Mesh Concat(const Mesh& a, const Mesh& b) {
  Mesh m;
  m.vertices.resize(a.num_vertices() + b.num_vertices(), 3);
  m.vertices << a.vertices, b.vertices;
  m.faces.resize(a.num_faces() + b.num_faces(), 3);
  m.faces << a.faces, (b.faces.array() + a.num_vertices()).matrix();
  return m;
}

}  // namespace rigless::render::testing
