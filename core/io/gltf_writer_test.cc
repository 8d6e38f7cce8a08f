#include "core/io/gltf_writer.h"

#include <assimp/anim.h>
#include <assimp/mesh.h>
#include <assimp/scene.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <assimp/Importer.hpp>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace rigless {
namespace {

using Json = nlohmann::json;
using ::testing::HasSubstr;

// ---------------------------------------------------------------------------
// Test data.

// A rows×cols grid in the z = 0 plane, spacing 1/8 (so that coordinates are
// exact binary fractions), two counter-clockwise triangles per cell.
Mesh Grid(int rows, int cols) {
  Mesh mesh;
  mesh.vertices.resize(rows * cols, 3);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) mesh.vertices.row(r * cols + c) << c / 8.0f, r / 8.0f, 0.0f;
  }
  mesh.faces.resize(2 * (rows - 1) * (cols - 1), 3);
  int f = 0;
  for (int r = 0; r + 1 < rows; ++r) {
    for (int c = 0; c + 1 < cols; ++c) {
      const int v = r * cols + c;
      mesh.faces.row(f++) << v, v + 1, v + cols + 1;
      mesh.faces.row(f++) << v, v + cols + 1, v + cols;
    }
  }
  return mesh;
}

// A wave running over the grid: arbitrary floats, coordinates crossing zero,
// i.e. the general case for the delta encoding.
std::vector<Vertices> Wave(const Mesh& rest, int num_frames) {
  std::vector<Vertices> frames;
  for (int i = 0; i < num_frames; ++i) {
    Vertices v = rest.vertices;
    for (int j = 0; j < v.rows(); ++j) {
      v(j, 2) = 0.1f * std::sin(3.0f * v(j, 0) + 0.4f * i) * std::cos(2.0f * v(j, 1));
      v(j, 0) += 0.01f * i - 0.05f;
    }
    frames.push_back(std::move(v));
  }
  return frames;
}

// Frames whose coordinates are all multiples of 1/256 of modest size, so that
// every frame − base difference is exact in float.
std::vector<Vertices> CoarseGridMotion(const Mesh& rest, int num_frames) {
  std::vector<Vertices> frames;
  for (int i = 0; i < num_frames; ++i) {
    Vertices v = rest.vertices;
    for (int j = 0; j < v.rows(); ++j) {
      v(j, 0) += ((j * 7 + i * 3) % 11) / 256.0f;
      v(j, 1) -= ((j * 5 + i) % 13) / 256.0f;
      v(j, 2) = ((j + i * 11) % 17) / 256.0f - 0.03125f;
    }
    frames.push_back(std::move(v));
  }
  return frames;
}

Mesh Triangle() {
  Mesh mesh;
  mesh.vertices.resize(3, 3);
  mesh.vertices << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  mesh.faces.resize(1, 3);
  mesh.faces << 0, 1, 2;
  return mesh;
}

// ---------------------------------------------------------------------------
// A minimal GLB reader, independent of the writer's code.

uint32_t ReadU32(const std::string& bytes, size_t offset) {
  uint32_t value = 0;
  for (int b = 0; b < 4; ++b) {
    value |= static_cast<uint32_t>(static_cast<unsigned char>(bytes[offset + b])) << (8 * b);
  }
  return value;
}

struct Glb {
  Json json;
  std::string bin;  // the BIN chunk's data, padding included
};

