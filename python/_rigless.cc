// _rigless: the C++ half of the `rigless` Python package (python/rigless/, docs/python.md).
//
// A thin layer over the public API of the C++ client library (client/client.h) and core's
// file loading (core/io), so that upload-if-missing, order-preserving Draco, the frame
// codec, retries and stream resume have one implementation:
//   * arrays in and out are numpy: vertices float32 N×3, faces int32 M×3, frames F×N×3, all
//     C-contiguous; results are copies owned by numpy (Mesh.vertices and friends are
//     read-only views of the Mesh, which they keep alive);
//   * every network call and every long computation (encoding, loading, fitting) releases
//     the GIL, so other Python threads (Blender's UI) keep running; Stream runs
//     rigless::Client::Stream on a thread of its own and hands frames over while it runs;
//   * errors are raised as the exceptions of rigless/errors.py, built by
//     rigless.errors._from_status from the absl::Status and, for the server's refusals, its
//     rigless.v1.ErrorDetail (reason, field, frame, limit; rigless::ErrorDetailOf).
#include <Python.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "client/client.h"
#include "core/base/version.h"
#include "core/codec/content_hash.h"
#include "core/codec/draco_codec.h"
#include "core/geometry/mesh.h"
#include "core/io/asset_info.h"
#include "core/io/bvh.h"
#include "core/io/bvh_body.h"
#include "core/io/character.h"
#include "core/io/gltf_writer.h"
#include "core/io/mesh_io.h"
#include "core/io/skinned_export.h"
#include "core/skinning/articulation.h"
#include "core/skinning/lbs_fit.h"

namespace py = pybind11;

