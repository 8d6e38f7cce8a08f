#include "core/io/gltf_writer.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "core/base/status_macros.h"

namespace rigless {
namespace {

// Float data is copied into the BIN chunk as it lies in memory, and GLB is
// little-endian.
static_assert(std::endian::native == std::endian::little, "GLB writing assumes little-endian");

using Json = nlohmann::json;

constexpr uint32_t kGlbMagic = 0x46546C67;  // "glTF"
constexpr uint32_t kGlbVersion = 2;
constexpr uint32_t kChunkJson = 0x4E4F534A;  // "JSON"
constexpr uint32_t kChunkBin = 0x004E4942;   // "BIN\0"
constexpr int kGlbHeaderBytes = 12;
constexpr int kChunkHeaderBytes = 8;
constexpr int kComponentFloat = 5126;
constexpr int kComponentUnsignedInt = 5125;
constexpr int kTargetArrayBuffer = 34962;
constexpr int kTargetElementArrayBuffer = 34963;
constexpr int kModeTriangles = 4;

// absl::string_view, not std::: Debian's abseil has its own string_view type
// and StrCat takes only that.
constexpr absl::string_view kErrorPrefix = "animated glTF: ";

const char* const kAxisNames[3] = {"x", "y", "z"};

absl::Status Invalid(absl::string_view message) {
  return absl::InvalidArgumentError(absl::StrCat(kErrorPrefix, message));
}

// Every input problem is found before anything is allocated, so a refused
// request costs nothing and the message points at the first bad value.
absl::Status CheckFinite(const Vertices& vertices, absl::string_view what) {
  for (int v = 0; v < vertices.rows(); ++v) {
    for (int a = 0; a < 3; ++a) {
      const float value = vertices(v, a);
      if (!std::isfinite(value)) {
        return Invalid(absl::StrCat(what, " vertex ", v, " has a non-finite ", kAxisNames[a],
                                    " coordinate (", value, "); every coordinate must be finite"));
      }
    }
  }
  return absl::OkStatus();
}

absl::Status CheckFaces(const Mesh& rest) {
  const int num_vertices = rest.num_vertices();
  for (int f = 0; f < rest.num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int32_t index = rest.faces(f, c);
      if (index < 0 || index >= num_vertices) {
        return Invalid(absl::StrCat("face ", f, " corner ", c, " is vertex index ", index,
                                    ", outside [0, ", num_vertices, ") of the rest mesh"));
      }
    }
  }
  return absl::OkStatus();
}

// Sizes of the BIN chunk's parts, in bytes; uint64 so that no product of
// counts overflows before it is compared with the limit.
struct BinLayout {
  uint64_t indices = 0;
  uint64_t attribute = 0;  // one VEC3 float array of all vertices
  uint64_t times = 0;
  uint64_t weights = 0;
  uint64_t total = 0;
};

BinLayout ComputeLayout(const Mesh& rest, size_t num_frames, bool include_normals) {
  BinLayout layout;
  layout.indices = uint64_t{12} * static_cast<uint64_t>(rest.num_faces());
  layout.attribute = uint64_t{12} * static_cast<uint64_t>(rest.num_vertices());
  const uint64_t attributes_per_block = include_normals ? 2 : 1;
  const uint64_t blocks = 1 + num_frames;  // base + one morph target per frame
  layout.times = uint64_t{4} * num_frames;
  layout.weights = uint64_t{4} * num_frames * num_frames;
  layout.total = layout.indices + blocks * attributes_per_block * layout.attribute + layout.times +
                 layout.weights;
  return layout;
}

absl::Status SizeError(uint64_t bytes, int64_t limit, const Mesh& rest, size_t num_frames,
                       bool include_normals) {
  return Invalid(absl::StrFormat(
      "the file would be at least %d bytes, over the limit of %d bytes (%d vertices x %d frames x "
      "%d bytes of %s per frame, plus %d frames^2 x 4 bytes of animation weights); write fewer "
      "frames per file (split the clip)%s, or use a mesh with fewer vertices",
      bytes, limit, rest.num_vertices(), num_frames, include_normals ? 24 : 12,
      include_normals ? "positions and normals" : "positions", num_frames,
      include_normals ? ", set include_normals = false" : ""));
}

// The normalised sum of the face normals around each vertex. The cross
// product's length is twice the face's area, so summing unnormalised cross
// products weights each face by its area. Double accumulation keeps the sum
// free of cancellation and overflow for any finite float input.
Vertices AreaWeightedNormals(const Vertices& vertices, const Faces& faces) {
  Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> sums =
      Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>::Zero(vertices.rows(), 3);
  for (int f = 0; f < faces.rows(); ++f) {
    const Eigen::RowVector3d p0 = vertices.row(faces(f, 0)).cast<double>();
    const Eigen::RowVector3d p1 = vertices.row(faces(f, 1)).cast<double>();
    const Eigen::RowVector3d p2 = vertices.row(faces(f, 2)).cast<double>();
    const Eigen::RowVector3d n = (p1 - p0).cross(p2 - p0);
    for (int c = 0; c < 3; ++c) sums.row(faces(f, c)) += n;
  }
  Vertices normals(vertices.rows(), 3);
  for (int v = 0; v < vertices.rows(); ++v) {
    const double length = sums.row(v).norm();
    if (length > 0 && std::isfinite(length)) {
      normals.row(v) = (sums.row(v) / length).cast<float>();
    } else {
      // glTF requires unit normals; any direction will do for a vertex no
      // visible face uses.
      normals.row(v) << 0.0f, 1.0f, 0.0f;
    }
  }
  return normals;
}

// The float d for which base + d (evaluated in float, as a viewer's shader
// does with weight 1) is nearest to `target`. target − base rounded is exact
// when Sterbenz's lemma applies; otherwise a neighbour of it can be closer.
float BestDelta(float base, float target) {
  const float rounded = target - base;
  if (base + rounded == target) return rounded;
  float best = rounded;
  double best_error = std::abs(static_cast<double>(base + rounded) - target);
  for (const float candidate : {std::nextafter(rounded, -std::numeric_limits<float>::infinity()),
                                std::nextafter(rounded, std::numeric_limits<float>::infinity())}) {
    const float sum = base + candidate;
    if (!std::isfinite(candidate) || !std::isfinite(sum)) continue;
    const double error = std::abs(static_cast<double>(sum) - target);
    if (error < best_error) {
      best = candidate;
      best_error = error;
    }
  }
  return best;
}

Vertices Deltas(const Vertices& base, const Vertices& target) {
  Vertices deltas(base.rows(), 3);
  for (int v = 0; v < base.rows(); ++v) {
    for (int a = 0; a < 3; ++a) deltas(v, a) = BestDelta(base(v, a), target(v, a));
  }
  return deltas;
}

// Builds the BIN chunk and the JSON arrays that describe it side by side, so
// that accessor and buffer view indices cannot drift apart.
class GltfBuilder {
 public:
  // Reserves `bin_bytes` plus `prefix_room` for the GLB header and JSON that
  // EncodeAnimatedGlb puts in front of the data at the end.
  GltfBuilder(uint64_t bin_bytes, uint64_t prefix_room) { bin_.reserve(bin_bytes + prefix_room); }