// Parses the container and checks everything the GLB spec says about it.
std::optional<Glb> ParseGlb(const std::string& bytes) {
  if (bytes.size() < 20) {
    ADD_FAILURE() << "GLB of " << bytes.size() << " bytes";
    return std::nullopt;
  }
  EXPECT_EQ(std::string(bytes.data(), 4), "glTF");
  EXPECT_EQ(ReadU32(bytes, 4), 2u) << "GLB version";
  EXPECT_EQ(ReadU32(bytes, 8), bytes.size()) << "header length";
  EXPECT_EQ(bytes.size() % 4, 0u);
  const uint32_t json_length = ReadU32(bytes, 12);
  EXPECT_EQ(std::string(bytes.data() + 16, 4), "JSON");
  EXPECT_EQ(json_length % 4, 0u) << "JSON chunk not 4-byte aligned";
  if (20 + size_t{json_length} + 8 > bytes.size()) {
    ADD_FAILURE() << "no room for a BIN chunk after JSON of " << json_length << " bytes";
    return std::nullopt;
  }
  const std::string json_text = bytes.substr(20, json_length);
  // Padding must be spaces (the spec's 0x20), so nothing but whitespace may
  // follow the closing brace.
  const size_t last_brace = json_text.find_last_of('}');
  EXPECT_EQ(json_text.find_first_not_of(' ', last_brace + 1), std::string::npos);
  EXPECT_LT(json_length - (last_brace + 1), 4u) << "more padding than needed";

  const size_t bin_header = 20 + json_length;
  const uint32_t bin_length = ReadU32(bytes, bin_header);
  EXPECT_EQ(std::string(bytes.data() + bin_header + 4, 4), std::string("BIN\0", 4));
  EXPECT_EQ(bin_length % 4, 0u);
  EXPECT_EQ(bin_header + 8 + bin_length, bytes.size()) << "bytes after the BIN chunk";
  if (bin_header + 8 + bin_length > bytes.size()) return std::nullopt;

  Glb glb;
  glb.json = Json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  EXPECT_FALSE(glb.json.is_discarded()) << "JSON chunk does not parse";
  if (glb.json.is_discarded()) return std::nullopt;
  glb.bin = bytes.substr(bin_header + 8, bin_length);
  const uint64_t byte_length = glb.json["buffers"][0]["byteLength"].get<uint64_t>();
  EXPECT_LE(byte_length, bin_length);
  EXPECT_LT(bin_length - byte_length, 4u);
  for (size_t b = byte_length; b < bin_length; ++b) EXPECT_EQ(glb.bin[b], '\0') << "BIN padding";
  return glb;
}

int Components(const std::string& type) {
  if (type == "SCALAR") return 1;
  if (type == "VEC3") return 3;
  ADD_FAILURE() << "unexpected accessor type " << type;
  return 1;
}

// The accessor's data, checking its buffer view's bounds and alignment.
template <typename T>
std::vector<T> ReadAccessor(const Glb& glb, int index) {
  const Json& accessor = glb.json["accessors"][index];
  const Json& view = glb.json["bufferViews"][accessor["bufferView"].get<int>()];
  const size_t count = accessor["count"].get<size_t>();
  const size_t values = count * Components(accessor["type"].get<std::string>());
  const size_t offset = view.value("byteOffset", size_t{0}) + accessor.value("byteOffset", 0);
  EXPECT_EQ(view["buffer"], 0);
  EXPECT_EQ(offset % 4, 0u) << "accessor " << index << " not 4-byte aligned";
  EXPECT_EQ(view["byteLength"].get<size_t>(), sizeof(T) * values)
      << "accessor " << index << " does not fill its view";
  EXPECT_LE(offset + sizeof(T) * values, glb.bin.size());
  std::vector<T> out(values);
  if (offset + sizeof(T) * values <= glb.bin.size()) {
    std::memcpy(out.data(), glb.bin.data() + offset, sizeof(T) * values);
  }
  return out;
}

Vertices ReadVec3(const Glb& glb, int index) {
  const Json& accessor = glb.json["accessors"][index];
  EXPECT_EQ(accessor["type"], "VEC3");
  EXPECT_EQ(accessor["componentType"], 5126);
  std::vector<float> values = ReadAccessor<float>(glb, index);
  return Eigen::Map<Vertices>(values.data(), values.size() / 3, 3);
}

// min/max must be present and equal the data's per-component bounds exactly.
void ExpectExactBounds(const Glb& glb, int index, const Vertices& data) {
  const Json& accessor = glb.json["accessors"][index];
  ASSERT_TRUE(accessor.contains("min") && accessor.contains("max")) << "accessor " << index;
  ASSERT_EQ(accessor["min"].size(), 3u);
  ASSERT_EQ(accessor["max"].size(), 3u);
  for (int a = 0; a < 3; ++a) {
    EXPECT_EQ(accessor["min"][a].get<float>(), data.col(a).minCoeff()) << "accessor " << index;
    EXPECT_EQ(accessor["max"][a].get<float>(), data.col(a).maxCoeff()) << "accessor " << index;
  }
}