namespace rigless::python {
namespace {

namespace fs = std::filesystem;
using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using IntArray = py::array_t<int32_t, py::array::c_style | py::array::forcecast>;

// ---------------------------------------------------------------------------------------
// Errors

// What a binding-side check knows beyond the message (the attributes of rigless.Error).
struct ErrorContext {
  ErrorContext() = default;
  ErrorContext(std::string field_name, std::optional<uint64_t> frame_index = std::nullopt,
               std::string mesh_name = "")
      : field(std::move(field_name)), frame(frame_index), mesh(std::move(mesh_name)) {}
  std::string field;
  std::optional<uint64_t> frame;
  std::string mesh;
};

// Raises the rigless.errors exception for `status` (never returns). `local`: the error of a
// file function, where NOT_FOUND means a missing file (rigless.FileNotFoundError).
[[noreturn]] void Raise(const absl::Status& status, const ErrorContext& context = {},
                        bool local = false) {
  py::dict kw;
  kw["code"] = absl::StatusCodeToString(status.code());
  kw["message"] = std::string(status.message());
  kw["local"] = local;
  if (!context.field.empty()) kw["field"] = context.field;
  if (context.frame.has_value()) kw["frame"] = *context.frame;
  if (!context.mesh.empty()) kw["mesh"] = context.mesh;
  if (const std::optional<v1::ErrorDetail> detail = ErrorDetailOf(status)) {
    kw["reason"] = detail->reason();
    if (!detail->field().empty()) kw["field"] = detail->field();
    if (detail->reason() == "INVALID_FRAME" || detail->reason() == "FRAME_OUT_OF_ORDER") {
      kw["frame"] = detail->frame_index();
    }
    if (detail->limit() > 0) kw["limit"] = detail->limit();
    if (detail->retry_after_ms() > 0) kw["retry_after_ms"] = detail->retry_after_ms();
    if (detail->last_frame_index() > 0) kw["last_frame_index"] = detail->last_frame_index();
    kw["missing_mesh_ids"] = std::vector<std::string>(detail->missing_mesh_ids().begin(),
                                                      detail->missing_mesh_ids().end());
    kw["server_detail"] = true;
  }
  py::object error = py::module_::import("rigless.errors").attr("_from_status")(**kw);
  PyErr_SetObject(reinterpret_cast<PyObject*>(Py_TYPE(error.ptr())), error.ptr());
  throw py::error_already_set();
}

[[noreturn]] void RaiseInvalid(const std::string& message, const ErrorContext& context = {}) {
  Raise(absl::InvalidArgumentError(message), context);
}

template <typename T>
T Value(absl::StatusOr<T> value, const ErrorContext& context = {}) {
  if (!value.ok()) Raise(value.status(), context);
  return *std::move(value);
}

template <typename T>
T LocalValue(absl::StatusOr<T> value) {
  if (!value.ok()) Raise(value.status(), {}, /*local=*/true);
  return *std::move(value);
}

// ---------------------------------------------------------------------------------------
// Arrays

std::string ShapeOf(const py::array& array) {
  std::string shape = "(";
  for (py::ssize_t d = 0; d < array.ndim(); ++d) {
    absl::StrAppend(&shape, d ? ", " : "", array.shape(d));
  }
  return shape + (array.ndim() == 1 ? ",)" : ")");
}

// `object` as float32 N×3 (`what` names it in errors: "vertices", "frame 3").
Vertices ToVertices(py::handle object, const std::string& what, const ErrorContext& context = {}) {
  FloatArray array = FloatArray::ensure(object);
  if (!array) {
    PyErr_Clear();
    RaiseInvalid(absl::StrCat(what, " must be an N×3 array of numbers, got ",
                              std::string(py::str(py::type::of(object)))),
                 context);
  }
  if (array.ndim() != 2 || array.shape(1) != 3) {
    RaiseInvalid(absl::StrCat(what, " must be an N×3 array, got shape ", ShapeOf(array)), context);
  }
  Vertices out(array.shape(0), 3);
  if (array.size() > 0) std::memcpy(out.data(), array.data(), array.size() * sizeof(float));
  return out;
}

Faces ToFaces(py::handle object, const std::string& what) {
  py::array any = py::array::ensure(object);
  if (!any) {
    PyErr_Clear();
    RaiseInvalid(what + " must be an M×3 array of vertex indices", {what});
  }
  const char kind = any.dtype().kind();
  if (kind != 'i' && kind != 'u') {
    RaiseInvalid(absl::StrCat(what, " must hold integers (vertex indices), got dtype ",
                              std::string(py::str(any.dtype()))),
                 {what});
  }
  IntArray array = IntArray::ensure(any);
  if (!array || array.ndim() != 2 || array.shape(1) != 3) {
    PyErr_Clear();
    RaiseInvalid(absl::StrCat(what, " must be an M×3 array, got shape ", ShapeOf(any)), {what});
  }
  Faces out(array.shape(0), 3);
  if (array.size() > 0) std::memcpy(out.data(), array.data(), array.size() * sizeof(int32_t));
  return out;
}

template <typename Scalar>
py::array_t<Scalar> NewArray(std::vector<py::ssize_t> shape, const Scalar* data) {
  py::array_t<Scalar> out(shape);
  if (out.size() > 0) std::memcpy(out.mutable_data(), data, out.size() * sizeof(Scalar));
  return out;
}

template <typename Matrix>
py::array_t<typename Matrix::Scalar> ToArray(const Matrix& m) {
  static_assert(Matrix::IsRowMajor || Matrix::ColsAtCompileTime == 1);
  return NewArray<typename Matrix::Scalar>(
      {static_cast<py::ssize_t>(m.rows()), static_cast<py::ssize_t>(m.cols())}, m.data());
}

// A read-only view of `m`, kept alive by `owner`.
template <typename Matrix>
py::array View(const Matrix& m, py::handle owner) {
  using Scalar = typename Matrix::Scalar;
  py::array_t<Scalar> view({static_cast<py::ssize_t>(m.rows()), static_cast<py::ssize_t>(m.cols())},
                           m.data(), owner);
  py::detail::array_proxy(view.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return view;
}

py::array_t<float> StackFrames(const std::vector<Vertices>& frames, py::ssize_t vertices) {
  py::array_t<float> out({static_cast<py::ssize_t>(frames.size()), vertices, py::ssize_t{3}});
  float* data = out.mutable_data();
  for (const Vertices& frame : frames) {
    std::memcpy(data, frame.data(), frame.size() * sizeof(float));
    data += frame.size();
  }
  return out;
}

// The first non-finite coordinate of `v` as "vertex i has a non-finite x coordinate (inf)",
// or "" (the client's encoder would refuse it without saying which frame, and after the
// frames in flight were cut off).
std::string NonFinite(const float* data, py::ssize_t vertices) {
  for (py::ssize_t i = 0; i < vertices * 3; ++i) {
    if (!std::isfinite(data[i])) {
      return absl::StrCat("vertex ", i / 3, " has a non-finite ", std::string(1, "xyz"[i % 3]),
                          " coordinate (", data[i], ")");
    }
  }
  return "";
}

double Height(const Vertices& v) {
  return v.rows() == 0 ? 0.0 : static_cast<double>(v.col(1).maxCoeff() - v.col(1).minCoeff());
}

// ---------------------------------------------------------------------------------------
// Meshes

// A rest mesh as the service knows it: the Draco bytes this client encoded, their id, the
// decoded mesh the server works on, and the vertices as the caller gave them.
struct PyMesh {
  std::shared_ptr<const MeshRef> ref;
  Vertices vertices;  // as given (the decoded ones are within the quantisation step)
  int draco_bits = 14;
  std::string path;  // the file it was loaded from, if any

  const std::string& name() const { return ref->name; }
};

std::shared_ptr<PyMesh> EncodeMesh(Vertices vertices, Faces faces, const std::string& name,
                                   int draco_bits) {
  if (draco_bits < 1 || draco_bits > 30) {
    RaiseInvalid(absl::StrCat("draco_bits must be in 1..30, got ", draco_bits),
                 {"draco_bits", std::nullopt, name});
  }
  auto mesh = std::make_shared<PyMesh>();
  absl::StatusOr<MeshRef> ref;
  {
    py::gil_scoped_release release;
    Mesh rest{vertices, std::move(faces)};
    ref = Client::EncodeMesh(rest, name, draco_bits);
  }
  if (!ref.ok()) Raise(ref.status(), {"", std::nullopt, name});
  mesh->ref = std::make_shared<const MeshRef>(*std::move(ref));
  mesh->vertices = std::move(vertices);
  mesh->draco_bits = draco_bits;
  return mesh;
}

// Draco's header: "DRACO", version major, minor, geometry type, encoder method (0:
// sequential, 1: edgebreaker), flags.
constexpr size_t kDracoMethodByte = 8;

// A Mesh from Draco bytes someone else may have encoded. The server cannot tell whether an
// upload's vertex order is the one its frames use; only bytes known to keep the caller's
// order are accepted (docs/python.md, "Uploads go through the client").
std::shared_ptr<PyMesh> MeshFromDraco(const py::bytes& data, const std::string& name,
                                      const std::optional<py::object>& vertices, int draco_bits,
                                      bool trust_vertex_order) {
  std::string bytes = data;
  const ErrorContext context{"data", std::nullopt, name};
  absl::StatusOr<Mesh> decoded;
  {
    py::gil_scoped_release release;
    decoded = DecodeDraco(bytes);
  }
  if (!decoded.ok()) Raise(decoded.status(), context);
  const bool edgebreaker = bytes.size() > kDracoMethodByte && bytes[kDracoMethodByte] == 1;
  std::optional<Vertices> given;
  if (vertices.has_value() && !vertices->is_none()) given = ToVertices(*vertices, "vertices");

  std::string refusal;
  if (trust_vertex_order) {
    // The caller vouches for the order.
  } else if (given.has_value()) {
    // The decoded vertices must be the given ones, row by row, within the quantisation.
    const Vertices& v = *given;
    if (v.rows() != decoded->vertices.rows()) {
      refusal = absl::StrCat("the Draco bytes hold ", decoded->vertices.rows(),
                             " vertices but `vertices` has ", v.rows());
    } else if (v.rows() > 0) {
      const float extent = (v.colwise().maxCoeff() - v.colwise().minCoeff()).maxCoeff();
      Eigen::Index worst = 0;
      const float error = (decoded->vertices - v).rowwise().norm().maxCoeff(&worst);
      // Half a step of 8 bits with margin: a vertex in another place is far off.
      if (!(error <= extent / 256.0f)) {
        refusal = absl::StrCat("decoded vertex ", worst, " is ", error, " away from vertices[",
                               worst, "] (the mesh's extent is ", extent,
                               "): the encoder reordered or moved vertices");
      }
    }
  } else {
    // Bytes this library encoded come back from encoding their decoded mesh (deterministic
    // sequential encoding); anything else is foreign.
    absl::StatusOr<MeshRef> again;
    {
      py::gil_scoped_release release;
      again = Client::EncodeMesh(*decoded, name, draco_bits);
    }
    if (edgebreaker) {
      refusal =
          "the bytes were encoded with Draco's edgebreaker method, which reorders vertices "
          "(draco_encoder does this even at -cl 0)";
    } else if (!again.ok() || again->draco != bytes) {
      refusal =
          absl::StrCat("the bytes were not encoded by rigless (at draco_bits=", draco_bits,
                       "), so nothing shows that their vertex order is the one your frames use");
    }
  }
  if (!refusal.empty()) {
    Raise(absl::InvalidArgumentError(absl::StrCat(
              name, ": refusing foreign Draco bytes: ", refusal,
              ". A server cannot tell an upload's vertex order from its hash, and frames in "
              "another order come back silently wrong. Build the mesh from its vertices "
              "(rigless.Mesh(vertices, faces)), pass the vertices to check against, or "
              "trust_vertex_order=True if you know the order is right.")),
          context);
  }
  auto ref = std::make_shared<MeshRef>();
  ref->name = name;
  ref->id = Sha256Hex(bytes);  // what the server checks the upload against
  ref->draco = std::move(bytes);
  ref->mesh = *std::move(decoded);
  auto mesh = std::make_shared<PyMesh>();
  mesh->vertices = given.has_value() ? *given : ref->mesh.vertices;
  mesh->ref = std::move(ref);
  mesh->draco_bits = draco_bits;
  return mesh;
}

// ---------------------------------------------------------------------------------------
// Characters and motions (what `rigless retarget --source` reads)

struct PyCharacter {
  std::shared_ptr<const Character> character;
  std::string path;
  std::shared_ptr<PyMesh> mesh;  // the rest mesh encoded for upload, on first use
};

std::shared_ptr<PyMesh> CharacterMesh(PyCharacter& c, int draco_bits = 14) {
  if (c.mesh == nullptr || c.mesh->draco_bits != draco_bits) {
    c.mesh = EncodeMesh(c.character->rest.vertices, c.character->rest.faces, c.path, draco_bits);
    c.mesh->path = c.path;
  }
  return c.mesh;
}

std::shared_ptr<PyCharacter> LoadCharacterFile(const fs::path& path, bool drop_held_props,
                                               const std::vector<std::string>& held_prop_bones) {
  CharacterLoadOptions options;
  options.drop_held_props = drop_held_props;
  options.held_prop_bones = held_prop_bones;
  absl::StatusOr<Character> loaded;
  {
    py::gil_scoped_release release;
    loaded = LoadCharacter(path, options);
  }
  auto c = std::make_shared<PyCharacter>();
  c->character = std::make_shared<const Character>(LocalValue(std::move(loaded)));
  c->path = path.string();
  return c;
}

int ClipIndex(const Character& character, const py::object& clip) {
  if (clip.is_none()) {
    if (character.clips.empty()) {
      RaiseInvalid(absl::StrCat(character.name, " has no animation clips"), {"clip"});
    }
    return 0;
  }
  if (py::isinstance<py::int_>(clip)) {
    const int index = clip.cast<int>();
    if (index < 0 || index >= static_cast<int>(character.clips.size())) {
      Raise(absl::OutOfRangeError(absl::StrCat(character.name, " has ", character.clips.size(),
                                               " clips; there is no clip ", index)),
            {"clip"});
    }
    return index;
  }
  const std::string name = py::str(clip);
  const int index = FindClip(character, name);
  if (index < 0) {
    std::string names;
    for (const AnimationClip& c : character.clips) {
      absl::StrAppend(&names, names.empty() ? "" : ", ", "'", c.name, "'");
    }
    Raise(absl::NotFoundError(absl::StrCat(character.name, " has no clip '", name,
                                           "'; its clips: ", names.empty() ? "none" : names)),
          {"clip"});
  }
  return index;
}

// How many frames over `duration_s` and at what rate: exactly the CLI's --frames / --fps.
struct Sampling {
  int count = 1;
  double fps = 30;
};

Sampling FrameCount(std::optional<int> frames, std::optional<double> fps, double duration_s) {
  Sampling s;
  if (fps.has_value()) {
    if (!(*fps > 0) || *fps > 1000) {
      RaiseInvalid(absl::StrCat("fps must be in (0, 1000], got ", *fps), {"fps"});
    }
    s.fps = *fps;
  }
  if (frames.has_value()) {
    if (*frames < 1 || *frames > 100000) {
      RaiseInvalid(absl::StrCat("frames must be 1..100000, got ", *frames), {"frames"});
    }
    s.count = *frames;
    if (!fps.has_value() && s.count > 1 && duration_s > 0) s.fps = (s.count - 1) / duration_s;
  } else {
    s.count = std::max(1, static_cast<int>(duration_s * s.fps) + 1);
  }
  return s;
}

// Frame f of `count` evenly over [start, start + duration] (the CLI's sampling).
double SampleTime(double start, double duration, int f, int count) {
  return start + (count == 1 ? 0.0 : duration * f / (count - 1));
}

// The times (seconds from the clip's start) to sample: `times` as given, else the CLI's.
std::vector<double> SampleTimes(const std::optional<std::vector<double>>& times,
                                std::optional<int> frames, std::optional<double> fps,
                                double duration_s, double* rate) {
  if (!times.has_value()) {
    const Sampling sampling = FrameCount(frames, fps, duration_s);
    *rate = sampling.fps;
    std::vector<double> out;
    for (int f = 0; f < sampling.count; ++f)
      out.push_back(SampleTime(0, duration_s, f, sampling.count));
    return out;
  }
  if (frames.has_value()) RaiseInvalid("give frames or times, not both", {"times"});
  if (times->empty() || times->size() > 100000) {
    RaiseInvalid(absl::StrCat("times must hold 1..100000 values, got ", times->size()), {"times"});
  }
  for (size_t i = 0; i < times->size(); ++i) {
    if (!std::isfinite((*times)[i])) {
      RaiseInvalid(absl::StrCat("times[", i, "] is not finite"), {"times", i});
    }
  }
  *rate = fps.value_or(
      times->size() > 1 && (*times)[1] > (*times)[0] ? 1.0 / ((*times)[1] - (*times)[0]) : 30.0);
  return *times;
}

// A source motion: rest mesh, frames, rate (rigless retarget's LoadSource).
struct PyMotion {
  std::shared_ptr<PyMesh> rest;
  std::vector<Vertices> frames;
  double fps = 30;
  std::string description;
  std::optional<std::string> clip;
  std::shared_ptr<PyCharacter> character;  // when the source is a character file
};

std::shared_ptr<PyMotion> MotionFromCharacter(const std::shared_ptr<PyCharacter>& c,
                                              const py::object& clip, std::optional<int> frames,
                                              std::optional<double> fps,
                                              const std::optional<std::vector<double>>& times) {
  const Character& character = *c->character;
  const int index = ClipIndex(character, clip);
  const AnimationClip& a = character.clips[index];
  auto motion = std::make_shared<PyMotion>();
  const std::vector<double> at = SampleTimes(times, frames, fps, a.duration_s, &motion->fps);
  {
    py::gil_scoped_release release;
    for (const double t : at) motion->frames.push_back(PoseAtTime(character, index, a.start_s + t));
  }
  motion->rest = CharacterMesh(*c);
  motion->clip = a.name;
  motion->character = c;
  motion->description = absl::StrCat(fs::path(c->path).filename().string(), " '", a.name, "'");
  return motion;
}

std::shared_ptr<PyMotion> MotionFromBvh(const fs::path& path, std::optional<int> frames,
                                        std::optional<double> fps,
                                        const std::optional<std::vector<double>>& times) {
  absl::StatusOr<BvhMotion> bvh;
  {
    py::gil_scoped_release release;
    bvh = ReadBvh(path);
  }
  BvhMotion motion_file = LocalValue(std::move(bvh));
  BvhBody body = LocalValue(BuildBvhBody(motion_file));
  const double duration = (motion_file.num_frames() - 1) * motion_file.frame_time;
  auto motion = std::make_shared<PyMotion>();
  const std::vector<double> at = SampleTimes(times, frames, fps, duration, &motion->fps);
  absl::Status status;
  {
    py::gil_scoped_release release;
    for (size_t f = 0; f < at.size() && status.ok(); ++f) {
      const int frame = std::clamp(static_cast<int>(std::lround(at[f] / motion_file.frame_time)), 0,
                                   motion_file.num_frames() - 1);
      absl::StatusOr<Vertices> posed = PoseBvhBody(motion_file, body, frame);
      if (posed.ok()) {
        motion->frames.push_back(*std::move(posed));
      } else {
        status = posed.status();
      }
    }
  }
  if (!status.ok()) Raise(status, {}, true);
  motion->rest = EncodeMesh(body.rest.vertices, body.rest.faces, path.string(), 14);
  motion->rest->path = path.string();
  motion->description = absl::StrCat(path.filename().string(), " (", motion_file.joints.size(),
                                     " joints, body of ", body.bones.size(), " bones)");
  return motion;
}

std::shared_ptr<PyMotion> MotionFromFolder(const fs::path& path,
                                           const std::optional<fs::path>& rest_path) {
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(path)) {
    if (entry.is_regular_file() && IsMeshFile(entry.path())) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    Raise(absl::InvalidArgumentError(absl::StrCat(path.string(), " holds no OBJ/PLY frames")), {},
          true);
  }
  auto motion = std::make_shared<PyMotion>();
  Mesh rest;
  absl::Status status;
  {
    py::gil_scoped_release release;
    absl::StatusOr<Mesh> r = ReadMesh(rest_path.value_or(files.front()));
    if (r.ok()) {
      rest = *std::move(r);
    } else {
      status = r.status();
    }
    for (size_t i = 0; i < files.size() && status.ok(); ++i) {
      absl::StatusOr<Mesh> frame = ReadMesh(files[i]);
      if (!frame.ok()) {
        status = frame.status();
      } else if (frame->num_vertices() != rest.num_vertices()) {
        status = absl::InvalidArgumentError(absl::StrCat(
            "source frame ", i, " (", files[i].filename().string(), ") has ", frame->num_vertices(),
            " vertices; the source rest has ", rest.num_vertices()));
      } else {
        motion->frames.push_back(std::move(frame->vertices));
      }
    }
  }
  if (!status.ok()) Raise(status, {}, true);
  motion->rest = EncodeMesh(rest.vertices, rest.faces, path.string(), 14);
  motion->description = absl::StrCat(path.filename().string(), " (", files.size(), " frames)");
  return motion;
}

std::shared_ptr<PyMesh> LoadMeshFile(const fs::path& path, int draco_bits) {
  absl::StatusOr<Mesh> mesh;
  {
    py::gil_scoped_release release;
    if (IsMeshFile(path)) {
      mesh = ReadMesh(path);
    } else {
      absl::StatusOr<Character> c = LoadCharacter(path);
      mesh = c.ok() ? absl::StatusOr<Mesh>(std::move(c->rest)) : c.status();
    }
  }
  Mesh m = LocalValue(std::move(mesh));
  std::shared_ptr<PyMesh> out =
      EncodeMesh(std::move(m.vertices), std::move(m.faces), path.string(), draco_bits);
  out->path = path.string();
  return out;
}

// ---------------------------------------------------------------------------------------
// Skinning and the skinned representation (what `rigless retarget --out x.glb` writes)

struct PySkinning {
  SparseWeights weights;  // N×top_k, parts in [0, num_parts)
  std::vector<int32_t> dominant;
};

PySkinning SkinningFrom(const v1::GetSkinningResponse& r, const std::string& name) {
  const int n = static_cast<int>(r.vertex_count());
  const int k = static_cast<int>(r.top_k());
  if (k < 1 || r.part_ids_size() != n * k || r.weights_size() != n * k ||
      r.dominant_part_size() != n) {
    Raise(absl::InternalError(absl::StrCat("the server's skinning of ", name, " has ", n,
                                           " vertices × ", k, " influences but ", r.part_ids_size(),
                                           " part ids and ", r.weights_size(), " weights")));
  }
  PySkinning s;
  s.weights.num_parts = static_cast<int>(r.num_parts());
  s.weights.parts.resize(n, k);
  s.weights.weights.resize(n, k);
  for (int i = 0; i < n * k; ++i) {
    s.weights.parts.data()[i] = static_cast<int32_t>(r.part_ids(i));
    s.weights.weights.data()[i] = r.weights(i);
  }
  s.dominant.assign(r.dominant_part().begin(), r.dominant_part().end());
  return s;
}

struct PyPartSkin {
  PartSkin skin;
  Vertices rest;
  Faces faces;
  double max_error = 0;  // of the height, over every frame and vertex
  int worst_frame = 0, worst_vertex = 0;
};

// The target a skin is fitted to and written onto: a character file or a plain mesh.
struct SkinTarget {
  Vertices rest;
  Faces faces;
  std::shared_ptr<const Character> character;  // null for a plain mesh
  std::vector<MeshSource> sources;
  std::string path;  // "" when not from a file
  std::string name;
};

SkinTarget TargetOf(const py::handle& target) {
  SkinTarget t;
  if (py::isinstance<PyCharacter>(target)) {
    const PyCharacter& c = target.cast<const PyCharacter&>();
    t.character = c.character;
    t.rest = c.character->rest.vertices;
    t.faces = c.character->rest.faces;
    t.sources = c.character->sources;
    t.path = c.path;
    t.name = c.path;
  } else if (py::isinstance<PyMesh>(target)) {
    const PyMesh& m = target.cast<const PyMesh&>();
    t.rest = m.vertices;
    t.faces = m.ref->mesh.faces;
    t.path = m.path;
    t.name = m.name();
    t.sources = SourcesForPlainMesh(Mesh{t.rest, t.faces},
                                    t.path.empty() ? t.name : fs::path(t.path).stem().string());
  } else {
    throw py::type_error("target must be a rigless.Character or a rigless.Mesh");
  }
  return t;
}

std::shared_ptr<PyPartSkin> FitSkin(const py::handle& target, const PySkinning& skinning,
                                    const py::object& frames_object, int influences,
                                    const std::vector<std::string>& part_names, double fps) {
  SkinTarget t = TargetOf(target);
  const int n = static_cast<int>(t.rest.rows());
  if (skinning.weights.num_vertices() != n) {
    RaiseInvalid(absl::StrCat("the skinning has ", skinning.weights.num_vertices(),
                              " vertices; target ", t.name, " has ", n),
                 {"skinning", std::nullopt, t.name});
  }
  FloatArray frames = FloatArray::ensure(frames_object);
  if (!frames || frames.ndim() != 3 || frames.shape(1) != n || frames.shape(2) != 3 ||
      frames.shape(0) < 1) {
    PyErr_Clear();
    RaiseInvalid(absl::StrCat("frames must be an F×", n, "×3 array (F ≥ 1) of the target's ",
                              "vertices, got ", frames ? ShapeOf(frames) : "something else"),
                 {"frames", std::nullopt, t.name});
  }
  if (influences < 1 || influences > kMaxInfluences) {
    RaiseInvalid(absl::StrCat("influences must be 1..", kMaxInfluences, ", got ", influences),
                 {"influences"});
  }
  std::vector<Vertices> posed(frames.shape(0));
  for (size_t f = 0; f < posed.size(); ++f) {
    posed[f] = Eigen::Map<const Vertices>(frames.data() + f * n * 3, n, 3);
  }
  std::vector<std::string> taken;
  if (t.character != nullptr) taken = t.character->skeleton.joint_names;
  for (const MeshSource& s : t.sources) taken.push_back(s.node_name);

  auto out = std::make_shared<PyPartSkin>();
  absl::Status status = [&]() -> absl::Status {
    py::gil_scoped_release release;
    const int kept_influences =
        std::min(influences, static_cast<int>(skinning.weights.parts.cols()));
    absl::StatusOr<SparseWeights> kept = KeepTopInfluences(skinning.weights, kept_influences);
    if (!kept.ok()) return kept.status();
    absl::StatusOr<PartCentres> centres = PartWeightedCentres(t.rest, *kept);
    if (!centres.ok()) return centres.status();
    absl::StatusOr<std::unique_ptr<LbsFitter>> fitter = LbsFitter::Create(t.rest, *kept, *centres);
    if (!fitter.ok()) return fitter.status();
    std::vector<PartTransforms> transforms;
    for (size_t f = 0; f < posed.size(); ++f) {
      absl::StatusOr<PartTransforms> fit =
          (*fitter)->Fit(posed[f], transforms.empty() ? nullptr : &transforms.back());
      if (!fit.ok()) {
        return absl::Status(fit.status().code(),
                            absl::StrCat("frame ", f, ": ", fit.status().message()));
      }
      transforms.push_back(*std::move(fit));
    }
    absl::StatusOr<PartSkin> skin =
        BuildPartSkin(Mesh{t.rest, t.faces}, t.character.get(), *kept, *centres, transforms,
                      part_names, taken, fps, kept_influences);
    if (!skin.ok()) return skin.status();
    out->skin = *std::move(skin);
    const double height = Height(t.rest);
    for (size_t f = 0; f < posed.size(); ++f) {
      const Vertices played = PlayPartSkin(Mesh{t.rest, t.faces}, out->skin, static_cast<int>(f));
      Eigen::Index vertex = 0;
      const double e = (played - posed[f]).rowwise().norm().maxCoeff(&vertex) / height;
      if (e > out->max_error) {
        out->max_error = e;
        out->worst_frame = static_cast<int>(f);
        out->worst_vertex = static_cast<int>(vertex);
      }
    }
    return absl::OkStatus();
  }();
  if (!status.ok()) Raise(status, {"", std::nullopt, t.name});
  out->skin.note = absl::StrCat("rigless ", kVersion,
                                " (Python): part transforms recovered from the vertex stream, "
                                "max difference ",
                                out->max_error, " of the height");
  out->rest = std::move(t.rest);
  out->faces = std::move(t.faces);
  return out;
}

py::dict WriteSkinned(const py::handle& target, const PyPartSkin& skin, const fs::path& output) {
  SkinTarget t = TargetOf(target);
  const std::string ext = absl::AsciiStrToLower(output.extension().string());
  if (!IsSkinnedOutputExtension(ext)) {
    RaiseInvalid(absl::StrCat(output.string(), ": unknown extension '", ext, "'; write ",
                              kSkinnedOutputExtensions),
                 {"path"});
  }
  if (t.path.empty()) {
    RaiseInvalid(absl::StrCat("target ", t.name,
                              " was not loaded from a file: write_skinned edits the target's "
                              "own file (load it with rigless.load_character or load_mesh)"),
                 {"target"});
  }
  if (t.rest.rows() != skin.rest.rows()) {
    RaiseInvalid(absl::StrCat("the skin was fitted to ", skin.rest.rows(), " vertices; target ",
                              t.name, " has ", t.rest.rows()),
                 {"skin"});
  }
  SkinnedWriteReport report;
  absl::Status status;
  {
    py::gil_scoped_release release;
    const Mesh plain{t.rest, t.faces};
    status = WriteSkinnedAsset(t.path, t.sources, t.character ? nullptr : &plain, t.character.get(),
                               skin.skin, output, &report);
  }
  if (!status.ok()) Raise(status, {}, true);
  py::dict d;
  d["writer"] = report.writer;
  d["skinned_primitives"] = report.skinned_primitives;
  d["reparented_nodes"] = report.reparented_nodes;
  d["static_primitives"] = report.static_primitives;
  d["unmapped_vertices"] = report.unmapped_vertices;
  d["notes"] = report.notes;
  return d;
}

// ---------------------------------------------------------------------------------------
// The client

struct PyClient {
  std::shared_ptr<Client> client;
  ClientOptions options;
  // The error bound asked of result frames (TransferOptions.output_coding, resolved by the
  // server): a fraction of the target's height in [0, 0.1]; 0 leaves output_coding unset
  // (the server's default bound).
  double output_max_error_of_height = 1e-4;
};

std::string ReadTextFile(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    Raise(absl::NotFoundError(absl::StrCat(what, ": cannot read '", path, "'")), {what}, true);
  }
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// A PEM given as its text or as a path to a file holding it.
std::string PemOrFile(const py::handle& value, const char* what) {
  std::string text = py::isinstance<py::bytes>(value) ? std::string(value.cast<py::bytes>())
                                                      : std::string(py::str(value));
  if (text.find("-----BEGIN") != std::string::npos) return text;
  return ReadTextFile(text, what);
}

std::chrono::milliseconds Seconds(double seconds, const char* what) {
  if (!(seconds > 0) || seconds > 1e7) {
    RaiseInvalid(absl::StrCat(what, " must be a positive number of seconds, got ", seconds),
                 {what});
  }
  return std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000 + 0.5));
}

