#include "core/geometry/proxy.h"

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Tools/Decimater/DecimaterT.hh>
#include <OpenMesh/Tools/Decimater/ModNormalFlippingT.hh>
#include <OpenMesh/Tools/Decimater/ModQuadricT.hh>
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <span>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "core/geometry/triangle_grid.h"

namespace rigless {
namespace {

using OmMesh = OpenMesh::TriMesh_ArrayKernelT<>;

absl::Status ValidateInput(const Mesh& mesh, const ProxyOptions& options) {
  if (options.max_faces < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("ProxyOptions.max_faces is %d; it must be at least 1", options.max_faces));
  }
  if (options.min_faces_per_component < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("ProxyOptions.min_faces_per_component is %d; it must be at least 1",
                        options.min_faces_per_component));
  }
  if (!(options.max_normal_deviation_degrees > 0 && options.max_normal_deviation_degrees <= 180)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("ProxyOptions.max_normal_deviation_degrees is %g; allowed is (0, 180]",
                        options.max_normal_deviation_degrees));
  }
  if (mesh.num_faces() == 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "cannot build a proxy of a mesh with %d vertices and no faces", mesh.num_vertices()));
  }
  const int n = mesh.num_vertices();
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) {
      if (mesh.faces(f, c) < 0 || mesh.faces(f, c) >= n) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "cannot build a proxy: face %d refers to vertex %d, but the mesh has %d vertices", f,
            mesh.faces(f, c), n));
      }
    }
  }
  return absl::OkStatus();
}

// Would OpenMesh's add_face refuse (a, b, c)? Checked beforehand, with the same
// rules add_face applies first, so that refusals stay silent (add_face prints
// to stderr) and are counted. add_face's result is still checked afterwards.
bool CanAddFace(const OmMesh& om, const OmMesh::VertexHandle (&v)[3]) {
  if (v[0] == v[1] || v[1] == v[2] || v[2] == v[0]) return false;
  for (int c = 0; c < 3; ++c) {
    if (!om.is_isolated(v[c]) && !om.is_boundary(v[c])) return false;  // complex vertex
    const OmMesh::HalfedgeHandle h = om.find_halfedge(v[c], v[(c + 1) % 3]);
    if (h.is_valid() && !om.is_boundary(h)) return false;  // complex edge
  }
  return true;
}