Glb EncodeAndParse(const Mesh& rest, const std::vector<Vertices>& frames,
                   const AnimatedMeshOptions& options = {}) {
  absl::StatusOr<std::string> bytes = EncodeAnimatedGlb(rest, frames, options);
  EXPECT_TRUE(bytes.ok()) << bytes.status();
  if (!bytes.ok()) return {};
  std::optional<Glb> glb = ParseGlb(*bytes);
  EXPECT_TRUE(glb.has_value());
  return glb.value_or(Glb{});
}

// ---------------------------------------------------------------------------
// Structure.

TEST(GltfWriterTest, ContainerSceneAndMesh) {
  const Mesh rest = Grid(4, 5);
  const Glb glb = EncodeAndParse(rest, Wave(rest, 3), {.name = "walk"});
  const Json& j = glb.json;
  EXPECT_EQ(j["asset"]["version"], "2.0");
  EXPECT_EQ(j["scene"], 0);
  ASSERT_EQ(j["scenes"].size(), 1u);
  EXPECT_EQ(j["scenes"][0]["nodes"], Json::array({0}));
  ASSERT_EQ(j["nodes"].size(), 1u);
  EXPECT_EQ(j["nodes"][0]["mesh"], 0);
  EXPECT_EQ(j["nodes"][0]["name"], "walk");
  ASSERT_EQ(j["meshes"].size(), 1u);
  EXPECT_EQ(j["meshes"][0]["name"], "walk");
  ASSERT_EQ(j["meshes"][0]["primitives"].size(), 1u);
  EXPECT_EQ(j["meshes"][0]["primitives"][0]["mode"], 4);
  ASSERT_EQ(j["buffers"].size(), 1u);
  EXPECT_FALSE(j["buffers"][0].contains("uri")) << "a GLB buffer lives in the BIN chunk";
  ASSERT_EQ(j["animations"].size(), 1u);
  EXPECT_EQ(j["animations"][0]["name"], "walk");
}

TEST(GltfWriterTest, IndicesAreUnsignedIntFaces) {
  const Mesh rest = Grid(4, 5);
  const Glb glb = EncodeAndParse(rest, Wave(rest, 2));
  const int index = glb.json["meshes"][0]["primitives"][0]["indices"];
  const Json& accessor = glb.json["accessors"][index];
  EXPECT_EQ(accessor["componentType"], 5125);
  EXPECT_EQ(accessor["type"], "SCALAR");
  EXPECT_EQ(accessor["count"], 3 * rest.num_faces());
  const Json& view = glb.json["bufferViews"][accessor["bufferView"].get<int>()];
  EXPECT_EQ(view["target"], 34963);
  const std::vector<uint32_t> indices = ReadAccessor<uint32_t>(glb, index);
  ASSERT_EQ(indices.size(), 3u * rest.num_faces());
  for (int f = 0; f < rest.num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) EXPECT_EQ(indices[3 * f + c], rest.faces(f, c));
  }
}

TEST(GltfWriterTest, PositionAccessorsHaveExactMinMax) {
  const Mesh rest = Grid(6, 7);
  const std::vector<Vertices> frames = Wave(rest, 5);
  const Glb glb = EncodeAndParse(rest, frames);
  const Json& primitive = glb.json["meshes"][0]["primitives"][0];
  const int base_index = primitive["attributes"]["POSITION"];
  const Vertices base = ReadVec3(glb, base_index);
  EXPECT_EQ(glb.json["accessors"][base_index]["count"], rest.num_vertices());
  ExpectExactBounds(glb, base_index, base);
  ASSERT_EQ(primitive["targets"].size(), frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    const int delta_index = primitive["targets"][i]["POSITION"];
    EXPECT_EQ(glb.json["accessors"][delta_index]["count"], rest.num_vertices());
    ExpectExactBounds(glb, delta_index, ReadVec3(glb, delta_index));
  }
}

