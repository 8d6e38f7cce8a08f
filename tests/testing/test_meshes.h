// Procedural meshes for tests (one implementation, shared by every test).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/geometry/mesh.h"

namespace rigless::testing {

// An icosahedron subdivided `level` times (20·4^level faces, closed, manifold).
Mesh Icosphere(int level, const Eigen::Vector3f& centre, float radius);
// A torus around +Y with nu×nv vertices (2·nu·nv faces, closed, manifold).
Mesh Torus(int nu, int nv, float big_r, float small_r, const Eigen::Vector3f& centre);
// A torus of about n vertices standing upright (its ring in the XY plane, so Y is its
// height, ≈ 1.8, feet at y = 0): a benchmark target of any size.
Mesh UprightTorus(int n);
// An axis-aligned box from `lo` to `hi`: 8 vertices, 12 outward-facing (CCW
// seen from outside) triangles. Vertex i has x = hi.x when bit 0 of i is set,
// y = hi.y for bit 1, z = hi.z for bit 2.
Mesh Box(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi);
// The regular octahedron with its 6 vertices on the axes at distance 1
// (+X, -X, +Y, -Y, +Z, -Z in that order) and 8 outward-facing triangles.
Mesh Octahedron();
// The single triangle a, b, c.
Mesh Triangle(const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector3f& c);
// The parts as one multi-component mesh, in order (face indices offset).
Mesh Concat(const std::vector<Mesh>& parts);
// `mesh` with every coordinate moved by independent uniform noise in
// [-amplitude, amplitude], deterministic in `seed`: for tests that need
// positions without exact repeats (regular grids hit special cases).
Mesh Jittered(Mesh mesh, float amplitude, uint32_t seed);
// A stylised upright figure facing +Z (torso, head, arms, legs as separate
// icospheres stretched along their bones): many components, height ≈ 1.8, for
// tests that need something character-like without the shared assets.
Mesh StickFigure(int level = 2);

// A posed frame of `mesh`: the vertices above mid-height rotated by `angle` radians about
// the X axis through mid-height (a bend at the waist), the rest unchanged.
Vertices BendUpperHalf(const Mesh& mesh, float angle);

}  // namespace rigless::testing
