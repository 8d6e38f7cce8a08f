#include "core/preprocess/proxy.h"

#include <meshoptimizer.h>

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Tools/Decimater/DecimaterT.hh>
#include <OpenMesh/Tools/Decimater/ModNormalFlippingT.hh>
#include <OpenMesh/Tools/Decimater/ModQuadricT.hh>
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <mutex>
#include <numeric>
#include <span>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "core/geometry/triangle_grid.h"

namespace rigless {
namespace {

using OmMesh = OpenMesh::TriMesh_ArrayKernelT<>;

// A component with more than kCoarseFactor times its budget of faces is first
// brought down to that many by meshopt_simplify, whose cost is about linear in
// the faces it is given; OpenMesh's decimater, whose proxies the shipped model
// was trained on, then finishes from there. docs/proxy.md has the evaluation:
// meshopt_simplify alone raised the edge error by 2.7 %; with 3 no group's
// MVE or edge error is worse than with OpenMesh alone by more than 0.4 % (with
// 2, by up to 2 %), for ~10 % more proxy time than 2 at 100k vertices.
constexpr size_t kCoarseFactor = 3;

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

// Connected components of a set of faces, numbered by their first face, with
// the faces of each in input order: component p owns faces[start[p]..start[p+1])
// (one array for all of them, so that a mesh of many small parts costs no more
// than one part of the same size).
struct Components {
  std::vector<int32_t> start;
  std::vector<int32_t> faces;
  std::vector<int32_t> of_vertex;  // per original vertex; -1 = used by none of the faces
  int size() const { return static_cast<int>(start.size()) - 1; }
  std::span<const int32_t> FacesOf(int p) const {
    return {faces.data() + start[p], static_cast<size_t>(start[p + 1] - start[p])};
  }
};

Components FindComponents(const Mesh& mesh, const std::vector<int32_t>& faces) {
  const int n = mesh.num_vertices();
  DisjointSets sets(n);
  for (int32_t f : faces) {
    sets.Union(mesh.faces(f, 0), mesh.faces(f, 1));
    sets.Union(mesh.faces(f, 1), mesh.faces(f, 2));
  }
  Components out;
  std::vector<int32_t> component_of_root(n, -1);
  std::vector<int32_t> face_component(faces.size());
  std::vector<int32_t> count;
  for (size_t k = 0; k < faces.size(); ++k) {
    const int root = sets.Find(mesh.faces(faces[k], 0));
    if (component_of_root[root] < 0) {
      component_of_root[root] = static_cast<int32_t>(count.size());
      count.push_back(0);
    }
    face_component[k] = component_of_root[root];
    ++count[face_component[k]];
  }
  out.start.assign(count.size() + 1, 0);
  for (size_t p = 0; p < count.size(); ++p) out.start[p + 1] = out.start[p] + count[p];
  out.faces.resize(faces.size());
  std::vector<int32_t> fill(out.start.begin(), out.start.end() - 1);
  for (size_t k = 0; k < faces.size(); ++k) out.faces[fill[face_component[k]]++] = faces[k];
  out.of_vertex.assign(n, -1);
  for (size_t k = 0; k < faces.size(); ++k) {
    for (int c = 0; c < 3; ++c) out.of_vertex[mesh.faces(faces[k], c)] = face_component[k];
  }
  return out;
}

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

// One component with its own vertex numbering: local vertex i is original
// vertex to_original[i], numbered in order of first use by the component's
// faces. meshopt_simplify allocates and clears arrays per vertex it is given,
// so it must see the component's vertices only, not the whole mesh's.
struct LocalMesh {
  std::vector<int32_t> to_original;
  std::vector<float> positions;   // 3 per local vertex
  std::vector<uint32_t> indices;  // 3 per face, in input order
};

// `scratch` (one entry per original vertex, all -1) is returned all -1.
void Compact(const Mesh& mesh, std::span<const int32_t> faces, std::vector<int32_t>& scratch,
             LocalMesh& local) {
  local.to_original.clear();
  local.indices.resize(3 * faces.size());
  for (size_t k = 0; k < faces.size(); ++k) {
    for (int c = 0; c < 3; ++c) {
      const int32_t o = mesh.faces(faces[k], c);
      if (scratch[o] < 0) {
        scratch[o] = static_cast<int32_t>(local.to_original.size());
        local.to_original.push_back(o);
      }
      local.indices[3 * k + c] = static_cast<uint32_t>(scratch[o]);
    }
  }
  local.positions.resize(3 * local.to_original.size());
  for (size_t i = 0; i < local.to_original.size(); ++i) {
    const int32_t o = local.to_original[i];
    for (int a = 0; a < 3; ++a) local.positions[3 * i + a] = mesh.vertices(o, a);
    scratch[o] = -1;
  }
}

// meshopt_simplify checks no link condition, so a collapse can fold two faces
// onto the same three vertices: a flap (opposite orientations, back to back)
// or a duplicate. Both would make OpenMesh refuse the faces around them.
// Removes each flap pair and every duplicate after the first; what is left
// keeps its order. (Like the faces a collapse removes, these are not counted
// as left out: they are not faces of the input.)
void RemoveFoldedFaces(std::vector<uint32_t>& faces) {
  const size_t count = faces.size() / 3;
  // Per face: its corners sorted (the key) and whether that is a cyclic
  // rotation of its own order (+1) or of the opposite one (-1).
  struct Key {
    uint32_t v[3];
    int orientation;
    uint32_t face;
  };
  std::vector<Key> keys(count);
  for (size_t f = 0; f < count; ++f) {
    Key& k = keys[f];
    std::copy(&faces[3 * f], &faces[3 * f] + 3, k.v);
    // Sorting three values by swaps: each swap flips the orientation.
    k.orientation = 1;
    for (int pass = 0; pass < 2; ++pass) {
      for (int i = 0; i + 1 < 3 - pass; ++i) {
        if (k.v[i] > k.v[i + 1]) {
          std::swap(k.v[i], k.v[i + 1]);
          k.orientation = -k.orientation;
        }
      }
    }
    k.face = static_cast<uint32_t>(f);
  }
  std::sort(keys.begin(), keys.end(), [](const Key& a, const Key& b) {
    return std::lexicographical_compare(a.v, a.v + 3, b.v, b.v + 3) ||
           (std::equal(a.v, a.v + 3, b.v) && a.face < b.face);
  });
  std::vector<char> keep(count, 0);
  for (size_t begin = 0, end; begin < count; begin = end) {
    int sum = 0;
    for (end = begin; end < count && std::equal(keys[begin].v, keys[begin].v + 3, keys[end].v);
         ++end) {
      sum += keys[end].orientation;
    }
    // Opposite faces cancel in pairs; of what remains, one face (the first
    // with the surviving orientation) stays.
    if (sum == 0) continue;
    for (size_t i = begin; i < end; ++i) {
      if (keys[i].orientation == (sum > 0 ? 1 : -1)) {
        keep[keys[i].face] = 1;
        break;
      }
    }
  }
  size_t out = 0;
  for (size_t f = 0; f < count; ++f) {
    if (!keep[f]) continue;
    std::copy(&faces[3 * f], &faces[3 * f] + 3, &faces[3 * out]);
    ++out;
  }
  faces.resize(3 * out);
}

// The component brought down to about `target` faces, never fewer than
// `at_least`, by meshopt_simplify: edge collapses onto one of the edge's end
// vertices (survivors keep their positions), ordered by quadric error, none that
// flips a face; it needs no manifold input. It can stop a face or two under its
// target, so a result under `at_least` is redone with a larger target. Folded
// faces are removed from the result.
std::vector<uint32_t> Coarsen(const LocalMesh& local, size_t target, size_t at_least) {
  const size_t faces = local.indices.size() / 3;
  std::vector<uint32_t> out(local.indices.size());
  while (target < faces) {
    // No error bound: the face count alone decides where to stop.
    const size_t count = meshopt_simplify(
        out.data(), local.indices.data(), local.indices.size(), local.positions.data(),
        local.to_original.size(), 3 * sizeof(float), 3 * target, std::numeric_limits<float>::max(),
        /*options=*/0, /*result_error=*/nullptr);
    out.resize(count);
    RemoveFoldedFaces(out);
    if (out.size() / 3 >= at_least) return out;
    target += at_least - out.size() / 3;
    out.resize(local.indices.size());
  }
  return local.indices;
}

// OpenMesh's add_face prints every face it refuses to its error stream (omerr, stderr): library
// noise on a user's terminal or in a server's log, once per face. CanAddFace below pre-checks
// the common refusals, but not add_face's last one, a vertex whose fans cannot be re-linked
// around the new face ("patch re-linking failed", which only replaying add_face's relinking
// would predict). Every refusal is counted in Proxy::refused_faces instead, so the stream is
// turned off, once for the process: toggling it per call would race between the threads that
// prepare meshes in parallel. (core/io's readers run before any proxy in the tools and never
// in the server, which reads Draco.)
void SilenceOpenMeshErrors() {
  static std::once_flag once;
  std::call_once(once, [] { omerr().disable(); });
}

// Would OpenMesh's add_face refuse (a, b, c)? Checked beforehand, with the same
// rules add_face applies first, so that most refusals are known without asking it.
// add_face's result is still checked afterwards.
bool CanAddFace(const OmMesh& om, const OmMesh::VertexHandle (&v)[3]) {
  if (v[0] == v[1] || v[1] == v[2] || v[2] == v[0]) return false;
  for (int c = 0; c < 3; ++c) {
    if (!om.is_isolated(v[c]) && !om.is_boundary(v[c])) return false;  // complex vertex
    const OmMesh::HalfedgeHandle h = om.find_halfedge(v[c], v[(c + 1) % 3]);
    if (h.is_valid() && !om.is_boundary(h)) return false;  // complex edge
  }
  return true;
}

// `faces` (3 local indices each) as an OpenMesh halfedge mesh, decimated to
// `budget` faces when it has more: quadric priority with the normal-flipping
// guard; halfedge collapses keep survivors at their positions. Faces the
// halfedge mesh cannot hold (a third face on an edge, a face that would join
// two fans at a vertex whose one-ring is closed) are left out and counted in
// `refused`. Returns the faces of the result, in local indices.
std::vector<uint32_t> Decimate(const LocalMesh& local, const std::vector<uint32_t>& faces,
                               int budget, const ProxyOptions& options, int& refused) {
  SilenceOpenMeshErrors();
  OmMesh om;
  OpenMesh::VPropHandleT<uint32_t> local_index;
  om.add_property(local_index);
  om.request_vertex_status();
  om.request_edge_status();
  om.request_face_status();
  om.request_face_normals();
  std::vector<int32_t> handle(local.to_original.size(), -1);  // local vertex → OpenMesh's
  for (size_t k = 0; k < faces.size(); k += 3) {
    OmMesh::VertexHandle v[3];
    for (int c = 0; c < 3; ++c) {
      const uint32_t i = faces[k + c];
      if (handle[i] < 0) {
        const float* p = &local.positions[3 * i];
        const OmMesh::VertexHandle vh = om.add_vertex(OmMesh::Point(p[0], p[1], p[2]));
        om.property(local_index, vh) = i;
        handle[i] = vh.idx();
      }
      v[c] = OmMesh::VertexHandle(handle[i]);
    }
    if (!CanAddFace(om, v) || !om.add_face(v[0], v[1], v[2]).is_valid()) ++refused;
  }
  if (om.n_faces() > static_cast<size_t>(budget)) {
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
  }
  std::vector<uint32_t> out;
  out.reserve(3 * om.n_faces());
  for (const OmMesh::FaceHandle fh : om.faces()) {
    for (const OmMesh::VertexHandle vh : om.fv_range(fh))
      out.push_back(om.property(local_index, vh));
  }
  return out;
}

// Exact mapping for original vertices that are corners of proxy faces: the
// first face using the vertex, weight 1 on that corner.
void MapCorners(Proxy& proxy, std::vector<char>& mapped) {
  const Faces& faces = proxy.mesh.faces;
  for (int f = 0; f < faces.rows(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int32_t o = proxy.source_vertex[faces(f, c)];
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
    proxy.source_vertex.resize(n);
    std::iota(proxy.source_vertex.begin(), proxy.source_vertex.end(), 0);
    MapCorners(proxy, mapped);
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

  // Faces that repeat a vertex index have no area and no normal: left out
  // before anything else sees them.
  std::vector<int32_t> kept;
  kept.reserve(mesh.num_faces());
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const int32_t a = mesh.faces(f, 0), b = mesh.faces(f, 1), c = mesh.faces(f, 2);
    if (a != b && b != c && c != a) kept.push_back(f);
  }
  proxy.refused_faces = mesh.num_faces() - static_cast<int>(kept.size());
  if (kept.empty()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "cannot build a proxy: all of the mesh's %d faces repeat a vertex", mesh.num_faces()));
  }