TEST(GltfWriterTest, BaseIsFrameZeroAndTargetZeroIsZero) {
  const Mesh rest = Grid(3, 3);
  const std::vector<Vertices> frames = Wave(rest, 4);
  const Glb glb = EncodeAndParse(rest, frames);
  const Json& primitive = glb.json["meshes"][0]["primitives"][0];
  EXPECT_EQ(ReadVec3(glb, primitive["attributes"]["POSITION"]), frames[0]);
  EXPECT_TRUE(ReadVec3(glb, primitive["targets"][0]["POSITION"]).isZero(0));
}

// The decoder's arithmetic (base + 1.0 × delta, in float) must give back the
// frame bit for bit when every difference is exact in float.
TEST(GltfWriterTest, BasePlusDeltaReproducesEveryFrameExactly) {
  const Mesh rest = Grid(8, 9);
  const std::vector<Vertices> frames = CoarseGridMotion(rest, 6);
  const Glb glb = EncodeAndParse(rest, frames);
  const Json& primitive = glb.json["meshes"][0]["primitives"][0];
  const Vertices base = ReadVec3(glb, primitive["attributes"]["POSITION"]);
  for (size_t i = 0; i < frames.size(); ++i) {
    const Vertices delta = ReadVec3(glb, primitive["targets"][i]["POSITION"]);
    const Vertices decoded = base + 1.0f * delta;
    EXPECT_EQ(decoded, frames[i]) << "frame " << i;
  }
}

// Arbitrary floats (coordinates crossing zero): exact wherever float allows,
// and never further off than one ulp of the delta.
TEST(GltfWriterTest, BasePlusDeltaIsNearestReachableForArbitraryFloats) {
  const Mesh rest = Grid(10, 10);
  const std::vector<Vertices> frames = Wave(rest, 8);
  const Glb glb = EncodeAndParse(rest, frames);
  const Json& primitive = glb.json["meshes"][0]["primitives"][0];
  const Vertices base = ReadVec3(glb, primitive["attributes"]["POSITION"]);
  int exact = 0, total = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    const Vertices delta = ReadVec3(glb, primitive["targets"][i]["POSITION"]);
    for (int v = 0; v < base.rows(); ++v) {
      for (int a = 0; a < 3; ++a) {
        const float decoded = base(v, a) + delta(v, a);
        const float wanted = frames[i](v, a);
        ++total;
        if (decoded == wanted) {
          ++exact;
          continue;
        }
        const float ulp = std::nextafter(std::abs(delta(v, a)), 1e30f) - std::abs(delta(v, a));
        EXPECT_LE(std::abs(decoded - wanted), ulp)
            << "frame " << i << " vertex " << v << " axis " << a;
      }
    }
  }
  // Most coordinates (all those not crossing zero between frames) are exact.
  EXPECT_GT(exact, total * 3 / 4);
}

// ---------------------------------------------------------------------------
// Normals.

TEST(GltfWriterTest, NormalsOfAFlatGridPointUp) {
  const Mesh rest = Grid(4, 4);
  const Glb glb = EncodeAndParse(rest, {rest.vertices});
  const Json& primitive = glb.json["meshes"][0]["primitives"][0];
  const int index = primitive["attributes"]["NORMAL"];
  const Vertices normals = ReadVec3(glb, index);
  ASSERT_EQ(normals.rows(), rest.num_vertices());
  for (int v = 0; v < normals.rows(); ++v) {
    EXPECT_EQ(normals.row(v), Eigen::RowVector3f(0, 0, 1)) << "vertex " << v;
  }
  EXPECT_FALSE(glb.json["accessors"][index].contains("min")) << "NORMAL needs no bounds";
}

