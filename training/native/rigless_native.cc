// rigless_native: Python bindings of the C++ core for training (training/rigless_train).
//
// Training must see exactly the meshes serving sees (docs/architecture.md: preprocessing is
// implemented once), so loading, posing, normalisation, normals, graph edges, features and
// proxies are the core's functions, exposed here with numpy arrays; so is the articulation
// model (part centres, LBS, the analytic part fits T^s of core/skinning) that serving uses,
// for parity tests against rigless_train.articulation:
//   * float arrays are float32, index arrays int32 (graph edges int64, the dtype torch's
//     index ops take), all C-contiguous;
//   * transforms are J×4×4 float32 arrays of homogeneous matrices (last row 0 0 0 1);
//     part transforms are K×7 float32 rows [t_x, t_y, t_z, q_w, q_x, q_y, q_z];
//   * errors of the core (absl::Status) are raised as ValueError (INVALID_ARGUMENT,
//     OUT_OF_RANGE), FileNotFoundError (NOT_FOUND) or RuntimeError, with the core's message.
// Results are copies (the core returns Eigen values; a mesh is at most a few MB), so no
// numpy array aliases C++ memory and nothing here needs a keep-alive.
// Thread safety: the functions release no GIL; every bound object is immutable after
// construction.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "core/geometry/mesh.h"
#include "core/io/bvh.h"
#include "core/io/character.h"
#include "core/io/mesh_io.h"
#include "core/preprocess/features.h"
#include "core/preprocess/graph.h"
#include "core/preprocess/normalize.h"
#include "core/preprocess/normals.h"
#include "core/preprocess/proxy.h"
#include "core/skinning/articulation.h"
#include "core/skinning/rigid_fit.h"

namespace py = pybind11;

namespace rigless {
namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using IntArray = py::array_t<int32_t, py::array::c_style | py::array::forcecast>;

// Raises the Python exception that matches `status` (the one boundary where absl::Status
// becomes an exception).
[[noreturn]] void Raise(const absl::Status& status) {
  const std::string message(status.message());
  switch (status.code()) {
    case absl::StatusCode::kNotFound:
      PyErr_SetString(PyExc_FileNotFoundError, message.c_str());
      throw py::error_already_set();
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kOutOfRange:
      throw py::value_error(message);
    default:
      throw std::runtime_error(status.ToString());
  }
}

template <typename T>
T Value(absl::StatusOr<T> value) {
  if (!value.ok()) Raise(value.status());
  return *std::move(value);
}

// Checks that `array` is 2-D with `cols` columns (cols < 0: any) and names it in the error.
void CheckMatrix(const py::array& array, py::ssize_t cols, const char* what) {
  if (array.ndim() != 2 || (cols >= 0 && array.shape(1) != cols)) {
    std::string shape;
    for (py::ssize_t d = 0; d < array.ndim(); ++d) {
      absl::StrAppend(&shape, d ? "×" : "", array.shape(d));
    }
    throw py::value_error(absl::StrCat(what, " must be a 2-D array with ",
                                       cols >= 0 ? std::to_string(cols) : std::string("any"),
                                       " columns, got shape (", shape, ")"));
  }
}

Vertices ToVertices(const FloatArray& array, const char* what) {
  CheckMatrix(array, 3, what);
  return Eigen::Map<const Vertices>(array.data(), array.shape(0), 3);
}

Faces ToFaces(const IntArray& array, const char* what) {
  CheckMatrix(array, 3, what);
  return Eigen::Map<const Faces>(array.data(), array.shape(0), 3);
}

DenseWeights ToWeights(const FloatArray& array) {
  CheckMatrix(array, -1, "weights");
  return Eigen::Map<const DenseWeights>(array.data(), array.shape(0), array.shape(1));
}

PartCentres ToCentres(const FloatArray& array) {
  CheckMatrix(array, 3, "part centres");
  return Eigen::Map<const PartCentres>(array.data(), array.shape(0), 3);
}

PartTransforms ToPartTransforms(const FloatArray& array) {
  CheckMatrix(array, 7, "part transforms");
  return Value(DecodePartTransforms(
      Eigen::Map<const PartTransformVectors>(array.data(), array.shape(0), 7)));
}

template <typename Matrix>
py::array_t<typename Matrix::Scalar> ToArray(const Matrix& m) {
  using Scalar = typename Matrix::Scalar;
  py::array_t<Scalar> out({static_cast<py::ssize_t>(m.rows()), static_cast<py::ssize_t>(m.cols())});
  Eigen::Map<Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      out.mutable_data(), m.rows(), m.cols()) = m;
  return out;
}