std::shared_ptr<PyClient> MakeClient(const std::optional<std::string>& address,
                                     const std::optional<std::string>& token, const py::object& tls,
                                     double timeout, double stream_timeout, int max_attempts,
                                     double backoff, double max_backoff, int window, int frame_bits,
                                     double source_max_error_of_height,
                                     double output_max_error_of_height, bool own_connection) {
  ClientOptions o;
  if (address.has_value() && !address->empty()) {
    o.address = *address;
  } else if (const char* env = std::getenv("RIGLESS_SERVER"); env != nullptr && *env != '\0') {
    o.address = env;
  } else {
    RaiseInvalid(
        "no server address: give rigless.Client(\"host:port\") or set RIGLESS_SERVER "
        "(rigless.LocalServer() starts one on this machine)",
        {"address"});
  }
  if (token.has_value()) o.auth_token = *token;
  if (!tls.is_none()) {
    if (py::isinstance<py::bool_>(tls)) {
      o.tls = tls.cast<bool>();
    } else if (py::isinstance<py::dict>(tls)) {
      o.tls = true;
      const py::dict d = tls.cast<py::dict>();
      for (const auto& [key, value] : d) {
        const std::string k = py::str(key);
        if (value.is_none()) continue;
        if (k == "ca" || k == "root_ca") {
          o.tls_root_ca = PemOrFile(value, "tls['ca']");
        } else if (k == "cert") {
          o.tls_client_cert = PemOrFile(value, "tls['cert']");
        } else if (k == "key") {
          o.tls_client_key = PemOrFile(value, "tls['key']");
        } else if (k == "server_name") {
          o.tls_server_name = py::str(value);
        } else {
          RaiseInvalid("tls has an unknown key '" + k + "'; known: ca, cert, key, server_name",
                       {"tls"});
        }
      }
      if (o.tls_client_cert.empty() != o.tls_client_key.empty()) {
        RaiseInvalid("tls needs both 'cert' and 'key' for a client certificate (mTLS)", {"tls"});
      }
    } else {
      throw py::type_error("tls must be None, True or a dict with ca, cert, key, server_name");
    }
  }
  o.call_timeout = Seconds(timeout, "timeout");
  o.stream_timeout = Seconds(stream_timeout, "stream_timeout");
  o.max_attempts = max_attempts;
  if (!(backoff >= 0) || !(max_backoff >= 0)) {
    RaiseInvalid("backoff and max_backoff must be ≥ 0 seconds", {"backoff"});
  }
  o.backoff = std::chrono::milliseconds(static_cast<int64_t>(backoff * 1000 + 0.5));
  o.max_backoff = std::chrono::milliseconds(static_cast<int64_t>(max_backoff * 1000 + 0.5));
  o.window = window;
  o.frame_bits = frame_bits;
  o.source_max_error_of_height = source_max_error_of_height;
  o.own_connection = own_connection;
  if (!(output_max_error_of_height >= 0 && output_max_error_of_height <= 0.1)) {
    RaiseInvalid(absl::StrCat("output_max_error_of_height must be in [0, 0.1], got ",
                              output_max_error_of_height),
                 {"output_max_error_of_height"});
  }
  auto c = std::make_shared<PyClient>();
  c->options = o;
  c->output_max_error_of_height = output_max_error_of_height;
  c->client = std::shared_ptr<Client>(Value(Client::Create(o)).release());
  return c;
}