// Vertex 0 is shared by a face in the z = 0 plane and a larger one in the
// x = 0 plane; its normal is weighted by the faces' areas (1/2 and 2).
TEST(GltfWriterTest, NormalsAreAreaWeighted) {
  Mesh rest;
  rest.vertices.resize(5, 3);
  rest.vertices << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 2;
  rest.faces.resize(2, 3);
  rest.faces << 0, 1, 2,  // normal +z, area 1/2
      0, 3, 4;            // normal +x, area 2
  const Glb glb = EncodeAndParse(rest, {rest.vertices});
  const Vertices normals =
      ReadVec3(glb, glb.json["meshes"][0]["primitives"][0]["attributes"]["NORMAL"]);
  const Eigen::RowVector3f expected = Eigen::RowVector3f(4, 0, 1).normalized();
  EXPECT_TRUE(normals.row(0).isApprox(expected, 1e-6f)) << normals.row(0);
  EXPECT_TRUE(normals.row(1).isApprox(Eigen::RowVector3f(0, 0, 1), 1e-6f));
  EXPECT_TRUE(normals.row(4).isApprox(Eigen::RowVector3f(1, 0, 0), 1e-6f));
}

// A frame that rotates the grid by 90° about x turns +z normals into −y; the
// base normal plus the target's NORMAL delta must give that.
TEST(GltfWriterTest, NormalDeltasFollowTheFrames) {
  const Mesh rest = Grid(3, 4);
  Vertices rotated = rest.vertices;
  for (int v = 0; v < rotated.rows(); ++v) {
    rotated.row(v) << rest.vertices(v, 0), 0.0f, rest.vertices(v, 1);  // (x, y, 0) -> (x, 0, y)
  }
  const Glb glb = EncodeAndParse(rest, {rest.vertices, rotated});
  const Json& primitive = glb.json["meshes"][0]["primitives"][0];
  const Vertices base = ReadVec3(glb, primitive["attributes"]["NORMAL"]);
  ASSERT_TRUE(primitive["targets"][0].contains("NORMAL"));
  EXPECT_TRUE(ReadVec3(glb, primitive["targets"][0]["NORMAL"]).isZero(0));
  const Vertices decoded = base + ReadVec3(glb, primitive["targets"][1]["NORMAL"]);
  for (int v = 0; v < decoded.rows(); ++v) {
    EXPECT_TRUE(decoded.row(v).isApprox(Eigen::RowVector3f(0, -1, 0), 1e-6f)) << decoded.row(v);
  }
}

// An unused vertex still gets a unit normal (glTF requires unit normals).
TEST(GltfWriterTest, UnusedVertexGetsAUnitNormal) {
  Mesh rest = Triangle();
  rest.vertices.conservativeResize(4, 3);
  rest.vertices.row(3) << 5, 5, 5;
  const Glb glb = EncodeAndParse(rest, {rest.vertices});
  const Vertices normals =
      ReadVec3(glb, glb.json["meshes"][0]["primitives"][0]["attributes"]["NORMAL"]);
  EXPECT_FLOAT_EQ(normals.row(3).norm(), 1.0f);
}

TEST(GltfWriterTest, WithoutNormalsNoNormalAnywhereAndAboutHalfTheSize) {
  const Mesh rest = Grid(30, 30);
  const std::vector<Vertices> frames = Wave(rest, 4);
  const Glb glb = EncodeAndParse(rest, frames, {.include_normals = false});
  const Json& primitive = glb.json["meshes"][0]["primitives"][0];
  EXPECT_FALSE(primitive["attributes"].contains("NORMAL"));
  for (const Json& target : primitive["targets"]) EXPECT_FALSE(target.contains("NORMAL"));
  const size_t with = EncodeAnimatedGlb(rest, frames).value().size();
  const size_t without = EncodeAnimatedGlb(rest, frames, {.include_normals = false}).value().size();
  EXPECT_LT(without, with * 6 / 10);
}

// ---------------------------------------------------------------------------
// Animation.