  const Components components = FindComponents(mesh, kept);
  const int num_components = components.size();
  proxy.num_components = num_components;
  std::vector<int> face_counts(num_components);
  for (int p = 0; p < num_components; ++p) {
    face_counts[p] = components.start[p + 1] - components.start[p];
  }
  const std::vector<int> budgets = Budgets(face_counts, options);

  // Each component compacted, coarsened when far over its budget, decimated
  // to it, then renumbered: its surviving vertices in order of first use.
  std::vector<int32_t> scratch(n, -1);
  std::vector<int32_t> proxy_faces;  // 3 per face, proxy vertex indices
  std::vector<int> first_face(num_components + 1, 0);
  LocalMesh local;
  std::vector<int32_t> proxy_of_local;
  for (int p = 0; p < num_components; ++p) {
    first_face[p] = static_cast<int>(proxy_faces.size() / 3);
    Compact(mesh, components.FacesOf(p), scratch, local);
    const size_t budget = static_cast<size_t>(budgets[p]);
    const bool coarsen = static_cast<size_t>(face_counts[p]) > kCoarseFactor * budget;
    const std::vector<uint32_t> coarse =
        coarsen ? Coarsen(local, kCoarseFactor * budget, budget) : std::vector<uint32_t>();
    const std::vector<uint32_t> faces =
        Decimate(local, coarsen ? coarse : local.indices, budgets[p], options, proxy.refused_faces);
    proxy_of_local.assign(local.to_original.size(), -1);
    for (uint32_t i : faces) proxy_of_local[i] = 0;
    for (size_t i = 0; i < proxy_of_local.size(); ++i) {
      if (proxy_of_local[i] < 0) continue;
      proxy_of_local[i] = static_cast<int32_t>(proxy.source_vertex.size());
      proxy.source_vertex.push_back(local.to_original[i]);
    }
    for (uint32_t i : faces) proxy_faces.push_back(proxy_of_local[i]);
  }
  first_face[num_components] = static_cast<int>(proxy_faces.size() / 3);