// A source or target argument: a Mesh, a Character (its rest mesh), a Motion (its rest) or
// a (vertices, faces) pair, encoded here (then named `role`).
std::shared_ptr<PyMesh> MeshArg(const py::handle& object, const char* role) {
  if (py::isinstance<PyMesh>(object)) return object.cast<std::shared_ptr<PyMesh>>();
  if (py::isinstance<PyCharacter>(object)) {
    return CharacterMesh(*object.cast<std::shared_ptr<PyCharacter>>());
  }
  if (py::isinstance<PyMotion>(object)) return object.cast<std::shared_ptr<PyMotion>>()->rest;
  if (py::isinstance<py::tuple>(object) || py::isinstance<py::list>(object)) {
    py::sequence pair = object.cast<py::sequence>();
    if (pair.size() == 2) {
      return EncodeMesh(ToVertices(pair[0], absl::StrCat(role, " vertices"), {role}),
                        ToFaces(pair[1], absl::StrCat(role, " faces")), role, 14);
    }
  }
  throw py::type_error(absl::StrCat(role,
                                    " must be a rigless.Mesh, a rigless.Character, a "
                                    "rigless.Motion or a (vertices, faces) pair, got ",
                                    std::string(py::str(py::type::of(object)))));
}

// `wire`: what a result frame carries, "vertices" or "part-transforms" (posed here).
v1::TransferOptions OptionsOf(const PyClient& c, bool analytic, int refine_iterations,
                              double temporal_smoothing, const std::string& wire = "vertices") {
  if (refine_iterations < 0) {
    RaiseInvalid(absl::StrCat("refine_iterations must be ≥ 0, got ", refine_iterations),
                 {"refine_iterations"});
  }
  if (wire != "vertices" && wire != "part-transforms") {
    RaiseInvalid(absl::StrCat("wire must be 'vertices' or 'part-transforms', got '", wire, "'"),
                 {"wire"});
  }
  v1::TransferOptions options;
  options.set_output(wire == "part-transforms" ? v1::FRAME_OUTPUT_PART_TRANSFORMS
                                               : v1::FRAME_OUTPUT_VERTICES);
  options.set_analytic(analytic);
  options.set_refine_iterations(static_cast<uint32_t>(refine_iterations));
  options.set_temporal_smoothing(static_cast<float>(temporal_smoothing));
  if (c.output_max_error_of_height > 0) {
    options.mutable_output_coding()->set_max_error_of_height(
        static_cast<float>(c.output_max_error_of_height));
  }
  return options;
}

// ---------------------------------------------------------------------------------------
// Streams: rigless::Client::Stream on a thread of its own, frames handed over as they come.

struct StreamJob;
absl::Mutex g_jobs_mutex;
std::vector<std::weak_ptr<StreamJob>> g_jobs
    ABSL_GUARDED_BY(g_jobs_mutex);  // running jobs, for the exit handler

struct StreamJob {
  std::shared_ptr<Client> client;
  std::shared_ptr<const MeshRef> source, target;
  int source_vertices = 0;
  v1::TransferOptions options;
  uint64_t count = 0;
  size_t capacity = 16;  // answered frames held for the caller; then the stream waits

  std::vector<Vertices> array;   // frames given as an array or a sequence
  PyObject* iterator = nullptr;  // or pulled from an iterator (the owner holds the reference)

  // Guards the fields below that the stream's thread and the caller share. No condition
  // variable: absl::Mutex re-evaluates the conditions waited on (Await) at each unlock.
  absl::Mutex mutex;
  std::map<uint64_t, Vertices> pulled;  // iterator frames not answered yet (a resume re-asks)
  uint64_t pulled_next = 0;
  std::deque<std::pair<uint64_t, Vertices>> ready;
  bool finished = false, cancelled = false;
  absl::Status status;
  ErrorContext error_context;        // of a frame the binding refused
  PyObject* python_error = nullptr;  // what the frame iterator raised (owned; GIL)
  StreamStats stats;
  std::thread thread;

  // The writer thread of Client::Stream asks for frame i (in order; again after a resume).
  absl::StatusOr<Vertices> Frame(uint64_t i) {
    {
      absl::MutexLock lock(&mutex);
      if (cancelled) return absl::CancelledError("cancelled by the caller");
      if (iterator == nullptr) return array[i];
      if (auto it = pulled.find(i); it != pulled.end()) return it->second;
    }
    if (_Py_IsFinalizing()) return absl::CancelledError("the interpreter is exiting");
    py::gil_scoped_acquire gil;
    while (true) {
      uint64_t index = 0;
      {
        absl::MutexLock lock(&mutex);
        if (cancelled) return absl::CancelledError("cancelled by the caller");
        if (auto it = pulled.find(i); it != pulled.end()) return it->second;
        index = pulled_next;
      }
      PyObject* source_iterator = iterator;
      Py_INCREF(source_iterator);  // the owner may drop its reference while this runs
      PyObject* item = PyIter_Next(source_iterator);
      Py_DECREF(source_iterator);
      if (item == nullptr) {
        absl::MutexLock lock(&mutex);
        if (PyErr_Occurred()) {
          PyObject *type = nullptr, *value = nullptr, *traceback = nullptr;
          PyErr_Fetch(&type, &value, &traceback);
          PyErr_NormalizeException(&type, &value, &traceback);
          if (traceback != nullptr) PyException_SetTraceback(value, traceback);
          Py_XDECREF(type);
          Py_XDECREF(traceback);
          if (cancelled) {
            Py_XDECREF(value);
          } else {
            Py_XDECREF(python_error);
            python_error = value;
          }
          return absl::CancelledError(
              absl::StrCat("the frame iterator raised an exception at frame ", index));
        }
        error_context = {"frames", index, source->name};
        return absl::InvalidArgumentError(absl::StrCat("the frame iterator ended after ", index,
                                                       " frames; the stream expects ", count,
                                                       " (frame_count)"));
      }
      py::object object = py::reinterpret_steal<py::object>(item);
      Vertices frame;
      try {
        frame = ToVertices(object, absl::StrCat("frame ", index), {"frames", index, source->name});
        if (frame.rows() != source_vertices) {
          RaiseInvalid(absl::StrCat("frame ", index, " has ", frame.rows(), " vertices; source '",
                                    source->name, "' has ", source_vertices),
                       {"frames", index, source->name});
        }
        if (const std::string bad = NonFinite(frame.data(), frame.rows()); !bad.empty()) {
          RaiseInvalid(absl::StrCat("frame ", index, ": ", bad), {"frames", index, source->name});
        }
      } catch (py::error_already_set& e) {
        absl::MutexLock lock(&mutex);
        if (!cancelled) {
          Py_XDECREF(python_error);
          python_error = e.value().inc_ref().ptr();
        }
        return absl::InvalidArgumentError(absl::StrCat("frame ", index, " was refused"));
      }
      absl::MutexLock lock(&mutex);
      pulled.emplace(index, std::move(frame));
      ++pulled_next;
    }
  }

  // The conditions waited on.
  bool MayAnswer() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    return cancelled || ready.size() < capacity;
  }
  bool HasNews() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    return !ready.empty() || finished || cancelled;
  }

  // Client::Stream's callback: frame i answered.
  absl::Status Answered(uint64_t i, Vertices vertices) {
    absl::MutexLock lock(&mutex);
    mutex.Await(absl::Condition(this, &StreamJob::MayAnswer));
    if (cancelled) return absl::CancelledError("cancelled by the caller");
    ready.emplace_back(i, std::move(vertices));
    pulled.erase(pulled.begin(), pulled.upper_bound(i));
    return absl::OkStatus();
  }

  void Cancel() {
    absl::MutexLock lock(&mutex);
    cancelled = true;
    ready.clear();
  }

  // Waits (without the GIL) up to `timeout` for the thread to end.
  bool WaitFinished(std::chrono::milliseconds timeout) {
    absl::MutexLock lock(&mutex);
    return mutex.AwaitWithTimeout(absl::Condition(&finished), absl::FromChrono(timeout));
  }
};