TEST(GltfWriterTest, AnimationStepsThroughTargetsAtTheFrameRate) {
  const Mesh rest = Grid(3, 3);
  constexpr int kFrames = 7;
  constexpr double kFps = 24;
  const Glb glb = EncodeAndParse(rest, Wave(rest, kFrames), {.frames_per_second = kFps});
  const Json& animation = glb.json["animations"][0];
  ASSERT_EQ(animation["channels"].size(), 1u);
  ASSERT_EQ(animation["samplers"].size(), 1u);
  const Json& channel = animation["channels"][0];
  EXPECT_EQ(channel["sampler"], 0);
  EXPECT_EQ(channel["target"]["node"], 0);
  EXPECT_EQ(channel["target"]["path"], "weights");
  const Json& sampler = animation["samplers"][0];
  EXPECT_EQ(sampler["interpolation"], "STEP");

  const int input = sampler["input"];
  const Json& input_accessor = glb.json["accessors"][input];
  EXPECT_EQ(input_accessor["type"], "SCALAR");
  EXPECT_EQ(input_accessor["componentType"], 5126);
  EXPECT_EQ(input_accessor["count"], kFrames);
  const std::vector<float> times = ReadAccessor<float>(glb, input);
  ASSERT_EQ(times.size(), size_t{kFrames});
  for (int i = 0; i < kFrames; ++i) EXPECT_EQ(times[i], static_cast<float>(i / kFps));
  EXPECT_EQ(input_accessor["min"], Json::array({0.0}));
  EXPECT_EQ(input_accessor["max"][0].get<float>(), times.back());

  const int output = sampler["output"];
  EXPECT_EQ(glb.json["accessors"][output]["count"], kFrames * kFrames);
  EXPECT_EQ(glb.json["accessors"][output]["componentType"], 5126);
  const std::vector<float> weights = ReadAccessor<float>(glb, output);
  ASSERT_EQ(weights.size(), size_t{kFrames * kFrames});
  for (int key = 0; key < kFrames; ++key) {
    for (int target = 0; target < kFrames; ++target) {
      EXPECT_EQ(weights[key * kFrames + target], key == target ? 1.0f : 0.0f)
          << "key " << key << " target " << target;
    }
  }
}

TEST(GltfWriterTest, DefaultWeightsAndTargetNames) {
  const Mesh rest = Grid(3, 3);
  const Glb glb = EncodeAndParse(rest, Wave(rest, 3));
  const Json& mesh = glb.json["meshes"][0];
  EXPECT_EQ(mesh["weights"], Json::array({1.0, 0.0, 0.0}));
  EXPECT_EQ(mesh["extras"]["targetNames"], Json::array({"frame_0000", "frame_0001", "frame_0002"}));
}

TEST(GltfWriterTest, SingleFrameIsAOneKeyAnimation) {
  const Mesh rest = Grid(3, 3);
  const Glb glb = EncodeAndParse(rest, Wave(rest, 1));
  EXPECT_EQ(glb.json["meshes"][0]["primitives"][0]["targets"].size(), 1u);
  const int input = glb.json["animations"][0]["samplers"][0]["input"];
  EXPECT_EQ(ReadAccessor<float>(glb, input), std::vector<float>({0.0f}));
}

TEST(GltfWriterTest, NoFramesWritesTheStaticRestMesh) {
  const Mesh rest = Grid(3, 4);
  const Glb glb = EncodeAndParse(rest, {});
  const Json& mesh = glb.json["meshes"][0];
  EXPECT_FALSE(mesh["primitives"][0].contains("targets"));
  EXPECT_FALSE(mesh.contains("weights"));
  EXPECT_FALSE(glb.json.contains("animations"));
  const int position = mesh["primitives"][0]["attributes"]["POSITION"];
  EXPECT_EQ(ReadVec3(glb, position), rest.vertices);
  ExpectExactBounds(glb, position, rest.vertices);
}

TEST(GltfWriterTest, InvalidUtf8NameIsReplacedNotFatal) {
  const Mesh rest = Triangle();
  const Glb glb = EncodeAndParse(rest, {rest.vertices}, {.name = "bad\xff name \xc3\xa9"});
  EXPECT_EQ(glb.json["nodes"][0]["name"], "bad\xef\xbf\xbd name \xc3\xa9");
}

// ---------------------------------------------------------------------------
// assimp, as an independent glTF reader.