  // Appends raw 4-byte values as one buffer view; returns the view index.
  int AddView(const void* data, size_t bytes, int target) {
    Json view = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes}};
    if (target != 0) view["target"] = target;
    bin_.append(static_cast<const char*>(data), bytes);
    buffer_views_.push_back(std::move(view));
    return static_cast<int>(buffer_views_.size()) - 1;
  }

  // A VEC3 float accessor of `vectors`, with min/max when `with_bounds` (the
  // spec requires them for POSITION, base and morph targets alike).
  int AddVec3(const Vertices& vectors, bool with_bounds) {
    const int view = AddView(vectors.data(), sizeof(float) * vectors.size(), kTargetArrayBuffer);
    Json accessor = {{"bufferView", view},
                     {"componentType", kComponentFloat},
                     {"count", vectors.rows()},
                     {"type", "VEC3"}};
    if (with_bounds) {
      const Eigen::RowVector3f min = vectors.colwise().minCoeff();
      const Eigen::RowVector3f max = vectors.colwise().maxCoeff();
      // float -> double is exact, and nlohmann prints doubles so that they
      // parse back to the same value, so readers see the exact float bounds.
      accessor["min"] = Json::array({double{min.x()}, double{min.y()}, double{min.z()}});
      accessor["max"] = Json::array({double{max.x()}, double{max.y()}, double{max.z()}});
    }
    return AddAccessor(std::move(accessor));
  }

  int AddIndices(const Faces& faces) {
    // Faces were checked to be in [0, num_vertices), so int32 -> uint32 keeps
    // the bit pattern and the value.
    const int view =
        AddView(faces.data(), sizeof(int32_t) * faces.size(), kTargetElementArrayBuffer);
    return AddAccessor({{"bufferView", view},
                        {"componentType", kComponentUnsignedInt},
                        {"count", faces.size()},
                        {"type", "SCALAR"}});
  }

  // Animation sampler input: the spec requires min/max.
  int AddTimes(const std::vector<float>& times) {
    const int view = AddView(times.data(), sizeof(float) * times.size(), 0);
    const auto [min, max] = std::minmax_element(times.begin(), times.end());
    return AddAccessor({{"bufferView", view},
                        {"componentType", kComponentFloat},
                        {"count", times.size()},
                        {"type", "SCALAR"},
                        {"min", Json::array({double{*min}})},
                        {"max", Json::array({double{*max}})}});
  }

  // Sampler output for `n` targets: n weight vectors, vector i one-hot on
  // target i. Written straight into the buffer, since n² floats can be the
  // largest part of the file.
  int AddOneHotWeights(int n) {
    const size_t count = static_cast<size_t>(n) * n;
    const size_t offset = bin_.size();
    bin_.append(sizeof(float) * count, '\0');
    const float one = 1.0f;
    for (int i = 0; i < n; ++i) {
      std::memcpy(&bin_[offset + sizeof(float) * (static_cast<size_t>(i) * n + i)], &one,
                  sizeof(float));
    }
    buffer_views_.push_back(
        {{"buffer", 0}, {"byteOffset", offset}, {"byteLength", sizeof(float) * count}});
    return AddAccessor({{"bufferView", static_cast<int>(buffer_views_.size()) - 1},
                        {"componentType", kComponentFloat},
                        {"count", count},
                        {"type", "SCALAR"}});
  }

  Json TakeAccessors() { return std::move(accessors_); }
  Json TakeBufferViews() { return std::move(buffer_views_); }
  std::string TakeBin() { return std::move(bin_); }

 private:
  int AddAccessor(Json accessor) {
    accessors_.push_back(std::move(accessor));
    return static_cast<int>(accessors_.size()) - 1;
  }

  std::string bin_;
  Json accessors_ = Json::array();
  Json buffer_views_ = Json::array();
};