template <typename Transform>
FloatArray TransformsToArray(const std::vector<Transform>& transforms) {
  FloatArray out({static_cast<py::ssize_t>(transforms.size()), py::ssize_t{4}, py::ssize_t{4}});
  float* data = out.mutable_data();
  for (size_t j = 0; j < transforms.size(); ++j) {
    Eigen::Map<Eigen::Matrix<float, 4, 4, Eigen::RowMajor>>(data + 16 * j) = transforms[j].matrix();
  }
  return out;
}

std::vector<Eigen::Affine3f> ArrayToTransforms(const FloatArray& array, py::ssize_t joints,
                                               const char* what) {
  if (array.ndim() != 3 || array.shape(1) != 4 || array.shape(2) != 4 ||
      (joints >= 0 && array.shape(0) != joints)) {
    throw py::value_error(absl::StrCat(
        what, " must be a J×4×4 array", joints >= 0 ? absl::StrCat(" with J = ", joints) : "",
        ", got ndim ", array.ndim(), " and ", array.size(), " values"));
  }
  std::vector<Eigen::Affine3f> out(array.shape(0));
  for (py::ssize_t j = 0; j < array.shape(0); ++j) {
    out[j].matrix() =
        Eigen::Map<const Eigen::Matrix<float, 4, 4, Eigen::RowMajor>>(array.data() + 16 * j);
  }
  return out;
}

// A loaded character shared between Python objects without copies.
using CharacterPtr = std::shared_ptr<Character>;

int CheckClip(const Character& character, int clip) {
  if (clip < 0 || clip >= static_cast<int>(character.clips.size())) {
    throw py::index_error(absl::StrCat("character ", character.name, " has ",
                                       character.clips.size(), " clips, asked for clip ", clip));
  }
  return clip;
}

// A minimal Character for SkinVertices on arbitrary rest vertices (a proxy, a mesh with
// changed bone lengths): only rest, weights and inverse binds are read by SkinVertices.
Character SkinningRig(const FloatArray& rest, const FloatArray& weights,
                      const FloatArray& inverse_bind) {
  Character rig;
  rig.rest.vertices = ToVertices(rest, "rest vertices");
  CheckMatrix(weights, -1, "weights");
  if (weights.shape(0) != rig.rest.vertices.rows()) {
    throw py::value_error(absl::StrCat("weights have ", weights.shape(0), " rows, rest has ",
                                       rig.rest.vertices.rows(), " vertices"));
  }
  rig.weights =
      Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          weights.data(), weights.shape(0), weights.shape(1));
  rig.skeleton.inverse_bind = ArrayToTransforms(inverse_bind, weights.shape(1), "inverse_bind");
  rig.skeleton.joint_names.resize(weights.shape(1));
  rig.skeleton.parents.assign(weights.shape(1), -1);
  return rig;
}

Skeleton ParentsSkeleton(const IntArray& parents) {
  if (parents.ndim() != 1) throw py::value_error("parents must be a 1-D int array");
  Skeleton skeleton;
  const py::ssize_t joints = parents.shape(0);
  skeleton.parents.assign(parents.data(), parents.data() + joints);
  skeleton.joint_names.resize(joints);
  for (py::ssize_t j = 0; j < joints; ++j) {
    if (skeleton.parents[j] >= j || skeleton.parents[j] < -1) {
      throw py::value_error(absl::StrCat("parents[", j, "] = ", skeleton.parents[j],
                                         ": every parent must come before its child (or be -1)"));
    }
  }
  return skeleton;
}

// Pickle state: the Proxy's fields in a fixed order; field 7 is source_vertex
// (the Python attribute `to_original`).
py::tuple ProxyState(const Proxy& p) {
  return py::make_tuple(ToArray(p.mesh.vertices), ToArray(p.mesh.faces), p.identity,
                        py::array_t<int32_t>(py::cast(p.triangle)), ToArray(p.barycentric),
                        p.refused_faces, p.num_components,
                        py::array_t<int32_t>(py::cast(p.source_vertex)));
}