TEST(GltfWriterTest, AssimpLoadsOneMeshWithOneAnimMeshPerFrame) {
  const Mesh rest = Grid(6, 5);
  constexpr int kFrames = 5;
  const std::vector<Vertices> frames = Wave(rest, kFrames);
  const std::string bytes = EncodeAnimatedGlb(rest, frames).value();
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFileFromMemory(bytes.data(), bytes.size(), 0, "glb");
  ASSERT_NE(scene, nullptr) << importer.GetErrorString();
  ASSERT_EQ(scene->mNumMeshes, 1u);
  const aiMesh& mesh = *scene->mMeshes[0];
  EXPECT_EQ(mesh.mNumVertices, static_cast<unsigned>(rest.num_vertices()));
  EXPECT_EQ(mesh.mNumFaces, static_cast<unsigned>(rest.num_faces()));
  ASSERT_TRUE(mesh.HasNormals());
  ASSERT_EQ(mesh.mNumAnimMeshes, static_cast<unsigned>(kFrames));
  for (int i = 0; i < kFrames; ++i) {
    const aiAnimMesh& anim = *mesh.mAnimMeshes[i];
    EXPECT_STREQ(anim.mName.C_Str(), absl::StrFormat("frame_%04d", i).c_str());
    ASSERT_TRUE(anim.HasPositions());
    // assimp stores each target as absolute positions (base + delta).
    for (int v = 0; v < rest.num_vertices(); ++v) {
      for (int a = 0; a < 3; ++a) {
        EXPECT_NEAR(anim.mVertices[v][a], frames[i](v, a), 1e-6) << "frame " << i << " v " << v;
      }
    }
  }
  for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
    ASSERT_EQ(mesh.mFaces[f].mNumIndices, 3u);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(mesh.mFaces[f].mIndices[c], rest.faces(f, c));
  }
  ASSERT_EQ(scene->mNumAnimations, 1u);
  const aiAnimation& animation = *scene->mAnimations[0];
  ASSERT_EQ(animation.mNumMorphMeshChannels, 1u);
  EXPECT_EQ(animation.mMorphMeshChannels[0]->mNumKeys, static_cast<unsigned>(kFrames));
}

// ---------------------------------------------------------------------------
// Files and sizes.

TEST(GltfWriterTest, WriteAnimatedGlbWritesTheEncodedBytes) {
  const Mesh rest = Grid(4, 4);
  const std::vector<Vertices> frames = Wave(rest, 3);
  const std::filesystem::path path =
      std::filesystem::path(::testing::TempDir()) / "rigless_gltf_writer_test.glb";
  ASSERT_TRUE(WriteAnimatedGlb(path.string(), rest, frames).ok());
  std::ifstream in(path, std::ios::binary);
  const std::string written((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(written, EncodeAnimatedGlb(rest, frames).value());
  std::filesystem::remove(path);
}

TEST(GltfWriterTest, WriteToMissingFolderIsInternalNamingThePath) {
  const Mesh rest = Triangle();
  const absl::Status status =
      WriteAnimatedGlb("/nonexistent-rigless-dir/out.glb", rest, {rest.vertices});
  EXPECT_EQ(status.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(status.message(), HasSubstr("/nonexistent-rigless-dir/out.glb"));
}

// The documented size estimate, on the reference case of the header.
TEST(GltfWriterTest, SizeOfTwentyFourFramesOfAThousandVertices) {
  const Mesh rest = Grid(32, 32);  // 1,024 vertices, 1,922 triangles
  const std::vector<Vertices> frames = Wave(rest, 24);
  const size_t with = EncodeAnimatedGlb(rest, frames).value().size();
  const size_t without = EncodeAnimatedGlb(rest, frames, {.include_normals = false}).value().size();
  std::cout << "24 frames x 1,024 vertices x 1,922 triangles: " << with << " bytes with normals, "
            << without << " without\n";
  const size_t bin = 24 * 1024 * 25 + 12 * 1922 + 4 * 24 + 4 * 24 * 24;
  EXPECT_GT(with, bin);
  EXPECT_LT(with, bin + 1024 + 500 * 24);
}

// ---------------------------------------------------------------------------
// Errors.

TEST(GltfWriterTest, FrameWithWrongVertexCountNamesFrameAndCounts) {
  const Mesh rest = Grid(2, 3);  // 6 vertices
  std::vector<Vertices> frames = Wave(rest, 3);
  frames[2].conservativeResize(5, 3);
  const absl::Status status = EncodeAnimatedGlb(rest, frames).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("frame 2 has 5 vertices"));
  EXPECT_THAT(status.message(), HasSubstr("rest mesh has 6"));
}

TEST(GltfWriterTest, NonFiniteFrameCoordinateNamesFrameAndVertex) {
  const Mesh rest = Grid(3, 3);
  std::vector<Vertices> frames = Wave(rest, 3);
  frames[1](4, 1) = std::numeric_limits<float>::quiet_NaN();
  absl::Status status = EncodeAnimatedGlb(rest, frames).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("frame 1 vertex 4"));
  EXPECT_THAT(status.message(), HasSubstr(" y "));

  frames[1](4, 1) = 0;
  frames[0](0, 2) = -std::numeric_limits<float>::infinity();
  status = EncodeAnimatedGlb(rest, frames).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("frame 0 vertex 0"));
}