void AppendU32(std::string& out, uint32_t value) {
  for (int shift = 0; shift < 32; shift += 8) out.push_back(static_cast<char>(value >> shift));
}

size_t PaddedTo4(size_t bytes) { return (bytes + 3) & ~size_t{3}; }

}  // namespace

absl::StatusOr<std::string> EncodeAnimatedGlb(const Mesh& rest, const std::vector<Vertices>& frames,
                                              const AnimatedMeshOptions& options) {
  // --- Validation, cheapest and most likely mistakes first.
  if (rest.num_vertices() == 0 || rest.num_faces() == 0) {
    return Invalid(absl::StrCat("the rest mesh has ", rest.num_vertices(), " vertices and ",
                                rest.num_faces(), " faces; it needs at least one of each"));
  }
  const int num_vertices = rest.num_vertices();
  for (size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].rows() != num_vertices) {
      return Invalid(absl::StrCat("frame ", i, " has ", frames[i].rows(),
                                  " vertices but the rest mesh has ", num_vertices,
                                  "; every frame must list the rest mesh's vertices in order"));
    }
  }
  const double fps = options.frames_per_second;
  if (!std::isfinite(fps) || !(fps > 0)) {
    return Invalid(absl::StrCat("frames_per_second is ", fps, "; it must be finite and > 0"));
  }
  const int64_t limit = std::min(options.max_bytes, kMaxGlbBytes);
  const BinLayout layout = ComputeLayout(rest, frames.size(), options.include_normals);
  const uint64_t min_glb_bytes = kGlbHeaderBytes + 2 * kChunkHeaderBytes + layout.total;
  if (limit < 0 || min_glb_bytes > static_cast<uint64_t>(limit)) {
    return SizeError(min_glb_bytes, limit, rest, frames.size(), options.include_normals);
  }
  RIGLESS_RETURN_IF_ERROR(CheckFaces(rest));
  if (frames.empty()) RIGLESS_RETURN_IF_ERROR(CheckFinite(rest.vertices, "rest mesh"));
  for (size_t i = 0; i < frames.size(); ++i) {
    RIGLESS_RETURN_IF_ERROR(CheckFinite(frames[i], absl::StrCat("frame ", i)));
  }
  // Sampler input times must be strictly increasing floats.
  std::vector<float> times(frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    times[i] = static_cast<float>(static_cast<double>(i) / fps);
    if (!std::isfinite(times[i]) || (i > 0 && !(times[i] > times[i - 1]))) {
      return Invalid(absl::StrCat("frames_per_second ", fps, " puts frame ", i, " at ", times[i],
                                  " s, not a finite float after frame ", i - 1,
                                  "'s; use a rate between 1e-3 and 1e6"));
    }
  }

  // --- Buffers.
  const Vertices& base = frames.empty() ? rest.vertices : frames[0];
  // JSON is ~470 bytes per frame (two accessors, two buffer views, a target,
  // a name); a wrong guess costs one reallocation, not correctness.
  const uint64_t json_estimate = 2048 + 6 * options.name.size() + 700 * uint64_t{frames.size()};
  GltfBuilder builder(layout.total, kGlbHeaderBytes + 2 * kChunkHeaderBytes + json_estimate);
  const int indices = builder.AddIndices(rest.faces);
  Json attributes = {{"POSITION", builder.AddVec3(base, /*with_bounds=*/true)}};
  Vertices base_normals;
  if (options.include_normals) {
    base_normals = AreaWeightedNormals(base, rest.faces);
    attributes["NORMAL"] = builder.AddVec3(base_normals, /*with_bounds=*/false);
  }
  Json targets = Json::array();
  Json target_names = Json::array();
  Json default_weights = Json::array();
  for (size_t i = 0; i < frames.size(); ++i) {
    Json target = {{"POSITION", builder.AddVec3(Deltas(base, frames[i]), /*with_bounds=*/true)}};
    if (options.include_normals) {
      const Vertices normals = AreaWeightedNormals(frames[i], rest.faces);
      target["NORMAL"] = builder.AddVec3(Deltas(base_normals, normals), /*with_bounds=*/false);
    }
    targets.push_back(std::move(target));
    target_names.push_back(absl::StrFormat("frame_%04d", i));
    default_weights.push_back(i == 0 ? 1.0 : 0.0);
  }

  // Arrays are spelled Json::array() throughout: nlohmann's brace
  // initialisation cannot tell a one-element array from a copy or a pair.
  Json primitive = Json::object();
  primitive["attributes"] = std::move(attributes);
  primitive["indices"] = indices;
  primitive["mode"] = kModeTriangles;
  Json mesh = Json::object();
  mesh["name"] = options.name;
  Json node = Json::object();
  node["name"] = options.name;
  node["mesh"] = 0;
  Json gltf = Json::object();
  gltf["asset"] = {{"version", "2.0"}, {"generator", "rigless gltf_writer"}};
  gltf["scene"] = 0;
  gltf["scenes"] = Json::array({Json{{"nodes", Json::array({0})}}});
  gltf["nodes"] = Json::array({std::move(node)});
  if (!frames.empty()) {
    primitive["targets"] = std::move(targets);
    mesh["weights"] = std::move(default_weights);
    mesh["extras"] = Json{{"targetNames", std::move(target_names)}};

    const int input = builder.AddTimes(times);
    const int output = builder.AddOneHotWeights(static_cast<int>(frames.size()));
    Json sampler = Json::object();
    sampler["input"] = input;
    sampler["output"] = output;
    sampler["interpolation"] = "STEP";
    Json channel = Json::object();
    channel["sampler"] = 0;
    channel["target"] = Json{{"node", 0}, {"path", "weights"}};
    Json animation = Json::object();
    animation["name"] = options.name;
    animation["samplers"] = Json::array({std::move(sampler)});
    animation["channels"] = Json::array({std::move(channel)});
    gltf["animations"] = Json::array({std::move(animation)});
  }
  mesh["primitives"] = Json::array({std::move(primitive)});
  gltf["meshes"] = Json::array({std::move(mesh)});
  gltf["accessors"] = builder.TakeAccessors();
  gltf["bufferViews"] = builder.TakeBufferViews();
  std::string bin = builder.TakeBin();
  Json buffer = Json::object();
  buffer["byteLength"] = bin.size();
  gltf["buffers"] = Json::array({std::move(buffer)});

  // Replacing invalid UTF-8 (only possible in options.name) instead of
  // throwing keeps the function exception-free for any input.
  std::string json = gltf.dump(-1, ' ', false, Json::error_handler_t::replace);

  // --- GLB container: header, JSON chunk (space padded), BIN chunk (zero
  // padded). The prefix goes in front of the BIN data in place (the builder
  // reserved room for it), so the file is never held twice.
  const size_t json_chunk = PaddedTo4(json.size());
  const size_t bin_chunk = PaddedTo4(bin.size());
  const uint64_t glb_bytes =
      kGlbHeaderBytes + 2 * kChunkHeaderBytes + uint64_t{json_chunk} + uint64_t{bin_chunk};
  if (glb_bytes > static_cast<uint64_t>(limit)) {
    return SizeError(glb_bytes, limit, rest, frames.size(), options.include_normals);
  }
  json.resize(json_chunk, ' ');
  std::string prefix;
  prefix.reserve(kGlbHeaderBytes + 2 * kChunkHeaderBytes + json_chunk);
  AppendU32(prefix, kGlbMagic);
  AppendU32(prefix, kGlbVersion);
  AppendU32(prefix, static_cast<uint32_t>(glb_bytes));
  AppendU32(prefix, static_cast<uint32_t>(json_chunk));
  AppendU32(prefix, kChunkJson);
  prefix += json;
  AppendU32(prefix, static_cast<uint32_t>(bin_chunk));
  AppendU32(prefix, kChunkBin);
  bin.resize(bin_chunk, '\0');
  bin.insert(0, prefix);
  return bin;
}

absl::Status WriteAnimatedGlb(const std::string& path, const Mesh& rest,
                              const std::vector<Vertices>& frames,
                              const AnimatedMeshOptions& options) {
  RIGLESS_ASSIGN_OR_RETURN(const std::string glb, EncodeAnimatedGlb(rest, frames, options));
  std::FILE* file = std::fopen(path.c_str(), "wb");
  if (file == nullptr) {
    return absl::InternalError(
        absl::StrCat(path, ": cannot open for writing: ", std::strerror(errno)));
  }
  const size_t written = std::fwrite(glb.data(), 1, glb.size(), file);
  const int write_errno = errno;
  const bool closed = std::fclose(file) == 0;
  if (written != glb.size() || !closed) {
    return absl::InternalError(absl::StrCat(
        path, ": writing ", glb.size(),
        " bytes failed: ", std::strerror(written != glb.size() ? write_errno : errno)));
  }
  return absl::OkStatus();
}

}  // namespace rigless