struct DisjointSets {
  explicit DisjointSets(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int Find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void Union(int a, int b) {
    a = Find(a);
    b = Find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
  std::vector<int> parent;
};

// Budgets per component: the floor first, the rest of max_faces shared in
// proportion to the faces above the floor.
std::vector<int> Budgets(const std::vector<int>& faces, const ProxyOptions& options) {
  std::vector<int> budget(faces.size());
  int64_t floors = 0, above = 0;
  for (size_t p = 0; p < faces.size(); ++p) {
    budget[p] = std::min(faces[p], options.min_faces_per_component);
    floors += budget[p];
    above += faces[p] - budget[p];
  }
  const int64_t spare = options.max_faces - floors;
  if (spare <= 0 || above == 0) return budget;
  for (size_t p = 0; p < faces.size(); ++p) {
    budget[p] += static_cast<int>(spare * (faces[p] - budget[p]) / above);
  }
  return budget;
}

// Decimates the component made of `faces` to `budget` faces and appends the
// result to `out_mesh`. Returns, per appended vertex, the original vertex it is.
// `scratch` (one entry per original vertex, all -1) is returned all -1.
std::vector<int32_t> DecimateComponent(const Mesh& mesh, const std::vector<int32_t>& faces,
                                       int budget, const ProxyOptions& options, Mesh& out_mesh,
                                       std::vector<int32_t>& scratch, int& refused) {
  OmMesh om;
  OpenMesh::VPropHandleT<int32_t> original;
  om.add_property(original);
  om.request_vertex_status();
  om.request_edge_status();
  om.request_face_status();
  om.request_face_normals();
  // scratch: original vertex → local OpenMesh vertex (-1 = not added yet).
  std::vector<int32_t> added;
  for (int32_t f : faces) {
    OmMesh::VertexHandle v[3];
    for (int c = 0; c < 3; ++c) {
      const int32_t o = mesh.faces(f, c);
      if (scratch[o] < 0) {
        const OmMesh::VertexHandle vh = om.add_vertex(
            OmMesh::Point(mesh.vertices(o, 0), mesh.vertices(o, 1), mesh.vertices(o, 2)));
        om.property(original, vh) = o;
        scratch[o] = vh.idx();
        added.push_back(o);
      }
      v[c] = OmMesh::VertexHandle(scratch[o]);
    }
    // Accepted in the whole mesh, so accepted here too, but check anyway.
    if (!CanAddFace(om, v) || !om.add_face(v[0], v[1], v[2]).is_valid()) ++refused;
  }
  for (int32_t o : added) scratch[o] = -1;
  om.update_face_normals();

  OpenMesh::Decimater::DecimaterT<OmMesh> decimater(om);
  OpenMesh::Decimater::ModQuadricT<OmMesh>::Handle quadric;
  OpenMesh::Decimater::ModNormalFlippingT<OmMesh>::Handle flipping;
  decimater.add(quadric);
  decimater.module(quadric).unset_max_err();
  decimater.add(flipping);
  decimater.module(flipping).set_max_normal_deviation(options.max_normal_deviation_degrees);
  decimater.initialize();
  decimater.decimate_to_faces(0, static_cast<size_t>(budget));
  om.garbage_collection();

  const int v0 = out_mesh.num_vertices(), f0 = out_mesh.num_faces();
  out_mesh.vertices.conservativeResize(v0 + static_cast<int>(om.n_vertices()), 3);
  std::vector<int32_t> to_original(om.n_vertices());
  for (const OmMesh::VertexHandle vh : om.vertices()) {
    const OmMesh::Point& p = om.point(vh);
    out_mesh.vertices.row(v0 + vh.idx()) << p[0], p[1], p[2];
    to_original[vh.idx()] = om.property(original, vh);
  }
  out_mesh.faces.conservativeResize(f0 + static_cast<int>(om.n_faces()), 3);
  for (const OmMesh::FaceHandle fh : om.faces()) {
    int c = 0;
    for (const OmMesh::VertexHandle vh : om.fv_range(fh)) {
      out_mesh.faces(f0 + fh.idx(), c++) = v0 + vh.idx();
    }
  }
  return to_original;
}

// Exact mapping for original vertices that are corners of proxy faces
// first_face.. (whose vertices are first_vertex + i for original to_original[i]):
// the first such face using the vertex, weight 1 on that corner.
void MapCorners(const Faces& proxy_faces, int first_face, int first_vertex,
                const std::vector<int32_t>& to_original, Proxy& proxy, std::vector<char>& mapped) {
  for (int f = first_face; f < proxy_faces.rows(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int32_t o = to_original[proxy_faces(f, c) - first_vertex];
      if (mapped[o]) continue;
      mapped[o] = 1;
      proxy.triangle[o] = f;
      proxy.barycentric.row(o).setZero();
      proxy.barycentric(o, c) = 1;
    }
  }
}

void MapByNearest(const Mesh& mesh, int32_t o, const TriangleGrid& grid, Proxy& proxy) {
  const ClosestPoint hit = grid.Nearest(mesh.vertices.row(o).transpose());
  proxy.triangle[o] = hit.triangle;
  proxy.barycentric.row(o) = hit.barycentric.transpose();
}

}  // namespace

absl::StatusOr<Proxy> BuildProxy(const Mesh& mesh, const ProxyOptions& options) {
  if (absl::Status s = ValidateInput(mesh, options); !s.ok()) return s;
  const int n = mesh.num_vertices();
  Proxy proxy;
  proxy.triangle.assign(n, -1);
  proxy.barycentric.setZero(n, 3);
  std::vector<char> mapped(n, 0);

  if (mesh.num_faces() <= options.max_faces) {
    proxy.mesh = mesh;
    proxy.identity = true;
    std::vector<int32_t> to_original(n);
    std::iota(to_original.begin(), to_original.end(), 0);
    MapCorners(proxy.mesh.faces, 0, 0, to_original, proxy, mapped);
    proxy.source_vertex = to_original;
    DisjointSets sets(n);
    for (int f = 0; f < mesh.num_faces(); ++f) {
      sets.Union(mesh.faces(f, 0), mesh.faces(f, 1));
      sets.Union(mesh.faces(f, 1), mesh.faces(f, 2));
    }
    for (int v = 0; v < n; ++v) proxy.num_components += mapped[v] && sets.Find(v) == v;
    if (std::find(mapped.begin(), mapped.end(), 0) != mapped.end()) {
      const TriangleGrid grid(mesh.vertices, mesh.faces, {});
      for (int v = 0; v < n; ++v) {
        if (!mapped[v]) MapByNearest(mesh, v, grid, proxy);
      }
    }
    return proxy;
  }

  // Pass 1: which faces OpenMesh's halfedge structure accepts, in input order.
  std::vector<int32_t> accepted;
  accepted.reserve(mesh.num_faces());
  {
    OmMesh om;
    om.reserve(n, 3 * mesh.num_faces() / 2, mesh.num_faces());
    for (int v = 0; v < n; ++v) om.add_vertex(OmMesh::Point(0, 0, 0));
    for (int f = 0; f < mesh.num_faces(); ++f) {
      const OmMesh::VertexHandle v[3] = {OmMesh::VertexHandle(mesh.faces(f, 0)),
                                         OmMesh::VertexHandle(mesh.faces(f, 1)),
                                         OmMesh::VertexHandle(mesh.faces(f, 2))};
      if (CanAddFace(om, v) && om.add_face(v[0], v[1], v[2]).is_valid()) {
        accepted.push_back(f);
      } else {
        ++proxy.refused_faces;
      }
    }
  }
  if (accepted.empty()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "cannot build a proxy: none of the mesh's %d faces forms a valid halfedge mesh "
        "(all are degenerate or non-manifold)",
        mesh.num_faces()));
  }

  // Components of the accepted faces, numbered by their first face.
  DisjointSets sets(n);
  for (int32_t f : accepted) {
    sets.Union(mesh.faces(f, 0), mesh.faces(f, 1));
    sets.Union(mesh.faces(f, 1), mesh.faces(f, 2));
  }
  std::vector<int32_t> component_of_root(n, -1);
  std::vector<std::vector<int32_t>> component_faces;
  for (int32_t f : accepted) {
    const int root = sets.Find(mesh.faces(f, 0));
    if (component_of_root[root] < 0) {
      component_of_root[root] = static_cast<int32_t>(component_faces.size());
      component_faces.emplace_back();
    }
    component_faces[component_of_root[root]].push_back(f);
  }
  const int num_components = static_cast<int>(component_faces.size());
  proxy.num_components = num_components;
  std::vector<int> face_counts(num_components);
  for (int p = 0; p < num_components; ++p) face_counts[p] = component_faces[p].size();
  const std::vector<int> budgets = Budgets(face_counts, options);

  // Pass 2: each component decimated to its budget (or copied when within it).
  std::vector<int32_t> scratch(n, -1);
  std::vector<int> first_face(num_components + 1, 0);
  for (int p = 0; p < num_components; ++p) {
    first_face[p] = proxy.mesh.num_faces();
    if (face_counts[p] <= budgets[p]) {
      // Kept as is: original vertices, faces in input order, exact mapping.
      std::vector<int32_t> to_original;
      const int v0 = proxy.mesh.num_vertices(), f0 = proxy.mesh.num_faces();
      proxy.mesh.faces.conservativeResize(f0 + face_counts[p], 3);
      for (int k = 0; k < face_counts[p]; ++k) {
        for (int c = 0; c < 3; ++c) {
          const int32_t o = mesh.faces(component_faces[p][k], c);
          if (scratch[o] < 0) {
            scratch[o] = v0 + static_cast<int32_t>(to_original.size());
            to_original.push_back(o);
          }
          proxy.mesh.faces(f0 + k, c) = scratch[o];
        }
      }
      proxy.mesh.vertices.conservativeResize(v0 + static_cast<int>(to_original.size()), 3);
      for (size_t k = 0; k < to_original.size(); ++k) {
        proxy.mesh.vertices.row(v0 + k) = mesh.vertices.row(to_original[k]);
        scratch[to_original[k]] = -1;
      }
      MapCorners(proxy.mesh.faces, f0, v0, to_original, proxy, mapped);
      proxy.source_vertex.insert(proxy.source_vertex.end(), to_original.begin(), to_original.end());
    } else {
      const int v0 = proxy.mesh.num_vertices(), f0 = proxy.mesh.num_faces();
      const std::vector<int32_t> to_original = DecimateComponent(
          mesh, component_faces[p], budgets[p], options, proxy.mesh, scratch, proxy.refused_faces);
      MapCorners(proxy.mesh.faces, f0, v0, to_original, proxy, mapped);
      proxy.source_vertex.insert(proxy.source_vertex.end(), to_original.begin(), to_original.end());
    }
  }
  first_face[num_components] = proxy.mesh.num_faces();

  // Vertices collapsed away: nearest proxy triangle of their component.
  std::vector<int32_t> vertex_component(n, -1);
  for (int p = 0; p < num_components; ++p) {
    for (int32_t f : component_faces[p]) {
      for (int c = 0; c < 3; ++c) vertex_component[mesh.faces(f, c)] = p;
    }
  }
  std::vector<std::vector<int32_t>> pending(num_components);
  std::vector<int32_t> unattached;
  for (int v = 0; v < n; ++v) {
    if (mapped[v]) continue;
    if (vertex_component[v] >= 0) {
      pending[vertex_component[v]].push_back(v);
    } else {
      unattached.push_back(v);
    }
  }
  for (int p = 0; p < num_components; ++p) {
    if (pending[p].empty()) continue;
    std::vector<int32_t> triangles(first_face[p + 1] - first_face[p]);
    std::iota(triangles.begin(), triangles.end(), first_face[p]);
    const TriangleGrid grid(proxy.mesh.vertices, proxy.mesh.faces, triangles);
    for (int32_t v : pending[p]) MapByNearest(mesh, v, grid, proxy);
  }
  if (!unattached.empty()) {
    const TriangleGrid grid(proxy.mesh.vertices, proxy.mesh.faces, {});
    for (int32_t v : unattached) MapByNearest(mesh, v, grid, proxy);
  }
  return proxy;
}

