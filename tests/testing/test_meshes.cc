#include "tests/testing/test_meshes.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <random>
#include <utility>

namespace rigless::testing {

using Eigen::Vector3f;

Mesh Icosphere(int level, const Vector3f& centre, float radius) {
  const float t = (1 + std::sqrt(5.0f)) / 2;
  std::vector<Vector3f> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                             {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                             {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  std::vector<std::array<int, 3>> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                       {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                       {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                       {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (Vector3f& p : v) p.normalize();
  for (int l = 0; l < level; ++l) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto [it, inserted] = midpoint.try_emplace(key, static_cast<int>(v.size()));
      if (inserted) v.push_back((v[a] + v[b]).normalized());
      return it->second;
    };
    std::vector<std::array<int, 3>> next;
    next.reserve(4 * f.size());
    for (const auto& tri : f) {
      const int ab = mid(tri[0], tri[1]), bc = mid(tri[1], tri[2]), ca = mid(tri[2], tri[0]);
      next.push_back({tri[0], ab, ca});
      next.push_back({tri[1], bc, ab});
      next.push_back({tri[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    f = std::move(next);
  }
  Mesh m;
  m.vertices.resize(static_cast<Eigen::Index>(v.size()), 3);
  for (size_t i = 0; i < v.size(); ++i) m.vertices.row(i) = (centre + radius * v[i]).transpose();
  m.faces.resize(static_cast<Eigen::Index>(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i) m.faces.row(i) << f[i][0], f[i][1], f[i][2];
  return m;
}

Mesh Torus(int nu, int nv, float big_r, float small_r, const Vector3f& centre) {
  Mesh m;
  m.vertices.resize(nu * nv, 3);
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const float u = 6.2831853f * i / nu, w = 6.2831853f * j / nv;
      const float r = big_r + small_r * std::cos(w);
      m.vertices.row(i * nv + j) << centre.x() + r * std::cos(u),
          centre.y() + small_r * std::sin(w), centre.z() + r * std::sin(u);
    }
  }
  m.faces.resize(2 * nu * nv, 3);
  int f = 0;
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const int a = i * nv + j, b = ((i + 1) % nu) * nv + j, c = ((i + 1) % nu) * nv + (j + 1) % nv,
                d = i * nv + (j + 1) % nv;
      m.faces.row(f++) << a, c, b;
      m.faces.row(f++) << a, d, c;
    }
  }
  return m;
}

Mesh UprightTorus(int n) {
  const int nv = std::max(3, static_cast<int>(std::lround(std::sqrt(n / 2.0))));
  const int nu = std::max(3, static_cast<int>(std::lround(static_cast<double>(n) / nv)));
  Mesh m = Torus(nu, nv, 0.6f, 0.3f, Vector3f(0, 0.9f, 0));
  for (int i = 0; i < m.num_vertices(); ++i) {
    const float y = m.vertices(i, 1), z = m.vertices(i, 2);
    m.vertices(i, 1) = z + 0.9f;
    m.vertices(i, 2) = y - 0.9f;
  }
  return m;
}

Mesh Box(const Vector3f& lo, const Vector3f& hi) {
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

Mesh Octahedron() {
  Mesh m;
  m.vertices.resize(6, 3);
  m.vertices << 1, 0, 0,  //
      -1, 0, 0,           //
      0, 1, 0,            //
      0, -1, 0,           //
      0, 0, 1,            //
      0, 0, -1;
  m.faces.resize(8, 3);
  m.faces << 0, 2, 4,  //
      2, 1, 4,         //
      1, 3, 4,         //
      3, 0, 4,         //
      2, 0, 5,         //
      1, 2, 5,         //
      3, 1, 5,         //
      0, 3, 5;
  return m;
}

Mesh Triangle(const Vector3f& a, const Vector3f& b, const Vector3f& c) {
  Mesh m;
  m.vertices.resize(3, 3);
  m.vertices.row(0) = a.transpose();
  m.vertices.row(1) = b.transpose();
  m.vertices.row(2) = c.transpose();
  m.faces.resize(1, 3);
  m.faces << 0, 1, 2;
  return m;
}

Mesh Concat(const std::vector<Mesh>& parts) {
  Mesh m;
  int nv = 0, nf = 0;
  for (const Mesh& p : parts) nv += p.num_vertices(), nf += p.num_faces();
  m.vertices.resize(nv, 3);
  m.faces.resize(nf, 3);
  nv = nf = 0;
  for (const Mesh& p : parts) {
    m.vertices.middleRows(nv, p.num_vertices()) = p.vertices;
    m.faces.middleRows(nf, p.num_faces()) = (p.faces.array() + nv).matrix();
    nv += p.num_vertices();
    nf += p.num_faces();
  }
  return m;
}

Mesh Jittered(Mesh mesh, float amplitude, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> noise(-amplitude, amplitude);
  for (Eigen::Index i = 0; i < mesh.vertices.rows(); ++i) {
    for (int d = 0; d < 3; ++d) mesh.vertices(i, d) += noise(rng);
  }
  return mesh;
}

Mesh StickFigure(int level) {
  // (centre, radii) of each body part: an ellipsoid per part.
  struct Part {
    Vector3f centre, radii;
  };
  const std::vector<Part> parts = {
      {{0, 1.15f, 0}, {0.18f, 0.3f, 0.12f}},      // torso
      {{0, 1.62f, 0}, {0.12f, 0.14f, 0.12f}},     // head
      {{0.38f, 1.3f, 0}, {0.22f, 0.05f, 0.05f}},  // left arm (+X is the character's left)
      {{-0.38f, 1.3f, 0}, {0.22f, 0.05f, 0.05f}},
      {{0.1f, 0.45f, 0}, {0.06f, 0.42f, 0.06f}},  // left leg
      {{-0.1f, 0.45f, 0}, {0.06f, 0.42f, 0.06f}},
      {{0, 1.6f, 0.13f}, {0.03f, 0.03f, 0.03f}},  // nose, so that +Z is visibly the front
  };
  std::vector<Mesh> meshes;
  for (const Part& p : parts) {
    Mesh m = Icosphere(level, Vector3f::Zero(), 1);
    for (Eigen::Index i = 0; i < m.vertices.rows(); ++i) {
      m.vertices.row(i) =
          (p.centre + p.radii.cwiseProduct(m.vertices.row(i).transpose())).transpose();
    }
    meshes.push_back(std::move(m));
  }
  return Concat(meshes);
}

Vertices BendUpperHalf(const Mesh& mesh, float angle) {
  const Eigen::Matrix3f r = Eigen::AngleAxisf(angle, Eigen::Vector3f::UnitX()).toRotationMatrix();
  const float pivot = 0.5f * (mesh.vertices.col(1).minCoeff() + mesh.vertices.col(1).maxCoeff());
  Vertices v = mesh.vertices;
  for (Eigen::Index i = 0; i < v.rows(); ++i) {
    if (v(i, 1) > pivot) {
      const Eigen::Vector3f p = v.row(i).transpose() - Eigen::Vector3f(0, pivot, 0);
      v.row(i) = (r * p + Eigen::Vector3f(0, pivot, 0)).transpose();
    }
  }
  return v;
}

}  // namespace rigless::testing