Proxy ProxyFromState(const py::tuple& t) {
  if (t.size() != 8) throw py::value_error("invalid Proxy state (expected 8 fields)");
  Proxy p;
  p.mesh.vertices = ToVertices(t[0].cast<FloatArray>(), "proxy vertices");
  p.mesh.faces = ToFaces(t[1].cast<IntArray>(), "proxy faces");
  p.identity = t[2].cast<bool>();
  p.triangle = t[3].cast<std::vector<int32_t>>();
  const FloatArray bary = t[4].cast<FloatArray>();
  CheckMatrix(bary, 3, "barycentric");
  p.barycentric = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>(
      bary.data(), bary.shape(0), 3);
  p.refused_faces = t[5].cast<int>();
  p.num_components = t[6].cast<int>();
  p.source_vertex = t[7].cast<std::vector<int32_t>>();
  if (static_cast<Eigen::Index>(p.triangle.size()) != p.barycentric.rows()) {
    throw py::value_error("invalid Proxy state: triangle and barycentric lengths differ");
  }
  if (static_cast<Eigen::Index>(p.source_vertex.size()) != p.mesh.vertices.rows()) {
    throw py::value_error(absl::StrCat("invalid Proxy state: to_original has ",
                                       p.source_vertex.size(), " entries, the proxy has ",
                                       p.mesh.vertices.rows(), " vertices"));
  }
  return p;
}