std::shared_ptr<StreamJob> StartJob(PyClient& c, const std::shared_ptr<PyMesh>& source,
                                    const std::shared_ptr<PyMesh>& target, const py::object& frames,
                                    const std::optional<uint64_t>& frame_count,
                                    v1::TransferOptions options, size_t capacity,
                                    py::object* iterator_owner) {
  auto job = std::make_shared<StreamJob>();
  job->client = c.client;
  job->source = source->ref;
  job->target = target->ref;
  job->source_vertices = source->ref->mesh.num_vertices();
  job->options = std::move(options);
  job->capacity = std::max<size_t>(capacity, 1);
  const int n = job->source_vertices;
  const std::string& name = source->name();
  auto check_count = [&](uint64_t given) {
    if (frame_count.has_value() && *frame_count != given) {
      RaiseInvalid(
          absl::StrCat("frame_count is ", *frame_count, " but there are ", given, " frames"),
          {"frame_count"});
    }
    return given;
  };
  const bool array_like = py::isinstance<py::array>(frames) || py::hasattr(frames, "__array__");
  if (array_like) {
    FloatArray a = FloatArray::ensure(frames);
    if (!a || a.ndim() != 3 || a.shape(1) != n || a.shape(2) != 3) {
      PyErr_Clear();
      RaiseInvalid(absl::StrCat("frames must be an F×", n, "×3 array (source '", name, "' has ", n,
                                " vertices), got ", a ? ShapeOf(a) : "something else"),
                   {"frames", std::nullopt, name});
    }
    job->count = check_count(static_cast<uint64_t>(a.shape(0)));
    job->array.resize(job->count);
    for (uint64_t f = 0; f < job->count; ++f) {
      job->array[f] = Eigen::Map<const Vertices>(a.data() + f * n * 3, n, 3);
      if (const std::string bad = NonFinite(job->array[f].data(), n); !bad.empty()) {
        RaiseInvalid(absl::StrCat("frame ", f, ": ", bad), {"frames", f, name});
      }
    }
  } else if (py::isinstance<py::list>(frames) || py::isinstance<py::tuple>(frames) ||
             (!frame_count.has_value() && !py::hasattr(frames, "__len__"))) {
    // A sequence, or an iterator of unknown length: every frame now.
    py::list items = py::list(frames);
    job->count = check_count(items.size());
    job->array.resize(job->count);
    for (uint64_t f = 0; f < job->count; ++f) {
      const ErrorContext context{"frames", f, name};
      job->array[f] = ToVertices(items[f], absl::StrCat("frame ", f), context);
      if (job->array[f].rows() != n) {
        RaiseInvalid(absl::StrCat("frame ", f, " has ", job->array[f].rows(), " vertices; source '",
                                  name, "' has ", n),
                     context);
      }
      if (const std::string bad = NonFinite(job->array[f].data(), n); !bad.empty()) {
        RaiseInvalid(absl::StrCat("frame ", f, ": ", bad), context);
      }
    }
  } else {
    // An iterable of known length (frame_count, or len()): pulled as the stream needs them.
    job->count = frame_count.has_value() ? *frame_count : py::len(frames);
    *iterator_owner = py::iter(frames);
    job->iterator = iterator_owner->ptr();
  }
  std::shared_ptr<StreamJob> self = job;
  job->thread = std::thread([self] {
    StreamStats stats;
    absl::Status status = self->client->Stream(
        *self->source, *self->target, {self->count, [self](uint64_t i) { return self->Frame(i); }},
        self->options, [self](uint64_t i, Vertices v) { return self->Answered(i, std::move(v)); },
        &stats);
    absl::MutexLock lock(&self->mutex);
    self->finished = true;
    self->status = std::move(status);
    self->stats = std::move(stats);
  });
  {
    absl::MutexLock lock(&g_jobs_mutex);
    g_jobs.erase(std::remove_if(g_jobs.begin(), g_jobs.end(),
                                [](const std::weak_ptr<StreamJob>& j) { return j.expired(); }),
                 g_jobs.end());
    g_jobs.push_back(job);
  }
  return job;
}

// Stops a job for good (GIL held): cancelled, its Python objects dropped, its thread joined
// when it ends within a moment, else left to end on its own (it holds what it uses). A
// network call in progress ends at its next frame or attempt, not at once: Client::Stream
// has no way to be interrupted from outside.
void Shutdown(StreamJob& job) {
  job.Cancel();
  {
    absl::MutexLock lock(&job.mutex);
    Py_XDECREF(job.python_error);
    job.python_error = nullptr;
  }
  if (!job.thread.joinable()) return;
  bool finished = false;
  {
    py::gil_scoped_release release;
    finished = job.WaitFinished(std::chrono::milliseconds(200));
  }
  if (finished) {
    py::gil_scoped_release release;
    job.thread.join();
  } else {
    job.thread.detach();
  }
}

py::dict StatsDict(const StreamStats& s) {
  py::dict d;
  d["frames"] = s.frames;
  d["resumes"] = s.resumes;
  d["reuploads"] = s.reuploads;
  d["bytes_sent"] = s.bytes_sent;
  d["bytes_received"] = s.bytes_received;
  d["replicas"] = s.replicas;
  return d;
}

struct PyStream {
  std::shared_ptr<StreamJob> job;
  py::object iterator;  // owns the frame iterator (job->iterator borrows it)
  uint64_t consumed = 0;
  int target_vertices = 0;

  ~PyStream() {
    if (job != nullptr) Shutdown(*job);
  }

  // Raises the job's error (GIL held); only after it finished with one.
  [[noreturn]] void RaiseFailure() {
    PyObject* error = nullptr;
    absl::Status status;
    ErrorContext context;
    {
      absl::MutexLock lock(&job->mutex);
      error = job->python_error;
      job->python_error = nullptr;
      status = job->status;
      context = job->error_context;
    }
    if (error != nullptr) {
      PyErr_SetObject(reinterpret_cast<PyObject*>(Py_TYPE(error)), error);
      Py_DECREF(error);
      throw py::error_already_set();
    }
    Raise(status, context);
  }

  [[noreturn]] void RaiseCancelled() {
    Raise(absl::CancelledError(
        absl::StrCat("stream cancelled after ", consumed, " of ", job->count, " frames")));
  }

  // The next answered frame, waiting for it (GIL released, Ctrl-C honoured); nullopt at the
  // end of a successful stream.
  std::optional<std::pair<uint64_t, Vertices>> Next() {
    while (true) {
      std::optional<std::pair<uint64_t, Vertices>> item;
      bool finished = false, cancelled = false;
      {
        py::gil_scoped_release release;
        absl::MutexLock lock(&job->mutex);
        job->mutex.AwaitWithTimeout(absl::Condition(job.get(), &StreamJob::HasNews),
                                    absl::Milliseconds(100));
        cancelled = job->cancelled;
        if (!cancelled && !job->ready.empty()) {
          item = std::move(job->ready.front());
          job->ready.pop_front();
        }
        finished = job->finished;
      }
      if (cancelled) RaiseCancelled();
      if (item.has_value()) {
        ++consumed;
        return item;
      }
      if (finished) {
        bool ok = false;
        {
          absl::MutexLock lock(&job->mutex);
          ok = job->status.ok();
        }
        if (ok) return std::nullopt;
        RaiseFailure();
      }
      if (PyErr_CheckSignals() != 0) {
        job->Cancel();
        throw py::error_already_set();
      }
    }
  }

  py::list Poll(std::optional<size_t> max_frames) {
    py::list out;
    std::deque<std::pair<uint64_t, Vertices>> taken;
    bool failed = false, cancelled = false;
    {
      absl::MutexLock lock(&job->mutex);
      cancelled = job->cancelled;
      const size_t n = std::min(job->ready.size(), max_frames.value_or(job->ready.size()));
      for (size_t k = 0; k < n; ++k) {
        taken.push_back(std::move(job->ready.front()));
        job->ready.pop_front();
      }
      failed = job->finished && !job->status.ok() && job->ready.empty();
    }
    if (cancelled) RaiseCancelled();
    for (auto& [index, vertices] : taken) {
      ++consumed;
      out.append(py::make_tuple(index, ToArray(vertices)));
    }
    if (failed && taken.empty()) RaiseFailure();
    return out;
  }
};

// ---------------------------------------------------------------------------------------
// The module

py::array_t<float> Retarget(PyClient& c, const py::object& source, const py::object& frames,
                            const py::object& target, std::optional<uint64_t> frame_count,
                            bool analytic, int refine_iterations, double temporal_smoothing,
                            const std::string& wire, const py::object& progress) {
  std::shared_ptr<PyMesh> s = MeshArg(source, "source");
  std::shared_ptr<PyMesh> t = MeshArg(target, "target");
  PyStream stream;
  stream.job = StartJob(c, s, t, frames, frame_count,
                        OptionsOf(c, analytic, refine_iterations, temporal_smoothing, wire), 64,
                        &stream.iterator);
  const py::ssize_t n = t->ref->mesh.num_vertices();
  py::array_t<float> out({static_cast<py::ssize_t>(stream.job->count), n, py::ssize_t{3}});
  float* data = out.mutable_data();
  while (std::optional<std::pair<uint64_t, Vertices>> item = stream.Next()) {
    std::memcpy(data + item->first * n * 3, item->second.data(), n * 3 * sizeof(float));
    if (!progress.is_none()) progress(stream.consumed, stream.job->count);
  }
  return out;
}