  const int proxy_n = static_cast<int>(proxy.source_vertex.size());
  proxy.mesh.vertices.resize(proxy_n, 3);
  for (int i = 0; i < proxy_n; ++i) {
    proxy.mesh.vertices.row(i) = mesh.vertices.row(proxy.source_vertex[i]);
  }
  proxy.mesh.faces = Eigen::Map<const Faces>(proxy_faces.data(), first_face[num_components], 3);
  MapCorners(proxy, mapped);

  // Vertices collapsed away, or only on faces left out: the nearest proxy
  // triangle of their component (so that near-touching parts do not borrow
  // each other's values). Grouped per component by a counting sort, so each
  // component's grid is built once; bucket 0 holds the vertices no kept face
  // uses, which map to the nearest proxy triangle overall.
  std::vector<int32_t> bucket_start(num_components + 2, 0);
  for (int v = 0; v < n; ++v) {
    if (!mapped[v]) ++bucket_start[components.of_vertex[v] + 2];
  }
  for (int b = 0; b <= num_components; ++b) bucket_start[b + 1] += bucket_start[b];
  std::vector<int32_t> pending(bucket_start[num_components + 1]);
  {
    std::vector<int32_t> fill(bucket_start.begin(), bucket_start.end() - 1);
    for (int v = 0; v < n; ++v) {
      if (!mapped[v]) pending[fill[components.of_vertex[v] + 1]++] = v;
    }
  }
  std::vector<int32_t> triangles;
  for (int p = 0; p < num_components; ++p) {
    const int begin = bucket_start[p + 1], end = bucket_start[p + 2];
    if (begin == end) continue;
    triangles.resize(first_face[p + 1] - first_face[p]);
    std::iota(triangles.begin(), triangles.end(), first_face[p]);
    const TriangleGrid grid(proxy.mesh.vertices, proxy.mesh.faces, triangles);
    for (int k = begin; k < end; ++k) MapByNearest(mesh, pending[k], grid, proxy);
  }
  if (bucket_start[1] > 0) {
    const TriangleGrid grid(proxy.mesh.vertices, proxy.mesh.faces, {});
    for (int k = 0; k < bucket_start[1]; ++k) MapByNearest(mesh, pending[k], grid, proxy);
  }
  return proxy;
}
RowMatrixXf ProxyToOriginal(const Proxy& proxy, const Eigen::Ref<const RowMatrixXf>& proxy_values) {
  if (proxy_values.rows() != proxy.mesh.num_vertices()) {
    std::fprintf(stderr, "ProxyToOriginal: proxy_values has %ld rows, the proxy has %d vertices\n",
                 static_cast<long>(proxy_values.rows()), proxy.mesh.num_vertices());
    std::abort();
  }
  if (proxy.identity) return proxy_values;
  const int n = static_cast<int>(proxy.triangle.size());
  RowMatrixXf out(n, proxy_values.cols());
  for (int i = 0; i < n; ++i) {
    const auto corners = proxy.mesh.faces.row(proxy.triangle[i]);
    out.row(i) = proxy.barycentric(i, 0) * proxy_values.row(corners(0)) +
                 proxy.barycentric(i, 1) * proxy_values.row(corners(1)) +
                 proxy.barycentric(i, 2) * proxy_values.row(corners(2));
  }
  return out;
}

}  // namespace rigless