TEST(GltfWriterTest, RestPositionsAreCheckedOnlyWhenWritten) {
  Mesh rest = Grid(3, 3);
  const std::vector<Vertices> frames = Wave(rest, 2);
  rest.vertices(2, 0) = std::numeric_limits<float>::infinity();
  EXPECT_TRUE(EncodeAnimatedGlb(rest, frames).ok()) << "rest positions are unused with frames";
  const absl::Status status = EncodeAnimatedGlb(rest, {}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("rest mesh vertex 2"));
}

TEST(GltfWriterTest, FaceIndexOutOfRangeIsRejected) {
  Mesh rest = Grid(3, 3);  // 9 vertices
  rest.faces(3, 1) = 9;
  absl::Status status = EncodeAnimatedGlb(rest, Wave(rest, 2)).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("face 3 corner 1 is vertex index 9"));
  rest.faces(3, 1) = -1;
  status = EncodeAnimatedGlb(rest, {}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("vertex index -1"));
}

TEST(GltfWriterTest, EmptyRestMeshIsRejected) {
  Mesh no_faces = Triangle();
  no_faces.faces.resize(0, 3);
  EXPECT_EQ(EncodeAnimatedGlb(no_faces, {}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(EncodeAnimatedGlb(Mesh{}, {}).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(GltfWriterTest, BadFrameRateIsRejected) {
  const Mesh rest = Triangle();
  const std::vector<Vertices> frames(3, rest.vertices);
  for (double fps : {0.0, -30.0, std::nan(""), std::numeric_limits<double>::infinity(), 1e300}) {
    const absl::Status status =
        EncodeAnimatedGlb(rest, frames, {.frames_per_second = fps}).status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << fps;
    EXPECT_THAT(status.message(), HasSubstr("frames_per_second")) << fps;
  }
}

// 23,200 frames of a triangle need 4 × 23,200² bytes (> 2^31) of one-hot
// weights alone: refused before anything is allocated.
TEST(GltfWriterTest, FileOverTwoGigabytesIsRejected) {
  const Mesh rest = Triangle();
  const std::vector<Vertices> frames(23'200, rest.vertices);
  const absl::Status status = EncodeAnimatedGlb(rest, frames).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("over the limit of 2147483648 bytes"));
  EXPECT_THAT(status.message(), HasSubstr("fewer frames"));
  // Raising max_bytes does not lift the hard cap.
  EXPECT_FALSE(EncodeAnimatedGlb(rest, frames, {.max_bytes = int64_t{1} << 40}).ok());
}

TEST(GltfWriterTest, MaxBytesIsInclusive) {
  const Mesh rest = Grid(5, 5);
  const std::vector<Vertices> frames = Wave(rest, 4);
  const int64_t size = static_cast<int64_t>(EncodeAnimatedGlb(rest, frames).value().size());
  EXPECT_TRUE(EncodeAnimatedGlb(rest, frames, {.max_bytes = size}).ok());
  const absl::Status status = EncodeAnimatedGlb(rest, frames, {.max_bytes = size - 1}).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr(absl::StrCat(size, " bytes")));
  EXPECT_EQ(EncodeAnimatedGlb(rest, frames, {.max_bytes = 100}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rigless