void DefineModule(py::module_& m) {
  m.doc() = "The C++ half of the rigless package: import `rigless`, not this (docs/python.md).";
  m.attr("__version__") = kVersion;

  py::class_<PyMesh, std::shared_ptr<PyMesh>>(m, "Mesh", R"doc(
A rest mesh as the rigless service knows it.

Built from vertices (float32 N×3, any numeric array is converted) and triangles (integer
M×3, counter-clockwise), it is Draco-encoded at once by the client library's
order-preserving sequential encoder and named by the SHA-256 of those bytes (`id`). Uploads
happen when a call needs the mesh and the server lacks it. Build a Mesh once and pass it to
every call: encoding is the costly part.

Frames you send must list vertices in exactly this order. That is why meshes are only ever
encoded here: see Mesh.from_draco.
)doc")
      .def(py::init([](const py::object& vertices, const py::object& faces, const std::string& name,
                       int draco_bits) {
             return EncodeMesh(ToVertices(vertices, "vertices", {"vertices", std::nullopt, name}),
                               ToFaces(faces, "faces"), name, draco_bits);
           }),
           py::arg("vertices"), py::arg("faces"), py::arg("name") = "mesh",
           py::arg("draco_bits") = 14,
           "Encodes `vertices` (N×3) and `faces` (M×3) for upload. `name` appears in the "
           "server's messages; `draco_bits` (1..30, default 14) is the position quantisation "
           "(error ≤ largest extent / 2**bits).")
      .def_static("from_draco", &MeshFromDraco, py::arg("data"), py::arg("name") = "mesh",
                  py::kw_only(), py::arg("vertices") = py::none(), py::arg("draco_bits") = 14,
                  py::arg("trust_vertex_order") = false, R"doc(
A Mesh from Draco bytes, refused unless they are known to keep your vertex order.

The server names an upload by its hash and cannot tell whether its vertex order is the one
your frames use; Debian's `draco_encoder` reorders vertices even at `-cl 0`, and the server
then silently returns vertices in the wrong order. Accepted are: bytes this library encoded
(recognised by re-encoding them at `draco_bits`), bytes whose decoded vertices match
`vertices` row by row, or anything with `trust_vertex_order=True`. Otherwise raises
rigless.InvalidArgumentError (field 'data').
)doc")
      .def_property_readonly(
          "id", [](const PyMesh& m) { return m.ref->id; },
          "Content id: lower-case hex SHA-256 of the Draco bytes.")
      .def_property_readonly("name", &PyMesh::name, "The name in the server's messages.")
      .def_property_readonly(
          "path",
          [](const PyMesh& m) { return m.path.empty() ? py::object(py::none()) : py::str(m.path); },
          "The file it was loaded from (load_mesh), else None.")
      .def_property_readonly(
          "vertices",
          [](py::object self) { return View(self.cast<const PyMesh&>().vertices, self); },
          "N×3 float32 as given (read-only).")
      .def_property_readonly(
          "decoded_vertices",
          [](py::object self) { return View(self.cast<const PyMesh&>().ref->mesh.vertices, self); },
          "N×3 float32 as the server decodes them (within the quantisation step).")
      .def_property_readonly(
          "faces",
          [](py::object self) { return View(self.cast<const PyMesh&>().ref->mesh.faces, self); },
          "M×3 int32 triangles (read-only).")
      .def_property_readonly(
          "draco", [](const PyMesh& m) { return py::bytes(m.ref->draco); },
          "The upload bytes (order-preserving sequential Draco).")
      .def_property_readonly("draco_bits", [](const PyMesh& m) { return m.draco_bits; })
      .def_property_readonly("num_vertices", [](const PyMesh& m) { return m.vertices.rows(); })
      .def_property_readonly("num_faces", [](const PyMesh& m) { return m.ref->mesh.num_faces(); })
      .def_property_readonly(
          "height", [](const PyMesh& m) { return Height(m.vertices); },
          "Y extent: the unit of the service's error bounds.")
      .def("__repr__", [](const PyMesh& m) {
        return absl::StrCat("rigless.Mesh('", m.name(), "', ", m.vertices.rows(), " vertices, ",
                            m.ref->mesh.num_faces(), " faces, id ", m.ref->id.substr(0, 12), ")");
      });

  py::class_<AnimationClip>(m, "Clip", "An animation clip of a Character.")
      .def_readonly("name", &AnimationClip::name)
      .def_readonly("start", &AnimationClip::start_s, "Time of the first key, seconds.")
      .def_readonly("duration", &AnimationClip::duration_s, "Seconds from first to last key.")
      .def("__repr__", [](const AnimationClip& c) {
        return absl::StrCat("rigless.Clip('", c.name, "', start ", c.start_s, " s, duration ",
                            c.duration_s, " s)");
      });

  py::class_<PyMotion, std::shared_ptr<PyMotion>>(m, "Motion", R"doc(
A source animation: its rest mesh and its frames, as `rigless retarget --source` reads them.
)doc")
      .def_property_readonly(
          "rest", [](const PyMotion& mo) { return mo.rest; },
          "The source's rest mesh (what the frames pose).")
      .def_property_readonly(
          "frames",
          [](const PyMotion& mo) {
            return StackFrames(mo.frames, mo.rest->ref->mesh.num_vertices());
          },
          "F×N×3 float32 posed source vertices, in the rest's vertex order (a new array).")
      .def_readonly("fps", &PyMotion::fps, "Frames per second of `frames`.")
      .def_readonly("description", &PyMotion::description)
      .def_readonly("clip", &PyMotion::clip, "The clip's name for a character source, else None.")
      .def_readonly("character", &PyMotion::character,
                    "The Character for a character source, else None.")
      .def("__len__", [](const PyMotion& mo) { return mo.frames.size(); })
      .def("__repr__", [](const PyMotion& mo) {
        return absl::StrCat("rigless.Motion(", mo.description, ", ", mo.frames.size(),
                            " frames at ", mo.fps, " fps)");
      });

  py::class_<PyCharacter, std::shared_ptr<PyCharacter>>(m, "Character", R"doc(
A skinned, animated character file (glTF/GLB, FBX, COLLADA, .x, ...) as rigless loads it:
every mesh merged into one rest mesh (seams merged, held props left out), its skeleton and
its clips. Returned by rigless.load_character.
)doc")
      .def_property_readonly("name", [](const PyCharacter& c) { return c.character->name; })
      .def_readonly("path", &PyCharacter::path)
      .def_property_readonly(
          "vertices",
          [](py::object self) {
            return View(self.cast<const PyCharacter&>().character->rest.vertices, self);
          },
          "Rest vertices, N×3 float32 (world space of the file, +Y up for the shared assets).")
      .def_property_readonly(
          "faces",
          [](py::object self) {
            return View(self.cast<const PyCharacter&>().character->rest.faces, self);
          },
          "M×3 int32 triangles of the rest mesh.")
      .def_property_readonly(
          "height", [](const PyCharacter& c) { return Height(c.character->rest.vertices); })
      .def_property_readonly(
          "mesh", [](PyCharacter& c) { return CharacterMesh(c); },
          "The rest mesh encoded for upload (a Mesh named by the path; cached).")
      .def_property_readonly(
          "clips", [](const PyCharacter& c) { return c.character->clips; },
          "The clips, in file order (list of Clip).")
      .def_property_readonly("clip_names",
                             [](const PyCharacter& c) {
                               std::vector<std::string> names;
                               for (const auto& clip : c.character->clips)
                                 names.push_back(clip.name);
                               return names;
                             })
      .def_property_readonly("joint_names",
                             [](const PyCharacter& c) { return c.character->skeleton.joint_names; })
      .def_property_readonly(
          "parents",
          [](const PyCharacter& c) {
            const std::vector<int>& p = c.character->skeleton.parents;
            std::vector<int32_t> parents(p.begin(), p.end());
            return NewArray<int32_t>({static_cast<py::ssize_t>(parents.size())}, parents.data());
          },
          "Parent joint per joint (-1: root), int32.")
      .def_property_readonly(
          "weights",
          [](const PyCharacter& c) {
            const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> w =
                c.character->weights;
            return ToArray(w);
          },
          "N×J skinning weights of the file's own skeleton.")
      .def_property_readonly(
          "report",
          [](const PyCharacter& c) {
            const CharacterLoadReport& r = c.character->report;
            py::dict d;
            d["source_vertices"] = r.source_vertices;
            d["dropped_prop_vertices"] = r.dropped_prop_vertices;
            d["merged_vertices"] = r.merged_vertices;
            d["dropped_faces"] = r.dropped_faces;
            d["kept_meshes"] = r.kept_meshes;
            d["dropped_meshes"] = r.dropped_meshes;
            return d;
          },
          "What the loader kept, merged and dropped.")
      .def(
          "clip",
          [](const PyCharacter& c, const py::object& clip) {
            return c.character->clips[ClipIndex(*c.character, clip)];
          },
          py::arg("clip"),
          "The Clip of that name or index (rigless.NotFoundError lists the names).")
      .def(
          "pose",
          [](const PyCharacter& c, const py::object& clip, double time) {
            const int index = ClipIndex(*c.character, clip);
            Vertices posed;
            {
              py::gil_scoped_release release;
              posed = PoseAtTime(*c.character, index, time);
            }
            return ToArray(posed);
          },
          py::arg("clip"), py::arg("time"),
          "N×3 vertices of `clip` (name or index) at `time` seconds of the file's clock.")
      .def("sample", &MotionFromCharacter, py::arg("clip") = py::none(), py::kw_only(),
           py::arg("frames") = py::none(), py::arg("fps") = py::none(),
           py::arg("times") = py::none(), R"doc(
A Motion of `clip` (name or index; default the first), sampled as `rigless retarget` does:
`frames` evenly over the clip, or with only `fps` (default 30) duration·fps + 1 frames; or at
the given `times` (seconds from the clip's first key; clamped to the clip).
)doc")
      .def("__repr__", [](const PyCharacter& c) {
        return absl::StrCat("rigless.Character('", c.path, "', ", c.character->rest.num_vertices(),
                            " vertices, ", c.character->skeleton.num_joints(), " joints, ",
                            c.character->clips.size(), " clips)");
      });

  py::class_<PySkinning>(m, "Skinning", R"doc(
The server's predicted skinning of a mesh (Client.skinning): per vertex, its `top_k`
largest part weights.
)doc")
      .def_property_readonly(
          "weights", [](const PySkinning& s) { return ToArray(s.weights.weights); },
          "N×top_k float32, rows sum to 1, largest first.")
      .def_property_readonly(
          "parts", [](const PySkinning& s) { return ToArray(s.weights.parts); },
          "N×top_k int32 part ids in [0, num_parts).")
      .def_property_readonly(
          "dominant_part",
          [](const PySkinning& s) {
            return NewArray<int32_t>({static_cast<py::ssize_t>(s.dominant.size())},
                                     s.dominant.data());
          },
          "N int32: the most weighted part of each vertex.")
      .def_property_readonly("num_parts", [](const PySkinning& s) { return s.weights.num_parts; })
      .def_property_readonly("top_k", [](const PySkinning& s) { return s.weights.parts.cols(); })
      .def_property_readonly("num_vertices",
                             [](const PySkinning& s) { return s.weights.num_vertices(); })
      .def(
          "__iter__",
          [](const PySkinning& s) {
            return py::iter(py::make_tuple(ToArray(s.weights.weights), ToArray(s.weights.parts)));
          },
          "`weights, parts = client.skinning(mesh)`.")
      .def("__repr__", [](const PySkinning& s) {
        return absl::StrCat("rigless.Skinning(", s.weights.num_vertices(), " vertices, top ",
                            s.weights.parts.cols(), " of ", s.weights.num_parts, " parts)");
      });

  py::class_<PyPartSkin, std::shared_ptr<PyPartSkin>>(m, "PartSkin", R"doc(
The skinned representation of a retarget (rigless.fit_skin): one joint per used part at
the part's centre, per-vertex joint influences, and per frame each joint's rotation and
position, all in the target's world space and units. A joint's pose at frame f maps a
rest point p to R_f (p - joint_rest) + translations[f].
)doc")
      .def_property_readonly(
          "joint_names", [](const PyPartSkin& s) { return s.skin.joint_names; },
          "Part names of the model (ModelConfig part_names), else part_<k>.")
      .def_property_readonly(
          "joint_parts",
          [](const PyPartSkin& s) {
            std::vector<int32_t> p(s.skin.joint_part.begin(), s.skin.joint_part.end());
            return NewArray<int32_t>({static_cast<py::ssize_t>(p.size())}, p.data());
          },
          "Part id of each joint.")
      .def_property_readonly(
          "joint_rest",
          [](const PyPartSkin& s) {
            py::array_t<float> out({static_cast<py::ssize_t>(s.skin.num_joints()), py::ssize_t{3}});
            for (int j = 0; j < s.skin.num_joints(); ++j) {
              std::memcpy(out.mutable_data(j, 0), s.skin.joint_rest[j].data(), 3 * sizeof(float));
            }
            return out;
          },
          "J×3 rest positions (part centres).")
      .def_property_readonly("influences", [](const PyPartSkin& s) { return s.skin.influences; })
      .def_property_readonly(
          "vertex_joints", [](const PyPartSkin& s) { return ToArray(s.skin.vertex_joints); },
          "N×influences int32 joint indices, largest weight first.")
      .def_property_readonly(
          "vertex_weights", [](const PyPartSkin& s) { return ToArray(s.skin.vertex_weights); },
          "N×influences float32 weights (rows sum to 1; unused slots 0).")
      .def_property_readonly(
          "rotations",
          [](const PyPartSkin& s) {
            const py::ssize_t f = s.skin.num_frames(), j = s.skin.num_joints();
            py::array_t<float> out({f, j, py::ssize_t{4}});
            for (py::ssize_t a = 0; a < f; ++a) {
              for (py::ssize_t b = 0; b < j; ++b) {
                const Eigen::Quaternionf& q = s.skin.rotations[a][b];
                float* o = out.mutable_data(a, b, 0);
                o[0] = q.w(), o[1] = q.x(), o[2] = q.y(), o[3] = q.z();
              }
            }
            return out;
          },
          "F×J×4 float32 unit quaternions (w, x, y, z), sign-continuous over frames.")
      .def_property_readonly(
          "translations",
          [](const PyPartSkin& s) {
            const py::ssize_t f = s.skin.num_frames(), j = s.skin.num_joints();
            py::array_t<float> out({f, j, py::ssize_t{3}});
            for (py::ssize_t a = 0; a < f; ++a) {
              for (py::ssize_t b = 0; b < j; ++b) {
                std::memcpy(out.mutable_data(a, b, 0), s.skin.translations[a][b].data(),
                            3 * sizeof(float));
              }
            }
            return out;
          },
          "F×J×3 float32 joint positions per frame (C_k + t_k).")
      .def_property_readonly(
          "joint_of_bone", [](const PyPartSkin& s) { return s.skin.joint_of_bone; },
          "Per bone of the target's own skeleton: the joint its pieces follow.")
      .def_property_readonly("fps", [](const PyPartSkin& s) { return s.skin.frames_per_second; })
      .def_property_readonly("num_frames", [](const PyPartSkin& s) { return s.skin.num_frames(); })
      .def_property_readonly("num_joints", [](const PyPartSkin& s) { return s.skin.num_joints(); })
      .def_readonly("max_error", &PyPartSkin::max_error,
                    "Largest distance of the skin's playback from the frames it was fitted to, "
                    "as a fraction of the target's height.")
      .def_readonly("worst_frame", &PyPartSkin::worst_frame)
      .def_readonly("worst_vertex", &PyPartSkin::worst_vertex)
      .def(
          "play",
          [](const PyPartSkin& s, int frame) {
            if (frame < 0 || frame >= s.skin.num_frames()) {
              Raise(absl::OutOfRangeError(absl::StrCat("frame ", frame, " of a skin with ",
                                                       s.skin.num_frames(), " frames")),
                    {"frame"});
            }
            return ToArray(PlayPartSkin(Mesh{s.rest, s.faces}, s.skin, frame));
          },
          py::arg("frame"), "N×3 vertices the skin plays at `frame` (what a skinned file shows).")
      .def("__repr__", [](const PyPartSkin& s) {
        return absl::StrCat("rigless.PartSkin(", s.skin.num_joints(), " joints, ",
                            s.skin.influences, " influences, ", s.skin.num_frames(),
                            " frames, max error ", s.max_error, " of the height)");
      });

  py::class_<v1::ModelInfo>(m, "ModelInfo", "What model and limits a server serves with.")
      .def_property_readonly("server_version", &v1::ModelInfo::server_version)
      .def_property_readonly("weights_format", &v1::ModelInfo::weights_format)
      .def_property_readonly("weights_sha256", &v1::ModelInfo::weights_sha256)
      .def_property_readonly("config_json", &v1::ModelInfo::model_config_json)
      .def_property_readonly(
          "config",
          [](const v1::ModelInfo& i) {
            return py::module_::import("json").attr("loads")(i.model_config_json());
          },
          "Every hyper-parameter of the model (docs/weights-format.md), as a dict.")
      .def_property_readonly(
          "part_names",
          [](const v1::ModelInfo& i) {
            py::object config = py::module_::import("json").attr("loads")(i.model_config_json());
            std::vector<std::string> names;
            if (py::isinstance<py::dict>(config) && config.contains("part_names")) {
              for (py::handle name : config["part_names"]) {
                names.push_back(py::isinstance<py::str>(name) ? name.cast<std::string>() : "");
              }
            }
            return names;
          },
          "The model's part names (ModelConfig part_names), empty when it has none.")
      .def_property_readonly("num_parts", &v1::ModelInfo::num_parts)
      .def_property_readonly("proxy_face_budget", &v1::ModelInfo::proxy_face_budget)
      .def_property_readonly("replica", &v1::ModelInfo::replica)
      .def_property_readonly(
          "limits",
          [](const v1::ModelInfo& i) {
            py::dict d;
            d["max_vertices"] = i.limits().max_vertices();
            d["max_faces"] = i.limits().max_faces();
            d["max_upload_bytes"] = i.limits().max_upload_bytes();
            d["max_frames_per_stream"] = i.limits().max_frames_per_stream();
            d["max_concurrent_streams"] = i.limits().max_concurrent_streams();
            return d;
          },
          "max_vertices, max_faces, max_upload_bytes, max_frames_per_stream, "
          "max_concurrent_streams.")
      .def("__repr__", [](const v1::ModelInfo& i) {
        return absl::StrCat("rigless.ModelInfo(server ", i.server_version(), ", weights ",
                            i.weights_sha256().substr(0, 12), ", ", i.num_parts(),
                            " parts, replica '", i.replica(), "')");
      });

  py::class_<PyStream, std::shared_ptr<PyStream>>(m, "Stream", R"doc(
A running retarget (Client.stream): iterate for (index, vertices) in order, each frame
exactly once, while the server works (the C++ client resumes a broken stream on its own).
At most `buffer` answered frames wait for you; then the stream waits too. Leaving the
loop early (or cancel()) stops the stream.
)doc")
      .def("__iter__", [](py::object self) { return self; })
      .def("__next__",
           [](PyStream& s) {
             std::optional<std::pair<uint64_t, Vertices>> item = s.Next();
             if (!item.has_value()) throw py::stop_iteration();
             return py::make_tuple(item->first, ToArray(item->second));
           })
      .def("poll", &PyStream::Poll, py::arg("max_frames") = py::none(), R"doc(
The answered frames ready now, without waiting: a list of (index, vertices), possibly empty
(for event loops: Blender's timers). Raises the stream's error once it failed and every
frame before the failure was taken.
)doc")
      .def(
          "cancel", [](PyStream& s) { s.job->Cancel(); },
          "Stops the stream now: frames not taken are dropped and later iteration raises "
          "rigless.CancelledError. The network call ends at its next frame or retry.")
      .def(
          "close", [](PyStream& s) { Shutdown(*s.job); },
          "cancel() and wait briefly for the call to end.")
      .def("__enter__", [](py::object self) { return self; })
      .def("__exit__", [](PyStream& s, py::args) { Shutdown(*s.job); })
      .def_property_readonly("frame_count", [](const PyStream& s) { return s.job->count; })
      .def_property_readonly(
          "frames_received", [](const PyStream& s) { return s.consumed; }, "Frames taken so far.")
      .def_property_readonly(
          "running",
          [](const PyStream& s) {
            absl::MutexLock lock(&s.job->mutex);
            return !s.job->finished && !s.job->cancelled;
          },
          "True until the call has ended (or was cancelled).")
      .def_property_readonly(
          "done",
          [](const PyStream& s) {
            absl::MutexLock lock(&s.job->mutex);
            return s.job->finished && s.job->status.ok() && s.job->ready.empty();
          },
          "The stream succeeded and every frame was taken (a failed one raises from poll() "
          "or iteration instead).")
      .def_property_readonly("cancelled",
                             [](const PyStream& s) {
                               absl::MutexLock lock(&s.job->mutex);
                               return s.job->cancelled;
                             })
      .def_property_readonly(
          "stats",
          [](const PyStream& s) {
            absl::MutexLock lock(&s.job->mutex);
            return StatsDict(s.job->stats);
          },
          "frames, resumes, reuploads, bytes_sent, bytes_received, replicas (complete once "
          "the stream ended).");

  py::class_<PyClient, std::shared_ptr<PyClient>>(m, "Client", R"doc(
A connection to a rigless server (or a proxy in front of several): the C++ client library.

Meshes are uploaded only when the server lacks them; every call has a deadline; NOT_FOUND,
UNAVAILABLE and QUEUE_FULL are retried with jittered backoff (never sooner than the
server's hint); a broken stream resumes from the first unanswered frame. Network calls
release the GIL. Errors are rigless.Error subclasses carrying the server's ErrorDetail
(reason, field, frame, limit). Safe to share between threads.
)doc")
      .def(py::init(&MakeClient), py::arg("address") = py::none(), py::arg("token") = py::none(),
           py::arg("tls") = py::none(), py::kw_only(), py::arg("timeout") = 60.0,
           py::arg("stream_timeout") = 3600.0, py::arg("max_attempts") = 12,
           py::arg("backoff") = 0.05, py::arg("max_backoff") = 2.0, py::arg("window") = 4,
           py::arg("frame_bits") = 16, py::arg("source_max_error_of_height") = 0.0,
           py::arg("output_max_error_of_height") = 1e-4, py::arg("own_connection") = false,
           R"doc(
`address` is host:port (default $RIGLESS_SERVER). `token`: bearer token. `tls`: None (plain),
True (system roots) or a dict with 'ca', 'cert', 'key' (PEM text or file paths) and
'server_name'. Timeouts are seconds per call and per stream; max_attempts, backoff and
max_backoff (seconds) shape the retries; window = frames in flight; frame_bits and
source_max_error_of_height set the source frames' quantisation, output_max_error_of_height
the results' (fraction of the target's height). Nothing connects until the first call.
)doc")
      .def_property_readonly("address", [](const PyClient& c) { return c.options.address; })
      .def(
          "health",
          [](PyClient& c, double timeout) {
            const std::chrono::milliseconds t = Seconds(timeout, "timeout");
            absl::StatusOr<std::string> status;
            {
              py::gil_scoped_release release;
              status = c.client->Health(t);
            }
            return Value(std::move(status));
          },
          py::arg("timeout") = 5.0,
          "grpc.health.v1 status: 'SERVING', 'NOT_SERVING', ... Raises "
          "rigless.UnavailableError when nothing answers at the address.")
      .def(
          "model_info",
          [](PyClient& c) {
            absl::StatusOr<v1::ModelInfo> info;
            {
              py::gil_scoped_release release;
              info = c.client->ModelInfo();
            }
            return Value(std::move(info));
          },
          "The server's ModelInfo: version, weights, part names, limits.")
      .def(
          "upload",
          [](PyClient& c, const py::args& meshes) {
            std::vector<std::shared_ptr<PyMesh>> held;
            std::vector<const MeshRef*> refs;
            for (const py::handle& mesh : meshes) {
              held.push_back(MeshArg(mesh, "mesh"));
              refs.push_back(held.back()->ref.get());
            }
            if (refs.empty()) return 0;
            absl::StatusOr<int> uploaded;
            {
              py::gil_scoped_release release;
              uploaded = c.client->EnsureMeshes(refs, refs.back()->id);
            }
            return Value(std::move(uploaded));
          },
          R"doc(
Uploads those of the meshes the server lacks (and it prepares them); returns how many were
uploaded. Optional: every call uploads what it needs. The last mesh routes the call (the
target's replica behind a proxy).
)doc")
      .def(
          "transfer",
          [](PyClient& c, const py::object& source, const py::object& pose,
             const py::object& target, bool analytic, int refine_iterations) {
            std::shared_ptr<PyMesh> s = MeshArg(source, "source");
            std::shared_ptr<PyMesh> t = MeshArg(target, "target");
            const ErrorContext context{"pose", std::nullopt, s->name()};
            Vertices posed = ToVertices(pose, "pose", context);
            if (posed.rows() != s->ref->mesh.num_vertices()) {
              RaiseInvalid(absl::StrCat("pose has ", posed.rows(), " vertices; source '", s->name(),
                                        "' has ", s->ref->mesh.num_vertices()),
                           context);
            }
            if (const std::string bad = NonFinite(posed.data(), posed.rows()); !bad.empty()) {
              RaiseInvalid("pose: " + bad, context);
            }
            const v1::TransferOptions options = OptionsOf(c, analytic, refine_iterations, 0);
            absl::StatusOr<Vertices> out;
            {
              py::gil_scoped_release release;
              out = c.client->Transfer(*s->ref, posed, *t->ref, options);
            }
            return ToArray(Value(std::move(out)));
          },
          py::arg("source"), py::arg("pose"), py::arg("target"), py::kw_only(),
          py::arg("analytic") = false, py::arg("refine_iterations") = 0,
          "One pose: `pose` (N_source×3, the source's vertex order) → the target's vertices "
          "(N_target×3).")
      .def("retarget", &Retarget, py::arg("source"), py::arg("frames"), py::arg("target"),
           py::kw_only(), py::arg("frame_count") = py::none(), py::arg("analytic") = false,
           py::arg("refine_iterations") = 0, py::arg("temporal_smoothing") = 0.0,
           py::arg("wire") = "vertices", py::arg("progress") = py::none(), R"doc(
An animation: the target posed like every frame of the source, F×N_target×3 float32.

`source`, `target`: Mesh, Character, Motion or (vertices, faces). `frames`: an F×N×3 array,
a sequence of N×3 arrays, or an iterable (pulled as the stream needs them when its length is
known from len() or `frame_count`, else read in full first). `progress(done, total)` is
called after every frame. Options: `analytic` (the baseline without the decoder),
`refine_iterations` (edge refinement, ≤ 50), `temporal_smoothing` (0..0.95), `wire`: what a
result frame carries from the server, "vertices" or "part-transforms" (the target's K part
transforms, posed here with the server's LBS after its skin came once: a few hundred bytes
per frame whatever the target's size, within the same error bound). Ctrl-C cancels.
)doc")
      .def(
          "stream",
          [](PyClient& c, const py::object& source, const py::object& frames,
             const py::object& target, std::optional<uint64_t> frame_count, bool analytic,
             int refine_iterations, double temporal_smoothing, const std::string& wire,
             size_t buffer) {
            std::shared_ptr<PyMesh> s = MeshArg(source, "source");
            std::shared_ptr<PyMesh> t = MeshArg(target, "target");
            auto stream = std::make_shared<PyStream>();
            stream->job =
                StartJob(c, s, t, frames, frame_count,
                         OptionsOf(c, analytic, refine_iterations, temporal_smoothing, wire),
                         buffer, &stream->iterator);
            stream->target_vertices = t->ref->mesh.num_vertices();
            return stream;
          },
          py::arg("source"), py::arg("frames"), py::arg("target"), py::kw_only(),
          py::arg("frame_count") = py::none(), py::arg("analytic") = false,
          py::arg("refine_iterations") = 0, py::arg("temporal_smoothing") = 0.0,
          py::arg("wire") = "vertices", py::arg("buffer") = 16, R"doc(
As retarget, but returns at once with a Stream: iterate over (index, vertices) while the
server works, poll() from an event loop, cancel() to stop.
)doc")
      .def(
          "skinning",
          [](PyClient& c, const py::object& mesh) {
            std::shared_ptr<PyMesh> m = MeshArg(mesh, "mesh");
            absl::StatusOr<v1::GetSkinningResponse> response;
            {
              py::gil_scoped_release release;
              response = c.client->Skinning(*m->ref);
            }
            return SkinningFrom(Value(std::move(response)), m->name());
          },
          py::arg("mesh"),
          "The server's predicted skinning of `mesh` (uploaded if needed): a Skinning "
          "(weights, parts, dominant_part, num_parts).")
      .def("__repr__", [](const PyClient& c) {
        return absl::StrCat("rigless.Client('", c.options.address, "')");
      });

  m.def("load_mesh", &LoadMeshFile, py::arg("path"), py::arg("draco_bits") = 14, R"doc(
The rest mesh of a file as a Mesh: OBJ, PLY, OFF, STL in the file's vertex order, or the
merged rest mesh of a character file (as rigless.load_character(path).mesh). Raises
FileNotFoundError (rigless.FileNotFoundError) or rigless.InvalidArgumentError.
)doc");
  m.def("load_character", &LoadCharacterFile, py::arg("path"), py::kw_only(),
        py::arg("drop_held_props") = true, py::arg("held_prop_bones") = std::vector<std::string>{},
        R"doc(
Loads a skinned, animated character (glTF/GLB, FBX, COLLADA, .x, B3D, IQM, MD5, SMD, OGRE
XML): rest mesh, skeleton, clips (Character). Held props (weapons under hand joints) are left
out unless drop_held_props=False.
)doc");
  m.def(
      "load_motion",
      [](const fs::path& path, const py::object& clip, std::optional<int> frames,
         std::optional<double> fps, const std::optional<std::vector<double>>& times,
         const std::optional<fs::path>& rest) {
        std::error_code error;
        if (fs::is_directory(path, error)) return MotionFromFolder(path, rest);
        if (absl::AsciiStrToLower(path.extension().string()) == ".bvh") {
          return MotionFromBvh(path, frames, fps, times);
        }
        return MotionFromCharacter(LoadCharacterFile(path, true, {}), clip, frames, fps, times);
      },
      py::arg("path"), py::arg("clip") = py::none(), py::kw_only(), py::arg("frames") = py::none(),
      py::arg("fps") = py::none(), py::arg("times") = py::none(), py::arg("rest") = py::none(),
      R"doc(
A source Motion from a file, exactly as `rigless retarget --source` reads it: a character
file's `clip` (name or index, default the first), a BVH file (a body of prisms along its
bones, moving with the skeleton), or a folder of posed OBJ/PLY frames (sorted by name; the
rest mesh is `rest` or the first frame). `frames` / `fps` sample the clip or BVH like
--frames / --fps, or `times` lists the seconds to sample (from the clip's first key or the
BVH's first frame; clamped to the motion).
)doc");
  m.def(
      "describe",
      [](const fs::path& path) {
        absl::StatusOr<std::string> text;
        {
          py::gil_scoped_release release;
          text = DescribeAssetFile(path);
        }
        return LocalValue(std::move(text));
      },
      py::arg("path"),
      "What a file holds, in words (`rigless info FILE`): meshes, materials, "
      "skeleton, clips.");
  m.def(
      "fit_skin",
      [](const py::object& target, const PySkinning& skinning, const py::object& frames,
         int influences, const std::optional<std::vector<std::string>>& part_names, double fps) {
        return FitSkin(target, skinning, frames, influences,
                       part_names.value_or(std::vector<std::string>{}), fps);
      },
      py::arg("target"), py::arg("skinning"), py::arg("frames"), py::kw_only(),
      py::arg("influences") = 8, py::arg("part_names") = py::none(), py::arg("fps") = 30.0, R"doc(
The skinned representation of retargeted frames (what `rigless retarget --out x.glb` writes):
per-part rigid transforms recovered from the vertex stream with the target's top
`influences` weights of `skinning` (Client.skinning(target)), fitted frame by frame
(core/skinning/lbs_fit.h). `target` is the Character or Mesh the frames pose (F×N×3).
PartSkin.max_error says how far the skin plays from the frames (the CLI refuses > 1e-3 of the
height: then keep the frames as they are, e.g. as shape keys).
)doc");
  m.def("write_skinned", &WriteSkinned, py::arg("target"), py::arg("skin"), py::arg("path"),
        R"doc(
Writes the target's own file (a Character from load_character, or a Mesh from load_mesh) with
the skin and its animation to `path` (.glb, .gltf, .fbx, .dae), every mesh, material, texture
and UV kept (docs/skinned-output.md). Returns what was written (a dict).
)doc");
  m.def(
      "write_animated_glb",
      [](const fs::path& path, const py::object& mesh, const py::object& frames, double fps,
         const std::optional<std::string>& name, bool normals) {
        std::shared_ptr<PyMesh> m = MeshArg(mesh, "mesh");
        FloatArray a = FloatArray::ensure(frames);
        const int n = m->ref->mesh.num_vertices();
        if (!a || a.ndim() != 3 || a.shape(1) != n || a.shape(2) != 3) {
          PyErr_Clear();
          RaiseInvalid(absl::StrCat("frames must be an F×", n, "×3 array"), {"frames"});
        }
        std::vector<Vertices> list(a.shape(0));
        for (size_t f = 0; f < list.size(); ++f) {
          list[f] = Eigen::Map<const Vertices>(a.data() + f * n * 3, n, 3);
        }
        AnimatedMeshOptions options;
        options.name = name.value_or(fs::path(m->name()).stem().string());
        options.frames_per_second = fps;
        options.include_normals = normals;
        absl::Status status;
        {
          py::gil_scoped_release release;
          status =
              WriteAnimatedGlb(path.string(), Mesh{m->vertices, m->ref->mesh.faces}, list, options);
        }
        if (!status.ok()) Raise(status, {}, true);
      },
      py::arg("path"), py::arg("mesh"), py::arg("frames"), py::kw_only(), py::arg("fps") = 30.0,
      py::arg("name") = py::none(), py::arg("normals") = true,
      "A .glb of `mesh` with one morph target per frame (`rigless retarget --output-mode "
      "morph`).");

  // Streams still running at exit are cancelled and given a moment to end, so that no
  // thread is inside gRPC while the process tears it down.
  py::module_::import("atexit").attr("register")(py::cpp_function([] {
    std::vector<std::shared_ptr<StreamJob>> running;
    {
      absl::MutexLock lock(&g_jobs_mutex);
      for (const std::weak_ptr<StreamJob>& weak : g_jobs) {
        if (std::shared_ptr<StreamJob> job = weak.lock()) running.push_back(job);
      }
      g_jobs.clear();
    }
    py::gil_scoped_release release;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(3);
    for (const std::shared_ptr<StreamJob>& job : running) {
      job->Cancel();
      job->WaitFinished(std::chrono::duration_cast<std::chrono::milliseconds>(std::max(
          deadline - std::chrono::steady_clock::now(), std::chrono::steady_clock::duration(0))));
    }
  }));
}

}  // namespace
}  // namespace rigless::python

PYBIND11_MODULE(_rigless, m) { rigless::python::DefineModule(m); }
