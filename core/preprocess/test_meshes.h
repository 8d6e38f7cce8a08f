// Small meshes for the preprocessing tests (test-only, header-only).
#pragma once

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "core/geometry/mesh.h"

namespace rigless::preprocess_testing {

// Regular octahedron, vertices on the axes at distance 1, outward CCW faces.
inline Mesh Octahedron() {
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

// Minimal reader for the dev set's OBJ subset (`v x y z`, `f a b c`,
// 1-based), so these tests do not depend on core/io.
inline bool ReadSimpleObj(const std::string& path, Mesh* mesh) {
  std::ifstream in(path);
  if (!in) return false;
  std::vector<float> v;
  std::vector<int32_t> f;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    std::string tag;
    s >> tag;
    if (tag == "v") {
      float x, y, z;
      s >> x >> y >> z;
      v.insert(v.end(), {x, y, z});
    } else if (tag == "f") {
      int a, b, c;
      s >> a >> b >> c;
      f.insert(f.end(), {a - 1, b - 1, c - 1});
    }
  }
  mesh->vertices = Eigen::Map<const Vertices>(v.data(), v.size() / 3, 3);
  mesh->faces = Eigen::Map<const Faces>(f.data(), f.size() / 3, 3);
  return true;
}

}  // namespace rigless::preprocess_testing