Eigen::MatrixXf TransferToOriginal(const Proxy& proxy,
                                   const Eigen::Ref<const Eigen::MatrixXf>& proxy_values) {
  if (proxy_values.rows() != proxy.mesh.num_vertices()) {
    std::fprintf(stderr,
                 "TransferToOriginal: proxy_values has %ld rows, the proxy has %d vertices\n",
                 static_cast<long>(proxy_values.rows()), proxy.mesh.num_vertices());
    std::abort();
  }
  if (proxy.identity) return proxy_values;
  // Output column by column (MatrixXf is column-major): three gathers and a
  // blend per entry, with the mapping read once per column block.
  const int n = static_cast<int>(proxy.triangle.size());
  const Eigen::Index channels = proxy_values.cols();
  Eigen::MatrixXf out(n, channels);
  std::vector<int32_t> corners(3 * static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) corners[3 * i + c] = proxy.mesh.faces(proxy.triangle[i], c);
  }
  const float* bary = proxy.barycentric.data();  // row-major N×3
  for (Eigen::Index k = 0; k < channels; ++k) {
    const float* in = proxy_values.col(k).data();
    float* dst = out.col(k).data();
    for (int i = 0; i < n; ++i) {
      const int32_t* v = &corners[3 * i];
      const float* b = &bary[3 * i];
      dst[i] = b[0] * in[v[0]] + b[1] * in[v[1]] + b[2] * in[v[2]];
    }
  }
  return out;
}

}  // namespace rigless