void DefineModule(py::module_& m) {
  m.doc() =
      "rigless core bindings for training: loading, posing, preprocessing, proxies, articulation";

  py::class_<Character, CharacterPtr>(m, "Character",
                                      "A loaded character (immutable; see core/io/character.h).")
      .def_property_readonly("name", [](const Character& c) { return c.name; })
      .def_property_readonly(
          "rest_vertices", [](const Character& c) { return ToArray(c.rest.vertices); },
          "N×3 float32 rest (bind) pose, asset units")
      .def_property_readonly(
          "faces", [](const Character& c) { return ToArray(c.rest.faces); }, "M×3 int32")
      .def_property_readonly(
          "weights",
          [](const Character& c) {
            return ToArray(
                Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>(c.weights));
          },
          "N×J float32 skinning weights (rows sum to 1)")
      .def_property_readonly("joint_names",
                             [](const Character& c) { return c.skeleton.joint_names; })
      .def_property_readonly(
          "parents",
          [](const Character& c) { return py::array_t<int32_t>(py::cast(c.skeleton.parents)); },
          "J int32, -1 for roots; parents precede children")
      .def_property_readonly(
          "rest_local", [](const Character& c) { return TransformsToArray(c.skeleton.rest_local); },
          "J×4×4 bind-pose local transforms")
      .def_property_readonly(
          "inverse_bind",
          [](const Character& c) { return TransformsToArray(c.skeleton.inverse_bind); },
          "J×4×4 inverse rest world transforms")
      .def_property_readonly(
          "root_offset",
          [](const Character& c) { return TransformsToArray(c.skeleton.root_offset); },
          "J×4×4 static transform above each root joint (identity for non-roots)")
      .def_property_readonly("clip_names",
                             [](const Character& c) {
                               std::vector<std::string> names;
                               for (const auto& clip : c.clips) names.push_back(clip.name);
                               return names;
                             })
      .def_property_readonly("clip_starts",
                             [](const Character& c) {
                               std::vector<double> out;
                               for (const auto& clip : c.clips) out.push_back(clip.start_s);
                               return out;
                             })
      .def_property_readonly("clip_durations",
                             [](const Character& c) {
                               std::vector<double> out;
                               for (const auto& clip : c.clips) out.push_back(clip.duration_s);
                               return out;
                             })
      .def_property_readonly("report",
                             [](const Character& c) {
                               const CharacterLoadReport& r = c.report;
                               py::dict d;
                               d["source_vertices"] = r.source_vertices;
                               d["dropped_prop_vertices"] = r.dropped_prop_vertices;
                               d["merged_vertices"] = r.merged_vertices;
                               d["dropped_faces"] = r.dropped_faces;
                               d["unweighted_vertices"] = r.unweighted_vertices;
                               d["ignored_channels"] = r.ignored_channels;
                               d["kept_meshes"] = r.kept_meshes;
                               d["dropped_meshes"] = r.dropped_meshes;
                               return d;
                             })
      .def(
          "find_clip",
          [](const Character& c, const std::string& name) { return FindClip(c, name); },
          py::arg("name"), "index of the first clip named `name`, -1 if absent")
      .def(
          "sample_clip_local",
          [](const Character& c, int clip, double time_s) {
            return TransformsToArray(SampleClipLocal(c, CheckClip(c, clip), time_s));
          },
          py::arg("clip"), py::arg("time_s"),
          "J×4×4 local transforms of a clip at time_s (clamped to its keys)")
      .def(
          "world_transforms",
          [](const Character& c, const FloatArray& local) {
            return TransformsToArray(WorldTransforms(
                c.skeleton, ArrayToTransforms(local, c.skeleton.num_joints(), "local")));
          },
          py::arg("local"), "J×4×4 world transforms from J×4×4 local ones")
      .def(
          "skin_vertices",
          [](const Character& c, const FloatArray& world) {
            return ToArray(
                SkinVertices(c, ArrayToTransforms(world, c.skeleton.num_joints(), "world")));
          },
          py::arg("world"), "N×3 LBS of the rest mesh by J×4×4 world transforms")
      .def(
          "pose_at_time",
          [](const Character& c, int clip, double time_s) {
            return ToArray(PoseAtTime(c, CheckClip(c, clip), time_s));
          },
          py::arg("clip"), py::arg("time_s"), "N×3 clip frame (the core's PoseAtTime)");

  m.def(
      "load_character",
      [](const std::filesystem::path& path, bool drop_held_props,
         const std::vector<std::string>& held_prop_bones) {
        CharacterLoadOptions options;
        options.drop_held_props = drop_held_props;
        options.held_prop_bones = held_prop_bones;
        return CharacterPtr(std::make_shared<Character>(Value(LoadCharacter(path, options))));
      },
      py::arg("path"), py::arg("drop_held_props") = true,
      py::arg("held_prop_bones") = std::vector<std::string>{},
      "Loads a rigged character through assimp (core/io/character.h LoadCharacter).");

  m.def(
      "world_transforms",
      [](const IntArray& parents, const FloatArray& local) {
        const Skeleton skeleton = ParentsSkeleton(parents);
        return TransformsToArray(
            WorldTransforms(skeleton, ArrayToTransforms(local, skeleton.num_joints(), "local")));
      },
      py::arg("parents"), py::arg("local"),
      "J×4×4 world transforms of an arbitrary hierarchy (parents J int32, parents first).");

  m.def(
      "skin_vertices",
      [](const FloatArray& rest, const FloatArray& weights, const FloatArray& inverse_bind,
         const FloatArray& world) {
        const Character rig = SkinningRig(rest, weights, inverse_bind);
        return ToArray(SkinVertices(rig, ArrayToTransforms(world, rig.weights.cols(), "world")));
      },
      py::arg("rest"), py::arg("weights"), py::arg("inverse_bind"), py::arg("world"),
      "N×3 LBS v_i = Σ_j W_ij world_j inverse_bind_j rest_i of arbitrary rest vertices "
      "(N×3), weights (N×J), inverse binds and world transforms (J×4×4).");

  m.def(
      "read_mesh",
      [](const std::filesystem::path& path) {
        const Mesh mesh = Value(ReadMesh(path));
        return py::make_tuple(ToArray(mesh.vertices), ToArray(mesh.faces));
      },
      py::arg("path"), "(vertices N×3 float32, faces M×3 int32) of an OBJ/PLY/OFF/STL file");

  m.def(
      "read_bvh",
      [](const std::filesystem::path& path) {
        const BvhMotion motion = Value(ReadBvh(path));
        py::dict d;
        std::vector<std::string> names;
        std::vector<int32_t> parents;
        Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> offsets(motion.joints.size(), 3);
        for (size_t j = 0; j < motion.joints.size(); ++j) {
          names.push_back(motion.joints[j].name);
          parents.push_back(motion.joints[j].parent);
          offsets.row(j) = motion.joints[j].offset.transpose();
        }
        d["joint_names"] = names;
        d["parents"] = py::array_t<int32_t>(py::cast(parents));
        d["offsets"] = ToArray(offsets);
        d["frame_time"] = motion.frame_time;
        d["num_frames"] = motion.num_frames();
        const int frames = motion.num_frames();
        FloatArray world({static_cast<py::ssize_t>(frames),
                          static_cast<py::ssize_t>(motion.joints.size()), py::ssize_t{4},
                          py::ssize_t{4}});
        float* out = world.mutable_data();
        for (int f = 0; f < frames; ++f) {
          const std::vector<Eigen::Isometry3f> fk = Value(ForwardKinematics(motion, f));
          for (size_t j = 0; j < fk.size(); ++j) {
            Eigen::Map<Eigen::Matrix<float, 4, 4, Eigen::RowMajor>> block(out);
            block = fk[j].matrix();
            out += 16;
          }
        }
        d["world"] = world;
        d["rest_world"] = TransformsToArray(RestPoseTransforms(motion));
        return d;
      },
      py::arg("path"),
      "Reads a BVH file: dict with joint_names, parents, offsets (J×3), frame_time, num_frames, "
      "world (F×J×4×4, ForwardKinematics of every frame), rest_world (J×4×4, channels zero).");

  m.def(
      "compute_normalization",
      [](const FloatArray& rest) {
        const Normalization n = Value(ComputeNormalization(ToVertices(rest, "rest vertices")));
        py::array_t<float> centre(3);
        for (int k = 0; k < 3; ++k) centre.mutable_data()[k] = n.centre[k];
        return py::make_tuple(centre, n.scale);
      },
      py::arg("rest"), "(centre 3 float32, scale float): bbox centre and Y extent of a rest mesh");

  m.def(
      "normalize",
      [](const FloatArray& vertices, const FloatArray& centre, float scale) {
        if (centre.size() != 3) throw py::value_error("centre must have 3 values");
        Normalization n;
        n.centre = Eigen::Vector3f(centre.data()[0], centre.data()[1], centre.data()[2]);
        n.scale = scale;
        return ToArray(Normalize(ToVertices(vertices, "vertices"), n));
      },
      py::arg("vertices"), py::arg("centre"), py::arg("scale"), "(v − centre) / scale");

  m.def(
      "vertex_normals",
      [](const FloatArray& vertices, const IntArray& faces) {
        return ToArray(
            Value(VertexNormals(ToVertices(vertices, "vertices"), ToFaces(faces, "faces"))));
      },
      py::arg("vertices"), py::arg("faces"), "N×3 unit vertex normals (zero rows where undefined)");

  m.def(
      "graph_edges",
      [](int num_vertices, const IntArray& faces) {
        const VertexGraph graph = Value(BuildVertexGraph(num_vertices, ToFaces(faces, "faces")));
        const int edges = graph.num_edges();
        py::array_t<int64_t> out({py::ssize_t{2}, static_cast<py::ssize_t>(edges)});
        int64_t* senders = out.mutable_data();
        int64_t* receivers = senders + edges;
        int e = 0;
        for (int i = 0; i < graph.num_vertices(); ++i) {
          for (const int32_t j : graph.Neighbours(i)) {
            senders[e] = j;
            receivers[e] = i;
            ++e;
          }
        }
        return out;
      },
      py::arg("num_vertices"), py::arg("faces"),
      "2×E int64 one-ring edges with self-loops: row 0 senders, row 1 receivers, sorted by "
      "receiver then sender (the order rigless_train.graph.GraphBatch requires)");

  m.def(
      "vertex_features",
      [](const FloatArray& vertices, const IntArray& faces, const FloatArray& centre, float scale) {
        if (centre.size() != 3) throw py::value_error("centre must have 3 values");
        Normalization n;
        n.centre = Eigen::Vector3f(centre.data()[0], centre.data()[1], centre.data()[2]);
        n.scale = scale;
        return ToArray(
            Value(VertexFeatures(ToVertices(vertices, "vertices"), ToFaces(faces, "faces"), n)));
      },
      py::arg("vertices"), py::arg("faces"), py::arg("centre"), py::arg("scale"),
      "N×6 float32 [normalised position, unit normal of this frame]");

  m.def(
      "part_centres",
      [](const FloatArray& rest, const FloatArray& weights) {
        return ToArray(
            Value(ComputePartCentres(ToVertices(rest, "rest vertices"), ToWeights(weights))));
      },
      py::arg("rest"), py::arg("weights"),
      "K×3 part centres C_k = Σ_i W_ik v̄_i / (Σ_i W_ik + 1e-8) of rest vertices (N×3) under "
      "weights (N×K) (ComputePartCentres)");

  m.def(
      "lbs",
      [](const FloatArray& rest, const FloatArray& weights, const FloatArray& centres,
         const FloatArray& transforms) {
        return ToArray(Value(LbsReference(ToVertices(rest, "rest vertices"), ToWeights(weights),
                                          ToCentres(centres), ToPartTransforms(transforms))));
      },
      py::arg("rest"), py::arg("weights"), py::arg("centres"), py::arg("transforms"),
      "N×3 v_i = Σ_k W_ik (R_k (v̄_i − C_k) + C_k + t_k) with all K weights as given "
      "(LbsReference); transforms K×7 [t, q wxyz], q normalised");

  m.def(
      "lbs_topk",
      [](const FloatArray& rest, const FloatArray& weights, const FloatArray& centres,
         const FloatArray& transforms, int k) {
        const SparseWeights sparse = Value(TopK(ToWeights(weights), k));
        return ToArray(Value(LbsTopK(ToVertices(rest, "rest vertices"), sparse, ToCentres(centres),
                                     ToPartTransforms(transforms))));
      },
      py::arg("rest"), py::arg("weights"), py::arg("centres"), py::arg("transforms"), py::arg("k"),
      "N×3 LBS with each vertex's k largest weights renormalised to sum to 1 (TopK + LbsTopK, "
      "the serving path); k in [1, 8]");

  m.def(
      "fit_part_transforms",
      [](const FloatArray& rest, const FloatArray& posed, const FloatArray& weights) {
        const PartRigidFitter fitter =
            Value(PartRigidFitter::Create(ToVertices(rest, "rest vertices"), ToWeights(weights)));
        return ToArray(
            EncodePartTransforms(Value(fitter.Fit(ToVertices(posed, "posed vertices")))));
      },
      py::arg("rest"), py::arg("posed"), py::arg("weights"),
      "K×7 analytic part transforms T^s [t, q wxyz, w ≥ 0] of a posed frame (N×3) of rest "
      "(N×3) under weights (N×K): soft-centre translation, Kabsch rotation over each part's "
      "argmax vertices (PartRigidFitter, default options)");

  py::class_<Proxy>(m, "Proxy", "A decimated proxy and its map back to the original mesh")
      .def_property_readonly("vertices", [](const Proxy& p) { return ToArray(p.mesh.vertices); })
      .def_property_readonly("faces", [](const Proxy& p) { return ToArray(p.mesh.faces); })
      .def_property_readonly("identity", [](const Proxy& p) { return p.identity; })
      .def_property_readonly(
          "triangle", [](const Proxy& p) { return py::array_t<int32_t>(py::cast(p.triangle)); },
          "N_original int32: the proxy triangle each original vertex maps to")
      .def_property_readonly(
          "barycentric", [](const Proxy& p) { return ToArray(p.barycentric); },
          "N_original×3 float32 barycentric weights on that triangle")
      .def_property_readonly(
          "to_original",
          [](const Proxy& p) { return py::array_t<int32_t>(py::cast(p.source_vertex)); },
          "N_proxy int32: the original vertex each proxy vertex sits on (Proxy::source_vertex)")
      .def_property_readonly("refused_faces", [](const Proxy& p) { return p.refused_faces; })
      .def_property_readonly("num_components", [](const Proxy& p) { return p.num_components; })
      .def(
          "transfer_to_original",
          [](const Proxy& p, const FloatArray& values) {
            CheckMatrix(values, -1, "proxy values");
            if (values.shape(0) != p.mesh.num_vertices()) {
              throw py::value_error(absl::StrCat("proxy values have ", values.shape(0),
                                                 " rows, the proxy has ", p.mesh.num_vertices(),
                                                 " vertices"));
            }
            const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> v =
                Eigen::Map<
                    const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
                    values.data(), values.shape(0), values.shape(1));
            return ToArray(Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>(
                ProxyToOriginal(p, v)));
          },
          py::arg("values"), "N_original×C values from N_proxy×C (ProxyToOriginal)")
      .def(py::pickle(&ProxyState, &ProxyFromState));

  m.def(
      "build_proxy",
      [](const FloatArray& vertices, const IntArray& faces, int max_faces,
         int min_faces_per_component, float max_normal_deviation_degrees) {
        Mesh mesh;
        mesh.vertices = ToVertices(vertices, "vertices");
        mesh.faces = ToFaces(faces, "faces");
        ProxyOptions options;
        options.max_faces = max_faces;
        options.min_faces_per_component = min_faces_per_component;
        options.max_normal_deviation_degrees = max_normal_deviation_degrees;
        return Value(BuildProxy(mesh, options));
      },
      py::arg("vertices"), py::arg("faces"), py::arg("max_faces") = ProxyOptions{}.max_faces,
      py::arg("min_faces_per_component") = ProxyOptions{}.min_faces_per_component,
      py::arg("max_normal_deviation_degrees") = ProxyOptions{}.max_normal_deviation_degrees,
      "Decimated proxy of a mesh (core/preprocess/proxy.h BuildProxy) with its maps.");
}

}  // namespace
}  // namespace rigless

PYBIND11_MODULE(rigless_native, m) { rigless::DefineModule(m); }
